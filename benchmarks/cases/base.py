"""Per-tick cost of this checkout against a baseline checkout, side by side in one run.

    .venv/bin/python -m benchmarks base [--base COMMIT] [--rounds 12] [--instructions]

The baseline is the checkout at COMMIT (default: the branch point, the merge-base of HEAD and
main), unpacked and compiled by benchmarks/trees.py. Both run the offline Table 3 scenario of
the realtime case (config/paper-table3.toml, 150 s at 1 kHz on the virtual clock, ABLSMC; with
the MCAP log as its `offline` section, and without any sink), as the daemon (`python -m rigd
--json`), interleaved and alternating which side goes first, so a change in the machine's load
falls on both. The figure is the daemon process's CPU time per tick (the control thread and the
log's feeder; the writer is its own process); the ratio is this / base of the medians, with the
best-of ratio beside it. On a shared machine CPU time
moves by 10 % from run to run; --instructions adds the count that does not (valgrind's
cachegrind: instructions the daemon process executes per tick, from two run lengths, so
start-up cancels out).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.trees import default_rev, env, git, order, this, trees

TABLE3 = "config/paper-table3.toml"


def run(root: Path, log: bool, tmp: str) -> dict:
    """One Table 3 run of the daemon in checkout `root`: its --json summary."""
    cmd = [sys.executable, "-m", "rigd", "--config", TABLE3, "--json", "--set",
           "loop.clock=virtual"]
    cmd += ["--log", f"{tmp}/{os.getpid()}-{len(os.listdir(tmp))}.mcap"] if log else ["--no-log"]
    p = subprocess.run(cmd, cwd=root, capture_output=True, text=True, env=env(root))
    if p.returncode != 0 or not p.stdout.strip():
        raise RuntimeError(f"{root}: {' '.join(cmd)} exited {p.returncode}: {p.stderr[-800:]}")
    s = json.loads(p.stdout)
    if s["tick_modules"]["source"]:
        raise RuntimeError(f"{root}: {s['tick_modules']['source']} tick module(s) ran from "
                           f"source: run its tools/compile.py")
    return s


def instructions(root: Path, log: bool, tmp: str, short_s: float = 15.0,
                 long_s: float = 45.0) -> float:
    """Instructions per tick of the daemon in checkout `root` (cachegrind, the difference of
    a long and a short Table 3 run over their tick difference; the gc by allocation counts,
    not wall time, so both sides collect alike)."""
    counts = []
    for dur in (short_s, long_s):
        cmd = ["valgrind", "--tool=cachegrind", "--cache-sim=no",
               "--cachegrind-out-file=/dev/null", sys.executable, "-m",
               "rigd", "--config", TABLE3, "--duration", str(dur), "--json", "--set",
               "loop.clock=virtual", "--set", "loop.gc=normal"]
        cmd += ["--log", f"{tmp}/i-{dur}.mcap"] if log else ["--no-log"]
        p = subprocess.run(cmd, cwd=root, capture_output=True, text=True,
                           env=env(root, PYTHONHASHSEED="0"))
        refs = [ln for ln in p.stderr.splitlines() if "I   refs" in ln or "I refs" in ln]
        if p.returncode != 0 or not refs:
            raise RuntimeError(f"{root}: cachegrind failed: {p.stderr[-800:]}")
        counts.append(int(refs[-1].split(":")[1].replace(",", "")))
        for f in Path(tmp).glob("i-*.mcap"):
            f.unlink()
    return (counts[1] - counts[0]) / ((long_s - short_s) * 1000.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", help="baseline commit (default: merge-base of HEAD and main)")
    ap.add_argument("--rounds", type=int, default=12, help="runs per side and scenario")
    ap.add_argument("--instructions", action="store_true",
                    help="also count instructions per tick with valgrind (~5 min)")
    args = ap.parse_args(argv)
    commit = default_rev(args.base)
    sides = trees(commit)
    print(f"base {git('rev-parse', '--short', commit)} ({sides['base']}), this "
          f"{this()} ({sides['this']}); {args.rounds} rounds, interleaved", flush=True)
    print("\n| Table 3, 150 s @ 1 kHz, virtual clock | base us/tick (median, best) | this "
          "us/tick (median, best) | this / base (median, best) |\n|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="rigd-bench-") as tmp:
        for log in (True, False):
            us: dict[str, list[float]] = {"base": [], "this": []}
            for r in range(args.rounds):
                for side in order(r):
                    s = run(sides[side], log, tmp)
                    us[side].append(s["cpu_s"] / s["ticks"] * 1e6)
                    for f in Path(tmp).glob("*.mcap"):
                        f.unlink()
            b, t = us["base"], us["this"]
            bm, tm = statistics.median(b), statistics.median(t)
            la = os.getloadavg()
            print(f"| {'MCAP on (realtime offline)' if log else 'no sink'} | {bm:.3f}, "
                  f"{min(b):.3f} | {tm:.3f}, {min(t):.3f} | **{tm / bm:.3f}**, "
                  f"{min(t) / min(b):.3f} (load {la[0]:.2f}) |", flush=True)
        if args.instructions:
            print("\n| Table 3, instructions per tick (cachegrind) | base | this | this / base "
                  "|\n|---|---|---|---|")
            for log in (True, False):
                b, t = (instructions(sides[side], log, tmp) for side in ("base", "this"))
                print(f"| {'MCAP on' if log else 'no sink'} | {b:,.0f} | {t:,.0f} | "
                      f"**{t / b:.3f}** |", flush=True)
    return 0

