"""Ticks per second of the default job, summary only, per law, compiled and pure, side by side
with a baseline revision in one run (the target: at least 250 k ticks/s per process).

    .venv/bin/python -m benchmarks tick [--base REV] [--rounds 3] [--reps 3] [--pure-reps 1]
                                        [--calls] [--instructions [KIND ...]] [--same]

The default job is config/sim.toml (two tanks, the orifice coupling, 100 Hz on the virtual
clock, 980 s of rig time) with the log off, as `rigd --config config/sim.toml --no-log` and a
study's summary-only runs: the daemon's own loop (rigd.run.execute). The baseline is the
checkout at REV (default: the merge base with main), unpacked and compiled by
benchmarks/trees.py. Each round starts a fresh interpreter per tree and build (compiled,
then RIGD_PURE=1), the trees alternating which goes first; an interpreter runs every law
`reps` times (pure: `pure-reps`). The figure is ticks / CPU time of the loop (RunResult.cpu_s,
the process's CPU over the run: start-up and the summary excluded), as the median and the best
over all runs; the ratio is this / base of each. The machine's load average is printed beside.
--calls adds each part of the tick timed on its own (timeit in one interpreter per tree).
--instructions adds the figure the machine's load does not move: instructions per tick
(valgrind's cachegrind, compiled), from the default job run to 400 s and to 800 s of rig time
(both after the valve opens at 179 s), their difference over the 40,000 ticks between, so
start-up cancels out (loop.gc=normal: the gc by allocation counts, alike on both sides).
--same holds every law's run summary (the default job to 400 s, and with sensor noise and pump
lag; every field but the timing ones) the same bits as the baseline's: a speed-up must not move
a result (--rounds 0 for this check alone).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from benchmarks.trees import default_rev, env, git, order, parser, run, this
from benchmarks.trees import trees as side_by_side
from rigd.control import controllers

RUN = r"""
import json, sys
from rigd.config import load
from rigd.control import controllers
from rigd.run import execute

reps, out = int(sys.argv[1]), {}
for _ in range(reps):
    for kind in controllers.kinds():
        cfg = load("config/sim.toml", [f"controller.kind={kind}", "log.enabled=false"])
        _, res = execute(cfg, progress=False, handle_signals=False)
        assert res.exit_code == 0, (kind, res.stop_reason)
        out.setdefault(kind, []).append(res.ticks / res.cpu_s)
        out["modules"] = res.tick_modules
print(json.dumps(out))
"""


# the tick's calls one at a time, in-process (timeit, best of 5, ns per call): what each
# class's declarations changed
CALLS = r"""
import json, sys, timeit
from rigd import build
from rigd.config import load
from rigd.drivers.base import Reading
cfg = load("config/sim.toml", ["log.enabled=false"])
law = build.law(cfg); sup = build.supervisor(cfg, law); drv = build.driver(cfg)
st = build.tank_stats(cfg)[0]; clk = build.clock(cfg, drv); clk.start()
sup.bind(lambda *a: None)
N = 20000
out = {}
ts = [k * 0.01 for k in range(N)]
def stats():
    for t in ts: st.add(t, 5.0, 5.1, 2.0)
def clock():
    for _ in ts: clk.next()
def step():
    for k, t in enumerate(ts):
        law.step(t, 0.01, [5.0 + 1e-4 * (k % 7), 4.0], [5.0, 4.0], [0.0, 0.0])
rd = [Reading(t, [5.0, 4.0]) for t in ts]
u = [2.0, 2.0]
def safety():
    for r in rd:
        if sup.check(r.t, 0, r): sup.command(r.t, 0.01, u)
drv.plant.command([3.0, 3.0])
pl = drv.plant
def plant():
    pl.t = 200.0  # after the valve opens
    for t in ts: pl.advance_to(t + 200.01)
for name, f in (("TankStats.add", stats), ("VirtualClock.next", clock), ("ControlLaw.step", step),
                ("Supervisor check+command", safety), ("Plant.advance_to (coupled)", plant)):
    out[name] = min(timeit.repeat(f, number=1, repeat=5)) / N * 1e9
