"""The runner: `python -m benchmarks CASE [case options]`, `python -m benchmarks --list`.

Only the named case is imported, so a case's heavy libraries (Dask, python-control, valgrind
runs) cost nothing to the others, and --list reads each case's docstring without importing it.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import os
import sys
from pathlib import Path

from benchmarks import CASES

USAGE = ("usage: python -m benchmarks CASE [options]   (python -m benchmarks CASE --help: the "
         "case's options)\n       python -m benchmarks --list")


def summary(name: str) -> str:
    """A case's description on one line: the first paragraph of its module's docstring."""
    spec = importlib.util.find_spec(CASES[name])
    doc = ast.get_docstring(ast.parse(Path(spec.origin).read_text())) or ""
    return doc.split("\n\n")[0].replace("\n", " ")


def main(argv: list[str]) -> int:
    try:
        code = dispatch(argv)
        sys.stdout.flush()  # here, not at exit, where a reader gone is a message of its own
        return code
    except KeyboardInterrupt:  # Ctrl-C on a long case: stopped, no traceback
        print("benchmarks: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `python -m benchmarks --list | head -1`: the reader has enough
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # the rest, unsaid
        return 0


def dispatch(argv: list[str]) -> int:
    """Run the case argv names with the rest of argv, or list the cases."""
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE, file=sys.stdout if argv else sys.stderr)
        print("\ncases: " + ", ".join(CASES), file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    if argv[0] == "--list":
        width = max(map(len, CASES))
        for name in CASES:
            print(f"{name:<{width}}  {summary(name)}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in CASES:
        print(f"benchmarks: no case {name!r}; the cases: {', '.join(CASES)}", file=sys.stderr)
        return 2
    sys.argv[0] = f"python -m benchmarks {name}"  # the prog the case's --help names
    return importlib.import_module(CASES[name]).main(rest) or 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
