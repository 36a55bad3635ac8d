"""Lateness of the shipped lab config's loop on the simulated rig beside two busy processes:
the real-time settings config/lab.toml ships (SCHED_FIFO 80, mlock) against the same config at
normal scheduling, side by side in one run.

    .venv/bin/python -m benchmarks rt [--seconds 60] [--rates 100 1000] [--rounds 1]

Each run is `rigd --config LAB --json` on the wall clock, where LAB is config/lab.toml without
its [driver] table (so the embedded simulated rig) and with its log, state and every other
setting as shipped, for `seconds` at each rate. Two processes spin beside it for the whole run,
one per core, at normal priority: the Rerun viewer and a browser of a busy lab PC, at their
worst. Within a round the shipped and the normal-scheduling run alternate which goes first.
The daemon runs as the caller (tests/runtime/test_rt_rt.py runs the shipped config as another user,
with and without the right to SCHED_FIFO). The figures are each run's lateness p99 and max
[us], late and skipped ticks, and the rt settings the run says it applied (`rt` in the
summary; a refused one is an rt_* warning).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import tomli_w

from benchmarks import ROOT

SPIN = "while True: pass"
NORMAL = ["loop.priority=0", "loop.mlock=false"]
RUNS = itertools.count()


def lab_on_sim(tmp: Path) -> Path:
    """config/lab.toml as shipped, its [driver] table left out: the simulated rig."""
    raw = tomllib.loads((ROOT / "config" / "lab.toml").read_text())
    raw.pop("driver")
    path = tmp / "lab-sim.toml"
    path.write_text(tomli_w.dumps(raw))
    return path


def run(cfg: Path, tmp: Path, rate: float, seconds: float, sets: list[str]) -> dict:
    """One daemon run beside two spinning processes: its --json summary."""
    cmd = [sys.executable, "-m", "rigd", "--config", str(cfg), "--json", "--duration",
           str(seconds), "--log", str(tmp / f"run-{next(RUNS)}.mcap"),
           "--set", f"loop.rate_hz={rate}", "--set", "open_loop.until_s=0",
           *[a for s in sets for a in ("--set", s)]]
    spin = [subprocess.Popen([sys.executable, "-c", SPIN]) for _ in range(2)]
    try:
        p = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True,
                           timeout=seconds + 120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    finally:
        for s in spin:
            s.kill()
            s.wait()
    if not p.stdout.strip():
        raise RuntimeError(f"{' '.join(cmd)} exited {p.returncode}: {p.stderr[-1500:]}")
    return json.loads(p.stdout)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="wall time per run [s]")
    ap.add_argument("--rates", type=float, nargs="+", default=[100.0, 1000.0])
    ap.add_argument("--rounds", type=int, default=1)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="rigd-bench-rt-") as d:
        tmp = Path(d)
        cfg = lab_on_sim(tmp)
        who = f"uid {os.getuid()}"
        print(f"## lateness beside two spinning processes, {a.seconds:g} s per run, wall clock, "
              f"config/lab.toml on the simulated rig, the daemon as {who}, "
              f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}\n")
        print("| rate | scheduling | p99 [us] | max [us] | late | skipped | ticks | rt applied |")
        print("|---|---|---|---|---|---|---|---|")
        for rate in a.rates:
            for r in range(a.rounds):
                cases = [("as shipped", []), ("normal (priority 0, no mlock)", NORMAL)]
                for name, sets in (cases if r % 2 == 0 else cases[::-1]):
                    s = run(cfg, tmp, rate, a.seconds, sets)
                    lat = s["lateness_us"]
                    warned = [e["code"] for e in s["events"] if e["code"].startswith("rt_")]
                    applied = ", ".join(f"{k} {v}" for k, v in s["rt"]["applied"].items()
                                        if k in ("priority", "mlock")) or "-"
                    print(f"| {rate:g} Hz | {name} | {lat['p99']:.1f} | {lat['max']:.0f} | "
                          f"{s['late_ticks']} | {s['skipped_ticks']} | {s['ticks']} | "
                          f"{applied}{'; refused: ' + ', '.join(warned) if warned else ''} |",
                          flush=True)
    return 0
