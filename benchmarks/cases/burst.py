"""A burst of scheduled commands against the loop's rate, side by side with a baseline
revision in one run (docs/operation.md, "The schedule"):

    .venv/bin/python -m benchmarks burst [--base REV] [--marks 10000] [--rounds 3]

A real `rigd run` of 3 s on the wall clock at 1 kHz, its log on, with N `mark` entries all due
at t = 1 s, once per tree per round (the trees alternating which goes first). From each log:
the longest lateness, the ticks more than one period late, the time from the first mark to
the last one applied, the marks applied and those the end left unapplied (the
`schedule_unapplied` warning). The medians over the rounds, and this / base of the longest
lateness. Target: the longest lateness well under the watchdog's 1 s on a loaded machine,
i.e. the burst costs the loop no more than its share of each tick.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.trees import default_rev, env, git, order, parser, this
from benchmarks.trees import trees as side_by_side

RATE_HZ, DURATION_S, AT_S = 1000, 3.0, 1.0


def one(tree: Path, cfg: Path, log: Path) -> dict[str, float]:
    """A burst run in tree: its figures, read back from its log by this checkout's reader."""
    argv = [sys.executable, "-m", "rigd", "run", "--config", str(cfg), "--log", str(log),
            "--set", "loop.clock=wall", "--set", f"loop.rate_hz={RATE_HZ}",
            "--set", f"rig.duration_s={DURATION_S}", "--set", "loop.progress_s=0"]
    p = subprocess.run(argv, cwd=log.parent, env=env(tree), capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"benchmarks: {tree}: rigd run exited {p.returncode}: "
                         f"{p.stderr.strip()[-600:]}")
    from rigd.logs.parts import read_log

    L = read_log(log)
    late_ms = L.samples["lateness_us"] * 1e-3
    marks = [e[0] for e in L.events if e[2] == "cmd_mark"]
    left = [int(e[3].split()[0]) for e in L.events if e[2] == "schedule_unapplied"]
    return {"late_ms": float(late_ms.max()), "late_ticks": int((late_ms > 1e3 / RATE_HZ).sum()),
            "span_s": (max(marks) - min(marks)) if marks else 0.0, "applied": len(marks),
            "unapplied": sum(left)}


def main(argv: list[str] | None = None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--marks", type=int, default=10_000, help="marks due at once")
    ap.add_argument("--rounds", type=int, default=3, help="runs per tree")
    a = ap.parse_args(argv)
    sides = side_by_side(a.base)
    figs: dict[str, list[dict[str, float]]] = {s: [] for s in sides}
    with tempfile.TemporaryDirectory(prefix="rigd-burst-") as tmp:
        cfg = Path(tmp, "burst.toml")
        cfg.write_text("".join(f'[[commands]]\nat_s = {AT_S}\nmethod = "mark"\n'
                               f'params = {{ note = "m{i}" }}\n' for i in range(a.marks)))
        for r in range(a.rounds):
            for side in order(r, tuple(sides)):
                log = Path(tmp, f"{side}-{r}.mcap")
                figs[side].append(one(sides[side], cfg, log))
    load = os.getloadavg()[0]
    base = git("rev-parse", "--short", default_rev(a.base))
    print(f"{a.marks} marks due at t = {AT_S:g} s of a {DURATION_S:g} s run at {RATE_HZ} Hz, "
          f"this {this()} vs base {base} (medians of {a.rounds} rounds, load average "
          f"{load:.1f})\n")
    print("| tree | longest lateness [ms] | ticks > 1 period late | first to last mark [s] | "
          "applied | unapplied, said |")
    print("|---|---|---|---|---|---|")
    med = {s: {k: statistics.median(f[k] for f in figs[s]) for k in figs[s][0]} for s in sides}
    for s in sides:
        m = med[s]
        print(f"| {s} | {m['late_ms']:.1f} | {m['late_ticks']:.0f} | {m['span_s']:.2f} | "
              f"{m['applied']:.0f} | {m['unapplied']:.0f} |")
    print(f"\nlongest lateness, this / base: {med['this']['late_ms'] / med['base']['late_ms']:.3f}")
    return 0
