"""ctypes binding of the simavr harness (avr_hil.c, built by tools/build_firmware.sh): one
emulated AVR whose UART0 is a pty master, paced to the wall clock.

ctypes on a shared library, not a harness process with a pipe protocol of its own: the MCU's
registers, ADC inputs and cycle count are plain calls from the emulator's thread, with nothing
to keep in sync between two processes, and ctypes releases the GIL while the AVR runs.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from rigd.errors import RigdError
ROOT = Path(__file__).resolve().parents[2]
BUILD = ROOT / "build" / "firmware"
LIBRARY = BUILD / "libavr_hil.so"
ELF = BUILD / "rigdaq.elf"  # tools/rigdaq built by the same script

LINE = {"pass": 0, "mute": 1, "noise": 2, "flip": 3}  # what the wire does to the device's bytes
STOPPED = {6: "done (the firmware stopped)", 7: "crashed"}  # simavr's cpu_Done, cpu_Crashed

# ATmega328P data-space addresses (datasheet, register summary)
PORTB, TCCR1A, TCCR1B, ICR1L, OCR1AL, OCR1BL = 0x25, 0x80, 0x81, 0x86, 0x88, 0x8A


class AvrError(RigdError, RuntimeError):
    pass


def missing() -> str | None:
    """Why the firmware emulator cannot run here (None: the build is there)."""
    for path in (LIBRARY, ELF):
        if not path.exists():
            return f"{path} is not built (bash tools/build_firmware.sh; needs Debian's gcc-avr " \
                   "avr-libc arduino-core-avr arduino-mk simavr libsimavr-dev)"
    return None


def _lib() -> ctypes.CDLL:
    why = missing()
    if why is not None and not LIBRARY.exists():
        raise AvrError(why)
    lib = ctypes.CDLL(str(LIBRARY))
    h, u8, u16, u32, u64, c_int = (ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint16,
                                   ctypes.c_uint32, ctypes.c_uint64, ctypes.c_int)
    sigs = {
        "hil_open": (h, [ctypes.c_char_p, ctypes.c_char_p, u32, u32, u32, u32,
                         ctypes.c_char_p, ctypes.c_size_t]),
        "hil_close": (None, [h]), "hil_attach": (None, [h, c_int]),
        "hil_line": (None, [h, c_int]), "hil_sync": (None, [h]),
        "hil_run": (c_int, [h, u64]), "hil_adc": (None, [h, c_int, u32]),
        "hil_cycle": (u64, [h]), "hil_peek": (u8, [h, u16]),
        "hil_rx_bytes": (u64, [h]), "hil_tx_bytes": (u64, [h]), "hil_sleeps": (u64, [h]),
        "hil_max_lag_s": (ctypes.c_double, [h]),
    }
    for name, (res, args) in sigs.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    return lib


class Avr:
    """One MCU. Every call comes from one thread (the emulator's), so the harness needs no
    locks; run() releases the GIL."""

    def __init__(self, elf: Path, mcu: str, f_cpu: int, vcc_v: float, avcc_v: float,
                 aref_v: float) -> None:
        self._lib = _lib()
        err = ctypes.create_string_buffer(256)
        self._h = self._lib.hil_open(str(elf).encode(), mcu.encode(), f_cpu,
                                     round(vcc_v * 1e3), round(avcc_v * 1e3),
                                     round(aref_v * 1e3), err, len(err))
        if not self._h:
            raise AvrError(err.value.decode(errors="replace"))
        self.f_cpu = f_cpu

    def close(self) -> None:
        if self._h:
            self._lib.hil_close(self._h)
            self._h = None

    def attach(self, fd: int) -> None:
        """UART0's host end: a pty master (-1 pulls the cable)."""
        self._lib.hil_attach(self._h, fd)

    def line(self, mode: str) -> None:
        self._lib.hil_line(self._h, LINE[mode])

    def sync(self) -> None:
        """Pace from now on: the MCU's time and the wall clock agree at this instant."""
        self._lib.hil_sync(self._h)

    def run_to(self, cycle: int) -> None:
        state = self._lib.hil_run(self._h, cycle)
        if state in STOPPED:
            raise AvrError(f"the AVR {STOPPED[state]} at cycle {self.cycle}")

    def adc(self, channel: int, volts: float) -> None:
        self._lib.hil_adc(self._h, channel, max(0, round(volts * 1e3)))

    @property
    def cycle(self) -> int:
        return self._lib.hil_cycle(self._h)

    def peek(self, addr: int) -> int:
        return self._lib.hil_peek(self._h, addr)

    def peek16(self, addr: int) -> int:
        return self.peek(addr) | self.peek(addr + 1) << 8

    @property
    def rx_bytes(self) -> int:
        """Bytes the host has sent into UART0 so far."""
        return self._lib.hil_rx_bytes(self._h)

    def stats(self) -> dict[str, float]:
        lib, h = self._lib, self._h
        return {"rx_bytes": lib.hil_rx_bytes(h), "tx_bytes": lib.hil_tx_bytes(h),
                "sleeps": lib.hil_sleeps(h), "max_lag_s": lib.hil_max_lag_s(h)}
