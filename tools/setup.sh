#!/usr/bin/env bash
# Create .venv (once) and install rigd with its test and tool extras. Idempotent: re-installs
# only when pyproject.toml changed. Quiet on success; prints pip's log if it fails.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
stamp=.venv/.rigd-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ] || ! .venv/bin/rigd --version >/dev/null 2>&1; then
  .venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip > .venv/pip.log 2>&1 || true
  if ! .venv/bin/python -m pip install -q --disable-pip-version-check -e ".[all]" >> .venv/pip.log 2>&1; then
    cat .venv/pip.log >&2
    echo "setup failed: pip could not install rigd (log above, also in .venv/pip.log)" >&2
    exit 1
  fi
  echo "$want" > "$stamp"
fi
.venv/bin/rigd --version >/dev/null || { echo "setup failed: the rigd command does not run" >&2; exit 1; }
