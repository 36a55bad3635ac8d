"""The suite's CPU by test module, from a run with RIGD_TEST_CPU=DIR (tests/support/
cpu_profile.py): `python tools/test_cpu.py DIR [--top N]`: CPU seconds per module (the pytest
process's own, its waited-for children's, their sum), the processes it started by command,
and the whole run's CPU (every pytest process and its children)."""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path


def _refuse(why: str) -> None:
    """Bad input: one line naming it, exit 2."""
    print(f"test_cpu: {why}", file=sys.stderr)
    raise SystemExit(2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=Path)
    ap.add_argument("--top", type=int, default=15)
    a = ap.parse_args()
    cpu: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0, 0.0])
    procs: dict[str, Counter] = defaultdict(Counter)
    total = [0.0, 0.0]  # the controllers' own and their children's (the workers included)
    if not a.dir.is_dir():
        _refuse(f"{a.dir}: not a directory (RIGD_TEST_CPU=DIR's DIR)")
    for f in sorted(a.dir.glob("*.json")):
        if not f.is_file() or f.is_symlink():  # a FIFO would block the read: not a profile
            continue
        try:
            d = json.loads(f.read_text())
            if d["worker"] == "main":
                total[0] += d["total"]["self"]
                total[1] += d["total"]["children"]
            for m, row in d["modules"].items():
                cpu[m] = [x + y for x, y in zip(cpu[m], row)]
            for m, c in d["procs"].items():
                procs[m].update(c)
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            _refuse(f"{f}: not a profile tests/support/cpu_profile.py wrote "
                    f"({type(exc).__name__}: {exc})")
    rows = sorted(cpu.items(), key=lambda kv: -(kv[1][0] + kv[1][1]))
    print(f"{'module':52} {'self':>7} {'kids':>7} {'cpu s':>7} {'wall s':>7}  procs")
    for m, (s, c, w) in rows[:a.top]:
        top = ", ".join(f"{k} {n}" for k, n in procs[m].most_common(3))
        print(f"{m:52} {s:7.1f} {c:7.1f} {s + c:7.1f} {w:7.1f}  {top}")
    in_tests = sum(s + c for s, c, _ in cpu.values())
    print(f"modules: {len(cpu)}, in tests {in_tests:.0f} CPU s; all pytest processes and their "
          f"children {total[0] + total[1]:.0f} CPU s (controllers {total[0]:.0f}, their children "
          f"{total[1]:.0f})")
    allp = Counter()
    for c in procs.values():
        allp.update(c)
    print("processes started: " + ", ".join(f"{k} {n}" for k, n in allp.most_common(14))
          + f"; {sum(allp.values())} in all")


if __name__ == "__main__":
    main()
