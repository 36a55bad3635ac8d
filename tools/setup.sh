#!/usr/bin/env bash
# Create .venv (once) and install rigd with its test and tool extras. Idempotent: re-installs
# only when pyproject.toml changed, then compiles the tick's modules that changed (tools/
# compile.py), then builds the firmware (tools/build_firmware.sh; --no-firmware: not now, CI does
# it once its AVR packages are installed). Quiet on success; prints the installer's or the
# compiler's log if it fails.
set -euo pipefail
firmware=1
[ "${1:-}" = --no-firmware ] && firmware=0
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
stamp=.venv/.rigd-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ] || ! .venv/bin/rigd --version >/dev/null 2>&1; then
  # uv installs the same packages as pip from the same index, several times faster (2 min of
  # a fresh set-up's 5 here); pip does it where uv cannot be had
  pip=(.venv/bin/python -m pip install -q --disable-pip-version-check)
  if "${pip[@]}" --upgrade pip uv > .venv/pip.log 2>&1; then
    pip=(.venv/bin/uv pip install -q --python .venv/bin/python)
  fi
  if ! "${pip[@]}" -e ".[all]" >> .venv/pip.log 2>&1; then
    cat .venv/pip.log >&2
    echo "setup failed: could not install rigd (log above, also in .venv/pip.log)" >&2
    exit 1
  fi
  echo "$want" > "$stamp"
fi
# the tick's modules compiled in place (optional: without a C compiler rigd runs as plain Python)
if ! .venv/bin/python tools/compile.py > .venv/compile.log 2>&1; then
  tail -n 30 .venv/compile.log >&2
  echo "setup: compiling the tick's modules failed (log above, also in .venv/compile.log);" \
       "rigd runs as plain Python" >&2
  .venv/bin/python tools/compile.py --clean > /dev/null
fi
# rigd's bytecode, written once (where PYTHONDONTWRITEBYTECODE is set, every start compiled it)
.venv/bin/python -m compileall -q -j 0 rigd drivers > /dev/null || true
# the serial DAQ firmware and its simavr harness (optional: skipped, and said, without the AVR
# toolchain; RIGD_REQUIRE_FIRMWARE=1 makes that an error)
[ "$firmware" = 1 ] && bash tools/build_firmware.sh
.venv/bin/rigd --version >/dev/null || { echo "setup failed: the rigd command does not run" >&2; exit 1; }