print(json.dumps(out))
"""


def calls(trees: dict[str, Path], rounds: int) -> None:
    """ns per call of the tick's parts, the trees alternating, best over the rounds."""
    best: dict[tuple[str, str], float] = {}
    for r in range(rounds):
        for name in order(r):
            for part, ns in json.loads(run(trees[name], "-c", CALLS)).items():
                best[(name, part)] = min(best.get((name, part), ns), ns)
    la = os.getloadavg()
    print(f"\nns per call, compiled, best of {rounds} interpreters x 5; load {la[0]:.2f}\n")
    print("| call | base ns | this ns | this / base |\n|---|---|---|---|")
    for name, part in best:
        if name == "base":
            b, t = best[("base", part)], best[("this", part)]
            print(f"| {part} | {b:.0f} | {t:.0f} | **{t / b:.2f}** |")


# the default job to rig time argv[1], law argv[2], as a study's run takes it (execute())
JOB = r"""
import sys
from rigd.config import load
from rigd.run import execute
cfg = load("config/sim.toml", [f"controller.kind={sys.argv[2]}", "log.enabled=false",
                               f"rig.duration_s={sys.argv[1]}", "loop.gc=normal"])
_, res = execute(cfg, progress=False, handle_signals=False)
assert res.exit_code == 0 and not res.tick_modules["source"], (res.stop_reason, res.tick_modules)
"""
SHORT_S, LONG_S, RATE_HZ = 400.0, 800.0, 100.0

# every law's summary on the default job to 400 s, and with sensor noise and pump lag: the run
# summary (rigd run --json) without its timing, for --same
SAME = r"""
import json
from rigd.config import load
from rigd.control import controllers
from rigd.run import execute
from rigd.summary import summarise

TIMING = ("compute_us", "lateness_us", "phases_us", "rt", "cpu_pct", "wall_time_s", "cpu_s",
          "ticks_per_s", "late_ticks", "tick_modules")  # the summary's keys that are timing
out = {}
for kind in controllers.kinds():
    for name, extra in (("default", []), ("noise+lag", ["driver.tanks[0].noise_std=0.05",
                                                        "driver.pump.lag_s=0.2"])):
        cfg = load("config/sim.toml", [f"controller.kind={kind}", "log.enabled=false",
                                       "rig.duration_s=400", *extra])
        _, res = execute(cfg, progress=False, handle_signals=False)
        s = summarise(cfg, res)
        out[f"{kind} {name}"] = {k: v for k, v in s.items() if k not in TIMING}
print(json.dumps(out, sort_keys=True, default=repr))
"""


def same(trees: dict[str, Path]) -> bool:
    """Every law's summary (--same) from this checkout, compiled and pure, against the
    baseline's compiled: the same bits, or the runs that differ."""
    got = {(name, pure): json.loads(run(trees[name], "-c", SAME, pure=pure))
           for name, pure in (("base", False), ("this", False), ("this", True))}
    ref, ok = got[("base", False)], True
    print("\nsummaries (every law, the default job to 400 s and with noise and pump lag; all "
          "but the timing fields) against the baseline's, compiled:\n")
    added: set[str] = set()
    for pure in (False, True):
        mine = got[("this", pure)]
        bad = []
        for run_name in sorted(ref):  # the fields both revisions write (a newer summary says more)
            a, b = ref[run_name], mine.get(run_name, {})
            added |= b.keys() - a.keys()
            if run_name not in mine or any(b.get(k) != v for k, v in a.items()):
                bad.append(run_name)
        ok = ok and not bad
        print(f"- this checkout {'pure' if pure else 'compiled'}: "
              + (f"{len(ref)} of {len(ref)} the same bits" if not bad else
                 f"DIFFERENT: {', '.join(bad)}"))
    if added:
        print(f"  (fields only this checkout's summary has, not compared: {', '.join(sorted(added))})")
    return ok


