#!/usr/bin/env bash
# The README's test command: set up on a fresh machine, then run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
# bytecode cached (Python's default, off in some images): else each of the suite's ~2,000 rigd
# processes compiles rigd's modules again, and each pytest worker its rewritten test modules
unset PYTHONDONTWRITEBYTECODE
# on every core (pytest-xdist; a third worker on 2 cores was no faster and starved the
# firmware emulator); a module's tests stay on one worker, with its fixtures.
# RIGD_TEST_JOBS=0: one process
exec .venv/bin/python -m pytest -q -n "${RIGD_TEST_JOBS:-auto}" --dist loadscope "$@"
