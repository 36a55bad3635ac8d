"""The shipped robustness study (config/studies/robustness.toml) end to end, `rigd study` as a
user runs it, at a chosen number of plants (6 runs each), for this checkout and a baseline
tree side by side: `python -m benchmarks study --robustness SAMPLES --base REV`.

Each leg is one `rigd study` process (PYTHONPATH: the tree's rigd, its pool's workers too) on
a copy of the study file whose base is this checkout's config/sim.toml (the baseline's must be
the same text: the same study), `--jobs` one per core, `--no-progress`, into a fresh
directory. The legs alternate which tree goes first (trees.order); each figure is the best
and the median over the repeats. CPU time is the leg's and its pool workers' (the workers are
joined by the study's process, so RUSAGE_CHILDREN holds them). Every leg's results.csv, with
the timing columns (wall_s, ticks_per_s, cpu_s) dropped, and REPORT.md must be the same bytes
as the first leg's: the same table, or the benchmark fails.
"""

from __future__ import annotations

import csv
import io
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "config" / "studies" / "robustness.toml"
SIM = ROOT / "config" / "sim.toml"
TIMING = ("wall_s", "ticks_per_s", "cpu_s")  # the only columns that differ run to run


def study_file(where: Path, samples: int) -> Path:
    """The robustness study at `samples` plants, its base this checkout's sim.toml."""
    text = STUDY.read_text()
    text, n = re.subn(r'(?m)^base = .*$', f'base = "{SIM}"', text, count=1)
    text, m = re.subn(r'(?m)^samples = \d+', f"samples = {samples}", text, count=1)
    if n != 1 or m != 1:
        raise SystemExit(f"benchmarks: {STUDY}: no `base =` or `samples =` line to set")
    p = where / "robustness.toml"
    p.write_text(text)
    return p


def exact(out: Path) -> bytes:
    """The study's results without their timing: results.csv less TIMING, then REPORT.md."""
    rows = list(csv.reader(io.StringIO((out / "results.csv").read_text())))
    keep = [i for i, c in enumerate(rows[0]) if c not in TIMING]
    buf = io.StringIO()
    csv.writer(buf).writerows([[r[i] for i in keep] for r in rows])
    return buf.getvalue().encode() + b"\n" + (out / "REPORT.md").read_bytes()


def leg(tree: Path, study: Path, out: Path, jobs: int) -> tuple[float, float]:
    """One `rigd study` of `tree`: its wall time and the CPU time of all its processes."""
    env = {**os.environ, "PYTHONPATH": str(tree), "RIGD_PURE": "0"}
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "rigd", "study", "--config", str(study), "--out",
                        str(out), "--jobs", str(jobs), "--no-progress"], env=env,
                       cwd=study.parent, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0 or "older than" in p.stderr:
        raise SystemExit(f"benchmarks: {tree}: rigd study failed (exit {p.returncode}): "
                         f"{p.stderr.strip()[-1500:]}")
    return wall, (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)


def run(samples: int, base: Path | None, repeat: int, jobs: int) -> int:
    """Every leg, alternating; the table of wall and CPU time and their ratio."""
    from benchmarks.trees import order

    sides = {"this": ROOT} if base is None else {"base": base, "this": ROOT}
    if base is not None and (base / "config" / "sim.toml").read_text() != SIM.read_text():
        raise SystemExit(f"benchmarks: {base}/config/sim.toml differs from {SIM}: not the "
                         f"same study")
    got: dict[str, list[tuple[float, float]]] = {k: [] for k in sides}
    first: bytes | None = None
    load = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory(prefix="rigd-bench-robustness-") as d:
        study = study_file(Path(d), samples)
        for r in range(repeat):
            for name in order(r, tuple(sides)):
                out = Path(d) / f"{name}-{r}"
                print(f"bench: {name} ({sides[name]}), {r + 1} of {repeat}", file=sys.stderr,
                      flush=True)
                got[name].append(leg(sides[name], study, out, jobs))
                table = exact(out)
                if first is None:
                    first = table
                elif table != first:
                    raise SystemExit(f"benchmarks: {name}'s results ({out}) differ from the "
                                     "first leg's: not the same table")
    load.append(os.getloadavg()[0])
    runs = samples * 6
    print(f"rigd study of config/studies/robustness.toml at samples = {samples} ({runs} runs), "
          f"--jobs {jobs}, {repeat} legs each, alternating; load average {load[0]:.2f} at the "
          f"start, {load[1]:.2f} at the end; results.csv (less {', '.join(TIMING)}) and "
          f"REPORT.md the same bytes in every leg\n")
    print("| tree | wall best | wall median | CPU best | CPU median | CPU a run |\n"
          "|---|---|---|---|---|---|")
    for name, v in got.items():
        w, c = [x for x, _ in v], [y for _, y in v]
        print(f"| {name} ({sides[name]}) | {min(w):.1f} s | {statistics.median(w):.1f} s | "
              f"{min(c):.1f} s | {statistics.median(c):.1f} s | {min(c) / runs:.2f} s |")
    if base is not None:
        b, t = got["base"], got["this"]
        for what, i in (("wall", 0), ("CPU", 1)):
            best = min(x[i] for x in t) / min(x[i] for x in b)
            med = statistics.median(x[i] for x in t) / statistics.median(x[i] for x in b)
            print(f"\n{what} this / base: best {best:.3f}, median {med:.3f} "
                  f"({1 / best:.2f}x faster)", end="")
        print()
    return 0
