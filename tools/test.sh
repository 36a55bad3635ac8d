#!/usr/bin/env bash
# The README's test command: set up on a fresh machine, then run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
# bytecode cached (Python's default, off in some images): else each of the suite's ~2,000 rigd
# processes compiles rigd's modules again, and each pytest worker its rewritten test modules
unset PYTHONDONTWRITEBYTECODE
# three workers on 2 cores (pytest-xdist; many tests wait on a wall clock, so a third keeps
# the cores busy), a module's tests on one worker with its fixtures, the longest first
# (tests/conftest.py); then, alone, the tests marked quiet (the firmware emulator keeps real
# time). RIGD_TEST_JOBS=0: one process.
par=0 quiet=0
.venv/bin/python -m pytest -q -n "${RIGD_TEST_JOBS:-3}" --dist loadscope -m "not quiet" "$@" \
  || par=$?
.venv/bin/python -m pytest -q -m quiet "$@" || quiet=$?
[ "$par" -eq 5 ] && par=0  # 5: no test of this kind among those asked for
[ "$quiet" -eq 5 ] && quiet=0
exit $((par ? par : quiet))
