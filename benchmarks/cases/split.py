"""Benchmark: what a log split costs the control loop, side by side with a run that does not split.

For each rate (100 Hz, 1 kHz) the daemon runs on the wall clock twice per round, once with
log.split_s = 2 (a roll every 2 s of rig time) and once unsplit, alternating which goes first.
From each log it takes the ticks in the windows [k * 2 s, k * 2 s + 1 s) (the writer process
rolls the file when the first sample past the boundary reaches it, a batch of 0.1 s later), in
both runs alike, and prints the tick's cost (compute = read + law + write, and the sink phase,
the record handed to the log) and the wall-clock lateness there: p50 / p99 / max [us], and the
split run's figures as ratios of the unsplit run's.

Also what rigd.service adds to every tick: the housekeeping hook (Loop.service: an int compare
per tick, a call every 0.1 s of rig time that sends nothing without $NOTIFY_SOCKET), timed
in-process on the virtual clock with the hook and without, rounds alternating.

Run: .venv/bin/python -m benchmarks split [--quick] [--rounds N]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks import ROOT
from rigd.logs.parts import read_logs

SPLIT_S, WINDOW_S = 2.0, 1.0
COLS = (("compute_us", "tick compute"), ("sink_us", "sink phase"), ("lateness_us", "lateness"))


def run(rate: float, seconds: float, split: bool, where: Path) -> np.ndarray:
    """One daemon run; the samples of its windows after each split boundary."""
    log = where / f"{int(rate)}-{'split' if split else 'whole'}.mcap"
    sets = ["loop.clock='wall'", f"loop.rate_hz={rate}", "loop.progress_s=0",
            f"log.split_s={SPLIT_S if split else 0}", "open_loop.until_s=5"]
    cmd = [sys.executable, "-m", "rigd", "--duration", str(seconds), "--json", "--log", str(log)]
    for s in sets:
        cmd += ["--set", s]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT,
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=seconds * 4 + 120)
    if p.returncode != 0:
        raise SystemExit(f"benchmarks split: rigd failed ({p.returncode}): {p.stderr[-2000:]}")
    (lg,) = read_logs([str(log.with_suffix("") if split else log)])
    s = lg.samples
    if split:
        n = len(list(log.with_suffix("").glob("*.mcap")))
        assert n >= seconds // SPLIT_S, f"expected a split every {SPLIT_S} s, got {n} files"
    phase = np.mod(s["t"], SPLIT_S)
    return s[(phase < WINDOW_S) & (s["t"] >= SPLIT_S)]


def stats(v: np.ndarray) -> tuple[float, float, float]:
    return float(np.percentile(v, 50)), float(np.percentile(v, 99)), float(v.max())


def hook_cost(ticks: int, rounds: int) -> tuple[float, float]:
    """CPU us per tick of the whole loop without and with the service hook (the best round)."""
    import time

    from rigd import build
    from rigd.config import load
    from rigd.runtime.loop import Loop
    from rigd.runtime.parts import LoopParts
    from rigd.service.daemon import Service

    cfg = load(None, [f"rig.duration_s={ticks / 100}", "log.enabled=false"])
    best = {False: float("inf"), True: float("inf")}
    for r in range(rounds):
        for on in ((False, True) if r % 2 == 0 else (True, False)):
            driver = build.driver(cfg)
            driver.open()
            law = build.law(cfg)
            parts = LoopParts(driver, law, build.references(cfg), build.clock(cfg),
                              cfg.rig.end_s, 0.01, build.tank_stats(cfg),
                              supervisor=build.supervisor(cfg, law))
            svc = Service(cfg, parts) if on else None
            loop = Loop(parts, service=svc)
            t0 = time.process_time()
            res = loop.run()
            best[on] = min(best[on], (time.process_time() - t0) / res.ticks * 1e6)
            if svc is not None:
                svc.close(final=False)
    return best[False], best[True]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs, one round")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args(argv)
    rounds = 1 if args.quick else args.rounds
    plan = {100.0: 12.0 if args.quick else 30.0, 1000.0: 8.0 if args.quick else 20.0}
    print(f"benchmarks split: splits every {SPLIT_S:g} s of rig time; windows [k {SPLIT_S:g}, "
          f"k {SPLIT_S:g} + {WINDOW_S:g}) s in both runs; {rounds} round(s); "
          f"load {os.getloadavg()[0]:.2f}")
    print("| rate | figure [us] | unsplit p50 / p99 / max | split p50 / p99 / max | "
          "split / unsplit (p50, p99, max) |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for rate, seconds in plan.items():
            got: dict[bool, list[np.ndarray]] = {True: [], False: []}
            for r in range(rounds):
                for split in ((True, False) if r % 2 == 0 else (False, True)):
                    where = Path(tmp) / f"r{r}"
                    where.mkdir(exist_ok=True)
                    got[split].append(run(rate, seconds, split, where))
            both = {k: np.concatenate(v) for k, v in got.items()}
            for col, label in COLS:
                a, b = stats(both[False][col]), stats(both[True][col])
                ratio = ", ".join(f"{y / x:.2f}" if x > 0 else "-" for x, y in zip(a, b))
                print(f"| {rate:g} Hz | {label} | {' / '.join(f'{x:.1f}' for x in a)} | "
                      f"{' / '.join(f'{x:.1f}' for x in b)} | {ratio} |")
            print(f"| {rate:g} Hz | ticks in windows | {len(both[False])} | "
                  f"{len(both[True])} | |")
    off, on = hook_cost(50_000 if args.quick else 200_000, 3 if args.quick else 7)
    print(f"\nservice hook, virtual clock, CPU per tick of the whole loop (best of rounds): "
          f"without {off:.2f} us, with {on:.2f} us ({on / off:.3f}x, {on - off:+.2f} us)")
    return 0
