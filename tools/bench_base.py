"""Per-tick cost of this checkout against a baseline checkout, side by side in one run.

    .venv/bin/python tools/bench_base.py [--base COMMIT] [--rounds 12] [--instructions]

The baseline is a second git worktree at COMMIT (default: the branch point, the merge-base
of HEAD and main), set up like any checkout (tools/setup.sh: its own .venv, its tick
compiled) under /tmp/rigd-bench-base-<commit>, reused when it is there. Both run the offline
Table 3 scenario of tools/bench.py (config/paper-table3.toml, 150 s at 1 kHz on the virtual
clock, ABLSMC; with the MCAP log as bench.py's `offline` section, and without any sink), as
the daemon (`python -m rigd --json`), interleaved and alternating which side goes first, so a
change in the machine's load falls on both. The figure is the daemon process's CPU time per
tick (the control thread and the log's feeder; the writer is its own process); the ratio is
this / base of the medians, with the best-of ratio beside it. On a shared machine CPU time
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
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TABLE3 = "config/paper-table3.toml"


def git(*args: str, cwd: Path = ROOT) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                          text=True).stdout.strip()


def baseline(commit: str) -> Path:
    """A set-up worktree at `commit` (created once, then reused)."""
    sha = git("rev-parse", commit)
    where = Path(tempfile.gettempdir()) / f"rigd-bench-base-{sha[:10]}"
    if not (where / ".git").exists():
        git("worktree", "add", "--detach", str(where), sha)
    subprocess.run(["bash", "tools/setup.sh"], cwd=where, check=True)
    return where


def run(root: Path, log: bool, tmp: str) -> dict:
    """One Table 3 run of the daemon in checkout `root`: its --json summary."""
    py = root / ".venv" / "bin" / "python"
    cmd = [str(py), "-m", "rigd", "--config", TABLE3, "--json", "--set", "loop.clock=virtual"]
    cmd += ["--log", f"{tmp}/{os.getpid()}-{len(os.listdir(tmp))}.mcap"] if log else ["--no-log"]
    p = subprocess.run(cmd, cwd=root, capture_output=True, text=True,
                       env={**os.environ, "RIGD_PURE": "0"})
    if p.returncode != 0 or not p.stdout.strip():
        raise RuntimeError(f"{root}: {' '.join(cmd)} exited {p.returncode}: {p.stderr[-800:]}")
    s = json.loads(p.stdout)
    if s["tick_modules"]["source"]:
        raise RuntimeError(f"{root}: {s['tick_modules']['source']} tick module(s) ran from "
                           f"source: run its tools/setup.sh")
    return s


def instructions(root: Path, log: bool, tmp: str, short_s: float = 15.0,
                 long_s: float = 45.0) -> float:
    """Instructions per tick of the daemon in checkout `root` (cachegrind, the difference of
    a long and a short Table 3 run over their tick difference; the gc by allocation counts,
    not wall time, so both sides collect alike)."""
    counts = []
    for dur in (short_s, long_s):
        cmd = ["valgrind", "--tool=cachegrind", "--cache-sim=no",
               "--cachegrind-out-file=/dev/null", str(root / ".venv" / "bin" / "python"), "-m",
               "rigd", "--config", TABLE3, "--duration", str(dur), "--json", "--set",
               "loop.clock=virtual", "--set", "loop.gc=normal"]
        cmd += ["--log", f"{tmp}/i-{dur}.mcap"] if log else ["--no-log"]
        p = subprocess.run(cmd, cwd=root, capture_output=True, text=True,
                           env={**os.environ, "RIGD_PURE": "0", "PYTHONHASHSEED": "0"})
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
    commit = args.base or git("merge-base", "HEAD", "main")
    sides = {"base": baseline(commit), "this": ROOT}
    dirty = " + changes" if git("status", "--porcelain", "-uno") else ""
    print(f"base {git('rev-parse', '--short', commit)} ({sides['base']}), this "
          f"{git('rev-parse', '--short', 'HEAD')}{dirty} ({ROOT}); {args.rounds} rounds, "
          f"interleaved", flush=True)
    print("\n| Table 3, 150 s @ 1 kHz, virtual clock | base us/tick (median, best) | this "
          "us/tick (median, best) | this / base (median, best) |\n|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="rigd-bench-") as tmp:
        for log in (True, False):
            us: dict[str, list[float]] = {"base": [], "this": []}
            for r in range(args.rounds):
                for side in (("base", "this") if r % 2 == 0 else ("this", "base")):
                    s = run(sides[side], log, tmp)
                    us[side].append(s["cpu_s"] / s["ticks"] * 1e6)
                    for f in Path(tmp).glob("*.mcap"):
                        f.unlink()
            b, t = us["base"], us["this"]
            bm, tm = statistics.median(b), statistics.median(t)
            la = os.getloadavg()
            print(f"| {'MCAP on (bench.py offline)' if log else 'no sink'} | {bm:.3f}, "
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


if __name__ == "__main__":
    raise SystemExit(main())
