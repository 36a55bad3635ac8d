#!/usr/bin/env bash
# The README's test command: set up on a fresh machine, then run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
# on every core (pytest-xdist); a module's tests stay on one worker, with its fixtures
exec .venv/bin/python -m pytest -q -n "${RIGD_TEST_JOBS:-auto}" --dist loadscope "$@"
