"""The tick's cost per control law, side by side with a baseline revision, in one run.

    .venv/bin/python -m benchmarks laws [--base REV] [--seconds S] [--reps N] [--rounds N]

The baseline is the checkout at REV (default: the merge base with main), unpacked and compiled
by benchmarks/trees.py. Each law runs the Table 3 scenario (config/paper-table3.toml, 1 kHz)
through the full loop on the virtual clock, once without a sink and once with a sink that takes
each record and drops it (so the record is built every tick, as with MCAP attached); each
interpreter runs every law `reps` times, and the trees' interpreters alternate (which goes first
swapping) for `rounds` rounds; the figure is the best run (noise only slows a run down) of the
process's CPU time per tick. ControlLaw.step and the record's law fields (the baseline's
controller.gains()) are timed in-process too (timeit, best of reps). Laws the baseline lacks are
compared with this checkout's ABLSMC.
"""

from __future__ import annotations

import json
import os

from benchmarks.trees import default_rev, git, order, parser, run, this
from benchmarks.trees import trees as side_by_side
from rigd.control import controllers

RUN = r"""
import json, sys, time, timeit
from rigd import build
from rigd.config import load
from rigd.control import controllers
from rigd.run import execute

class Drop:
    def submit(self, rec): pass
    def event(self, *a): pass

seconds, reps = float(sys.argv[1]), int(sys.argv[2])
best = {}
for _ in range(reps):
    for kind in controllers.kinds():
        for mode in ("none", "sink"):
            cfg = load("config/paper-table3.toml", [f"controller.kind={kind}",
                       f"rig.duration_s={seconds}", "log.enabled=false"])
            c0 = time.process_time()
            _, res = execute(cfg, sinks=[Drop()] if mode == "sink" else [], progress=False,
                             handle_signals=False)
            us = (time.process_time() - c0) / res.ticks * 1e6
            assert res.exit_code == 0 and res.tick_modules["source"] == 0, res.tick_modules
            key = f"{kind} {mode}"
            best[key] = min(best.get(key, us), us)
        # the parts this change touched, in-process: ControlLaw.step (DO, model, law,
        # saturation) and the record's law fields (before: the controller's gains())
        law = build.law(load("config/paper-table3.toml", [f"controller.kind={kind}"]))
        ys = [[5.0 + 1e-3 * k] for k in range(1000)]
        def steps():
            for k in range(1, 1000):
                law.step(k * 1e-3, 1e-3, ys[k], [10.0], [0.0])
        fields = getattr(law, "law_fields", None) or law.controller.gains
        for key, f, n in ((f"{kind} step", steps, 999), (f"{kind} fields", fields, 1)):
            us = min(timeit.repeat(f, number=max(1, 20000 // n), repeat=3)) / 20000 * 1e6
            best[key] = min(best.get(key, us), us)
print(json.dumps(best))
"""


def main(argv: list[str] | None = None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--seconds", type=float, default=60.0, help="rig time per run (1 kHz)")
    ap.add_argument("--reps", type=int, default=3, help="runs of each law per interpreter")
    ap.add_argument("--rounds", type=int, default=3, help="interpreters per tree, alternating")
    args = ap.parse_args(argv)
    rev = default_rev(args.base)
    trees = side_by_side(rev)
    best: dict[tuple[str, str, str], float] = {}
    for r in range(args.rounds):  # a fresh interpreter each round, which goes first alternating
        for name in order(r):
            got = json.loads(run(trees[name], "-c", RUN, str(args.seconds), str(args.reps)))
            for key, us in got.items():
                kind, mode = key.split()
                best[(name, kind, mode)] = min(best.get((name, kind, mode), us), us)
    la = os.getloadavg()
    print(f"tick CPU per tick [us], Table 3 at 1 kHz, {args.seconds:g} s, best of "
          f"{args.reps * args.rounds}; "
          f"baseline {git('rev-parse', '--short', rev)} vs this checkout "
          f"{this()}; load {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}\n")
    modes = {"none": "tick, no sink", "sink": "tick, record built (null sink)",
             "step": "ControlLaw.step", "fields": "the record's law fields"}
    print("| law | " + " | ".join(f"{m}: base | this | ratio" for m in modes.values()) + " |")
    print("|---|" + "---|---|---|" * len(modes))
    for kind in controllers.kinds():
        cells = []
        for mode in modes:
            ref = best.get(("base", kind, mode))
            label = ""
            if ref is None:  # a law the baseline lacks: against this checkout's ABLSMC
                ref, label = best[("this", "ablsmc", mode)], " (vs ABLSMC)"
                cells.append("-")
            else:
                cells.append(f"{ref:.3f}")
            now = best[("this", kind, mode)]
            cells += [f"{now:.3f}", f"{now / ref:.3f}{label}"]
        print(f"| {kind} | " + " | ".join(cells) + " |")
    return 0

