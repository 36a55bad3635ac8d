#!/usr/bin/env bash
# Create .venv (once) and install rigd with its test and tool extras. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip >/dev/null 2>&1 || true
.venv/bin/python -m pip install -q --disable-pip-version-check -e ".[all]" 2>&1 | grep -vE '^(WARNING|DEPRECATION)' || true
.venv/bin/python -c "import rigd, drivers" || { echo "setup failed: rigd not importable" >&2; exit 1; }