def instructions(tree: Path, kind: str) -> float:
    """Instructions per tick of the default job in `tree`, compiled (cachegrind)."""
    counts = []
    for dur in (SHORT_S, LONG_S):
        p = subprocess.run(["valgrind", "--tool=cachegrind", "--cache-sim=no",
                            "--cachegrind-out-file=/dev/null", sys.executable, "-c", JOB,
                            str(dur), kind], cwd=tree, env=env(tree, PYTHONHASHSEED="0"),
                           capture_output=True, text=True)
        refs = [ln for ln in p.stderr.splitlines() if "I   refs" in ln or "I refs" in ln]
        if p.returncode != 0 or not refs:
            raise SystemExit(f"benchmarks tick: {tree}: cachegrind failed: {p.stderr[-800:]}")
        counts.append(int(refs[-1].split(":")[1].replace(",", "")))
    return (counts[1] - counts[0]) / ((LONG_S - SHORT_S) * RATE_HZ)


def main(argv: list[str] | None = None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--rounds", type=int, default=3, help="interpreters per tree and build, "
                    "alternating")
    ap.add_argument("--reps", type=int, default=3, help="runs of each law per compiled "
                    "interpreter")
    ap.add_argument("--pure-reps", type=int, default=1, help="runs of each law per pure "
                    "interpreter (RIGD_PURE=1, about 8 s each)")
    ap.add_argument("--calls", action="store_true", help="also time the tick's calls one at "
                    "a time (law step, safety, metrics, clock, coupled plant)")
    ap.add_argument("--instructions", nargs="*", metavar="KIND", default=None,
                    help="also count instructions per tick with cachegrind, for these laws "
                    "(default: ablsmc; about 1 min per law and tree)")
    ap.add_argument("--same", action="store_true", help="also hold every law's summary "
                    "the same bits as the baseline's, compiled and pure (exit 1 otherwise)")
    args = ap.parse_args(argv)
    rev = default_rev(args.base)
    trees = side_by_side(rev)
    got: dict[tuple[str, str, str], list[float]] = {}
    for r in range(args.rounds):
        for build, reps in (("compiled", args.reps), ("pure", args.pure_reps)):
            if reps <= 0:
                continue
            for name in order(r):
                res = json.loads(run(trees[name], "-c", RUN, str(reps),
                                     pure=build == "pure"))
                mods = res.pop("modules")
                if (mods["source"] if build == "compiled" else mods["compiled"]):
                    raise SystemExit(f"benchmarks tick: {name} {build}: {mods}")
                for kind, tps in res.items():
                    got.setdefault((name, build, kind), []).extend(tps)
    la = os.getloadavg()
    print(f"ticks/s per process, default job (config/sim.toml, 980 s at 100 Hz, virtual clock, "
          f"summary only); baseline {git('rev-parse', '--short', rev)} vs this checkout "
          f"{this()}; "
          f"{args.rounds} rounds x {args.reps} (pure {args.pure_reps}); load {la[0]:.2f} "
          f"{la[1]:.2f} {la[2]:.2f}\n")
    print("| law | build | base k/s (median, best) | this k/s (median, best) | this / base "
          "(median, best) |\n|---|---|---|---|---|")
    for build in ("compiled", "pure"):
        for kind in controllers.kinds():
            b, t = got.get(("base", build, kind)), got.get(("this", build, kind))
            if not t:
                continue
            tm, tb = statistics.median(t) / 1e3, max(t) / 1e3
            if not b:  # a law the baseline lacks
                print(f"| {kind} | {build} | - | {tm:.1f}, {tb:.1f} | - |")
                continue
            bm, bb = statistics.median(b) / 1e3, max(b) / 1e3
            print(f"| {kind} | {build} | {bm:.1f}, {bb:.1f} | {tm:.1f}, {tb:.1f} | "
                  f"**{tm / bm:.2f}**, {tb / bb:.2f} |")
    if args.calls:
        calls(trees, max(args.rounds, 3))
    if args.instructions is not None:
        print("\ninstructions per tick, compiled (cachegrind: the default job to 800 s minus to "
              "400 s, over 40,000 ticks)\n")
        print("| law | base | this | this / base |\n|---|---|---|---|")
        for kind in args.instructions or ["ablsmc"]:
            b, t = (instructions(trees[name], kind) for name in ("base", "this"))
            print(f"| {kind} | {b:,.0f} | {t:,.0f} | **{t / b:.3f}** |", flush=True)
    if args.same and not same(trees):
        return 1
    return 0
