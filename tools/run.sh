#!/usr/bin/env bash
# The README's main-job command: set up on a fresh machine, then run the default job
# (the paper's real-time scenario on the simulated rig; extra arguments go to rigd).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
[ $# -gt 0 ] || set -- --config config/sim.toml
exec .venv/bin/rigd "$@"
