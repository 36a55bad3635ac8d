#!/usr/bin/env bash
# The benchmark command (docs/realtime.md): set up on a fresh machine, then print rigd's real-time
# table (the realtime case of `python -m benchmarks`; --short for a ~3 min run, --json OUT for the
# rows as data).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
exec .venv/bin/python -m benchmarks realtime "$@"
