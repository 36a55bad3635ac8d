#!/usr/bin/env bash
# The README's test command: set up on a fresh machine, then run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
# on every core (pytest-xdist; a third worker on 2 cores was no faster and starved the
# firmware emulator); a module's tests stay on one worker, with its fixtures.
# RIGD_TEST_JOBS=0: one process
exec .venv/bin/python -m pytest -q -n "${RIGD_TEST_JOBS:-auto}" --dist loadscope "$@"
