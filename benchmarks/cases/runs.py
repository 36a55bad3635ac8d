"""Runs one after another in one process (a study's worker, a notebook, the test suite): what
each run's start-up collection costs, the GIL held, side by side with a baseline in one run.

    .venv/bin/python -m benchmarks runs [--base REV] [--runs 8] [--rounds 3] [--busy 0]

Each side runs `runs` runs of the default job (the simulated rig, log off) with `execute()`
in one fresh interpreter, and times every full collection with gc.callbacks: with the default
`loop.gc = "freeze"` a run collects once as it starts (rigd.runtime.rt: the GIL held, nothing
else of the process runs, an in-process device's frames included) and once after it. The
figures are the first run's start-up collection and the median of the later runs' [ms], the
median wall time of a run [ms], and the objects frozen before the first run and after the
last. `--busy K` spins K processes beside it for the whole case (a loaded machine). The sides
alternate which goes first from round to round; each figure is the median over the rounds.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys

from benchmarks.trees import default_rev, order, parser, run, this
from benchmarks.trees import trees as side_by_side

JOB = r"""
import gc, json, sys, time
from rigd.config import load
from rigd.run import execute

full, t0 = [], [0.0]
def timed(phase, info):
    if info["generation"] == 2:
        if phase == "start":
            t0[0] = time.perf_counter()
        else:
            full.append((time.perf_counter() - t0[0]) * 1e3)
cfg = load(None, ["log.enabled=false", "loop.progress_s=0"])
frozen = gc.get_freeze_count()
gc.callbacks.append(timed)
starts, walls = [], []
for _ in range(int(sys.argv[1])):
    n = len(full)
    w = time.perf_counter()
    _, res = execute(cfg, progress=False, handle_signals=False)
    walls.append((time.perf_counter() - w) * 1e3)
    assert res.exit_code == 0, res.stop_reason
    starts.append(full[n])  # the run's first full collection: its start-up's
print(json.dumps({"starts": starts, "walls": walls, "frozen": [frozen, gc.get_freeze_count()]}))
"""


def main(argv: list[str] | None = None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--runs", type=int, default=8, help="runs in each process (at least 2)")
    ap.add_argument("--rounds", type=int, default=3, help="processes per tree")
    ap.add_argument("--busy", type=int, default=0, help="processes spinning beside it")
    a = ap.parse_args(argv)
    if a.runs < 2 or a.rounds < 1 or a.busy < 0:
        ap.error("--runs must be at least 2, --rounds at least 1, --busy at least 0")
    trees = side_by_side(a.base)
    spin = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(a.busy)]
    got: dict[str, list[dict]] = {name: [] for name in trees}
    try:
        for r in range(a.rounds):
            for name in order(r):
                got[name].append(json.loads(run(trees[name], "-c", JOB, str(a.runs))))
                print(f"  round {r + 1}/{a.rounds}: {name} done", file=sys.stderr, flush=True)
    finally:
        for p in spin:
            p.kill()
            p.wait()
    med = statistics.median
    print(f"{a.runs} runs of the default job in one process, {a.rounds} process(es) a side, "
          f"{a.busy} busy process(es) beside; base {default_rev(a.base)[:10]}, this {this()}\n")
    print("| tree | run 1 start-up collection [ms] | later runs' [ms] | a run [ms] | "
          "frozen objects before / after |")
    print("|---|---|---|---|---|")
    for name, rows in got.items():
        first = med(x["starts"][0] for x in rows)
        later = med(med(x["starts"][1:]) for x in rows)
        wall = med(med(x["walls"]) for x in rows)
        fb, fa = rows[-1]["frozen"]
        print(f"| {name} | {first:.1f} | {later:.1f} | {wall:.0f} | {fb:,} / {fa:,} |")
    b = med(med(x["starts"][1:]) for x in got["base"])
    t = med(med(x["starts"][1:]) for x in got["this"])
    print(f"\nlater runs' start-up collection, this / base: {t / b:.3f}" if b > 0 else "")
    return 0
