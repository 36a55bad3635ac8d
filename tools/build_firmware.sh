#!/usr/bin/env bash
# Build the serial DAQ firmware (tools/rigdaq, arduino-mk) and the simavr harness that runs it
# in the firmware-in-the-loop emulator (drivers/emulators/avr_hil.c), into build/firmware/.
# Run by tools/setup.sh; make rebuilds only what changed. Without the AVR toolchain or simavr
# it says what is missing and skips (exit 0), unless RIGD_REQUIRE_FIRMWARE=1 (CI): then it fails.
set -euo pipefail
cd "$(dirname "$0")/.."
out=build/firmware
pkgs="gcc-avr avr-libc arduino-core-avr arduino-mk simavr libsimavr-dev"
missing=()
command -v avr-gcc >/dev/null || missing+=(avr-gcc)
[ -f /usr/share/arduino/Arduino.mk ] || missing+=(arduino-mk)
[ -d /usr/share/arduino/hardware/arduino/avr/cores/arduino ] || missing+=(arduino-core-avr)
[ -f /usr/include/simavr/sim_avr.h ] || missing+=(libsimavr-dev)
command -v cc >/dev/null || missing+=(cc)
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: firmware build skipped: ${missing[*]} missing (apt-get install $pkgs);" \
       "the firmware-in-the-loop tests will skip" >&2
  [ "${RIGD_REQUIRE_FIRMWARE:-}" = 1 ] && { echo "setup: RIGD_REQUIRE_FIRMWARE=1: failing" >&2; exit 1; }
  exit 0
fi
mkdir -p "$out"
# -j: the Arduino core's two dozen files on every core
if ! make -C tools/rigdaq -s -j "$(nproc)" OBJDIR="$PWD/$out" > "$out/make.log" 2>&1; then
  tail -n 30 "$out/make.log" >&2
  echo "setup: the firmware did not build (log above, also in $out/make.log)" >&2
  exit 1
fi
lib=$out/libavr_hil.so src=drivers/emulators/avr_hil.c
if [ ! -f "$lib" ] || [ "$src" -nt "$lib" ]; then
  cc -O2 -Wall -Wextra -shared -fPIC -o "$lib" "$src" $(pkg-config --cflags --libs simavr 2>/dev/null || echo -lsimavr) \
    || { echo "setup: the simavr harness did not build ($src)" >&2; exit 1; }
fi
