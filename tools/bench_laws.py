"""The tick's cost per control law, side by side with a baseline revision, in one run.

    .venv/bin/python tools/bench_laws.py [--base REV] [--seconds S] [--reps N]

The baseline is the checkout at REV (default: the merge base with main), unpacked with `git
archive` into a temporary folder beside this one's and compiled there with its own
tools/compile.py (cached by commit in $TMPDIR). Each law runs the Table 3 scenario
(config/paper-table3.toml, 1 kHz) through the full loop on the virtual clock, once without a
sink and once with a sink that takes each record and drops it (so the record is built every
tick, as with MCAP attached); each interpreter runs every law `reps` times, and the trees'
interpreters alternate for `rounds` rounds; the figure is the best run (noise only slows a
run down) of the process's CPU time per tick. The parts the laws' change touched are timed in-process
too (timeit, best of reps): ControlLaw.step and the record's law fields (the baseline's
controller.gains()). Laws the baseline lacks are compared with this checkout's ABLSMC.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rigd.control import controllers  # noqa: E402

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


def git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True,
                          text=True).stdout.strip()


def baseline(rev: str) -> Path:
    """The checkout at rev, unpacked and compiled once per commit."""
    sha = git("rev-parse", rev)
    tree = Path(tempfile.gettempdir()) / f"rigd-base-{sha[:12]}"
    if not (tree / ".compiled").exists():
        tree.mkdir(exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", sha], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
        link = tree / "rigd" / "drivers"  # pyproject maps drivers/ to rigd.drivers
        if not link.exists():
            link.symlink_to("../drivers")
        subprocess.run([sys.executable, "tools/compile.py"], cwd=tree, check=True,
                       capture_output=True)
        (tree / ".compiled").write_text(sha)
    return tree


def run(tree: Path, *args: str, pure: bool = False) -> str:
    """Python in a fresh interpreter with `tree` first on sys.path (before the editable
    install of this checkout, which Python's path finder consults after PYTHONPATH); its tick
    compiled, or its source (pure: RIGD_PURE=1)."""
    env = {**os.environ, "PYTHONPATH": str(tree), "RIGD_PURE": "1" if pure else "0"}
    p = subprocess.run([sys.executable, *args], cwd=tree, env=env, capture_output=True,
                       text=True)
    if p.returncode != 0 or "older than" in p.stderr:
        raise SystemExit(f"bench_laws: {tree}: {p.stderr.strip()[-600:]}")
    return p.stdout


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default=None, help="baseline revision (default: merge base "
                    "with main)")
    ap.add_argument("--seconds", type=float, default=60.0, help="rig time per run (1 kHz)")
    ap.add_argument("--reps", type=int, default=3, help="runs of each law per interpreter")
    ap.add_argument("--rounds", type=int, default=3, help="interpreters per tree, alternating")
    args = ap.parse_args(argv)
    rev = args.base or git("merge-base", "HEAD", "main")
    base = baseline(rev)
    trees = {"base": base, "this": ROOT}
    best: dict[tuple[str, str, str], float] = {}
    for _ in range(args.rounds):  # the trees alternate, a fresh interpreter each round
        for name, tree in trees.items():
            got = json.loads(run(tree, "-c", RUN, str(args.seconds), str(args.reps)))
            for key, us in got.items():
                kind, mode = key.split()
                best[(name, kind, mode)] = min(best.get((name, kind, mode), us), us)
    la = os.getloadavg()
    print(f"tick CPU per tick [us], Table 3 at 1 kHz, {args.seconds:g} s, best of "
          f"{args.reps * args.rounds}; "
          f"baseline {git('rev-parse', '--short', rev)} vs this checkout "
          f"{git('rev-parse', '--short', 'HEAD')}{'+' if git('status', '--porcelain') else ''}"
          f"; load {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}\n")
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


if __name__ == "__main__":
    sys.exit(main())
