#!/usr/bin/env bash
# The README's test command: set up on a fresh machine, then run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
# bytecode cached (Python's default, off in some images): else each of the suite's ~2,000 rigd
# processes compiles rigd's modules again, and each pytest worker its rewritten test modules
unset PYTHONDONTWRITEBYTECODE
# first, alone, the tests marked quiet (the firmware emulator keeps real time); their collection
# also writes the rewritten test modules' bytecode, which the workers then load instead of each
# rewriting every module again. Then the rest on three workers on 2 cores (pytest-xdist; many
# tests wait on a wall clock, so a third keeps the cores busy), a module's tests on one worker
# with its fixtures, in collection order: the longest first (tests/conftest.py LONG_FIRST;
# --no-loadscope-reorder, else xdist hands out the modules with the most tests first and the
# long ones of few tests run last, alone). RIGD_TEST_JOBS=0: one process.
par=0 quiet=0
.venv/bin/python -m pytest -q -m quiet "$@" || quiet=$?
.venv/bin/python -m pytest -q -n "${RIGD_TEST_JOBS:-3}" --dist loadscope --no-loadscope-reorder \
  -m "not quiet" "$@" || par=$?
[ "$par" -eq 5 ] && par=0  # 5: no test of this kind among those asked for
[ "$quiet" -eq 5 ] && quiet=0
exit $((par ? par : quiet))
