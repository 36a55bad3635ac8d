"""The tick's cost per control law, side by side with a baseline revision, in one run.

    .venv/bin/python tools/bench_laws.py [--base REV] [--seconds S] [--reps N]

The baseline is the checkout at REV (default: the merge base with main), unpacked with `git
archive` into a temporary folder beside this one's and compiled there with its own
tools/compile.py (cached by commit in $TMPDIR). Each law runs the Table 3 scenario
(config/paper-table3.toml, 1 kHz) through the full loop on the virtual clock, once without a
sink and once with a sink that takes each record and drops it (so the record is built every
tick, as with MCAP attached), in a fresh interpreter per run, baseline and this checkout
alternating; the figure is the best of N runs (noise only slows a run down) of the process's
CPU time per tick. Laws the baseline lacks are compared with this checkout's ABLSMC.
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

RUN = r"""
import json, sys, time
from rigd.config import load
from rigd.run import execute

class Drop:
    def submit(self, rec): pass
    def event(self, *a): pass

kind, seconds, sink = sys.argv[1], float(sys.argv[2]), sys.argv[3] == "sink"
cfg = load("config/paper-table3.toml", [f"controller.kind={kind}", f"rig.duration_s={seconds}",
                                        "log.enabled=false"])
c0 = time.process_time()
_, res = execute(cfg, sinks=[Drop()] if sink else [], progress=False, handle_signals=False)
print(json.dumps({"us": (time.process_time() - c0) / res.ticks * 1e6,
                  "modules": res.tick_modules, "exit": res.exit_code}))
"""
KINDS = "import json; from rigd.control import controllers; print(json.dumps(controllers.kinds()))"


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


def run(tree: Path, *args: str) -> str:
    """Python in a fresh interpreter with `tree` first on sys.path (before the editable
    install of this checkout, which Python's path finder consults after PYTHONPATH)."""
    env = {**os.environ, "PYTHONPATH": str(tree), "RIGD_PURE": "0"}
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
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args(argv)
    rev = args.base or git("merge-base", "HEAD", "main")
    base = baseline(rev)
    trees = {"base": base, "this": ROOT}
    kinds = {name: json.loads(run(tree, "-c", KINDS)) for name, tree in trees.items()}
    best: dict[tuple[str, str, str], float] = {}
    for _ in range(args.reps):
        for kind in kinds["this"]:
            for mode in ("none", "sink"):
                for name, tree in trees.items():
                    if kind not in kinds[name]:
                        continue
                    r = json.loads(run(tree, "-c", RUN, kind, str(args.seconds), mode))
                    assert r["exit"] == 0 and r["modules"]["source"] == 0, r
                    key = (name, kind, mode)
                    best[key] = min(best.get(key, float("inf")), r["us"])
    la = os.getloadavg()
    print(f"tick CPU per tick [us], Table 3 at 1 kHz, {args.seconds:g} s, best of {args.reps}; "
          f"baseline {git('rev-parse', '--short', rev)} vs this checkout "
          f"{git('rev-parse', '--short', 'HEAD')}{'+' if git('status', '--porcelain') else ''}"
          f"; load {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}\n")
    print("| law | no sink: base | this | ratio | record built (null sink): base | this | "
          "ratio |")
    print("|---|---|---|---|---|---|---|")
    for kind in kinds["this"]:
        cells = []
        for mode in ("none", "sink"):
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
