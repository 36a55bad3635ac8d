"""Serial DAQ driver: one request/response transaction per read and per write (PROTOCOL.md).

Resynchronises by itself: bytes before a frame start are dropped, answers to older requests
(wrong sequence number) are skipped, and a request is re-sent up to `retries` times. Only a
link that stays silent or garbled through every retry is a fault (timeout / protocol). Every
pyserial or OS failure of the port (termios's included: it is no OSError) is a
DriverConnectionError, whichever call meets it.
"""

from __future__ import annotations

import termios
import time
from typing import Sequence

from ..base import (Driver, DriverConnectionError, DriverProtocolError, DriverTimeoutError,
                    Reading)
from ..calibration import Calibration
from . import protocol
from .config import SerialDriverConfig

ANSWER = {"I": "I", "R": "D", "W": "A"}  # request -> the answer's command letter


class SerialDriver(Driver):
    kind = "serial"
    config_model = SerialDriverConfig

    def __init__(self, config: SerialDriverConfig, n_tanks: int) -> None:
        self.config, self.n = config, n_tanks
        self.cal = Calibration(config.levels[:n_tanks], config.pumps[:n_tanks])
        self._ser = None
        self._seq = 0
        self.flags = 0  # device status bits of the last answer (PROTOCOL.md)
        self.resyncs = 0  # frames dropped and recovered from, for diagnostics
        self._unused: list[int] = []  # W carries every output the device has: these at 0
        self._link_errors: tuple[type[BaseException], ...] = (OSError, termios.error)

    def open(self) -> None:
        import serial  # pyserial, only when this driver is chosen

        c = self.config
        try:
            self._ser = serial.serial_for_url(c.port, baudrate=c.baudrate, timeout=c.timeout_s,
                                              write_timeout=c.timeout_s)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DriverConnectionError(f"serial port {c.port}: cannot open: {exc}") from None
        self._link_errors = (serial.SerialException, OSError, termios.error)
        if c.boot_s:
            time.sleep(c.boot_s)  # the board reboots on open (DTR); what it says then is not ours
        try:
            self._ser.reset_input_buffer()
        except self._link_errors as exc:
            raise DriverConnectionError(f"serial port {c.port}: {exc}") from None
        try:
            f = self._transact("I")
        except DriverTimeoutError as exc:
            raise DriverConnectionError(f"serial port {c.port}: no DAQ answers ({exc}); is the "
                                        "firmware running at this baud rate?") from None
        if len(f) < 6 or f[2] != protocol.FIRMWARE or not (f[4].isdigit() and f[5].isdigit()):
            raise DriverProtocolError(f"serial port {c.port}: not a {protocol.FIRMWARE} device: "
                                      f"{f}")
        n_ai, n_ao = int(f[4]), int(f[5])
        if n_ai < self.n or n_ao < self.n:
            raise DriverProtocolError(f"serial port {c.port}: device has {n_ai} AI / {n_ao} AO, "
                                      f"the rig needs {self.n} of each")
        self._unused = [0] * (n_ao - self.n)

    def read(self, t: float) -> Reading:
        f = self._transact("R")
        try:
            raw = [int(v) for v in f[3:3 + self.n]]
        except ValueError:
            raise DriverProtocolError(f"serial: bad AI values in {f}") from None
        if len(raw) < self.n:
            raise DriverProtocolError(f"serial: {len(raw)} AI values, expected {self.n}: {f}")
        return Reading(t, self.cal.levels(raw), "ok" if not self.flags else f"flags={self.flags:x}")

    def write(self, t: float, u: Sequence[float]) -> None:
        self._transact("W", protocol.counts(self.cal.pump_raw(u)) + self._unused)

    def safe_state(self) -> None:
        """One W of 0 V, no retry: at most 3 * timeout_s (see link_fault_bound_s)."""
        if self._ser is None:
            return
        try:
            self._transact("W", protocol.counts(self.cal.pump_raw([0.0] * self.n)) + self._unused,
                           retries=0)
        except Exception:  # noqa: BLE001 - never raises
            pass  # best effort: the device's watchdog zeroes the pumps when the link is gone

    def close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except self._link_errors as exc:
                raise DriverConnectionError(f"serial port {self.config.port}: close: "
                                            f"{exc}") from None

    # ---- one transaction ----------------------------------------------------------------------
    def _transact(self, cmd: str, args: Sequence[int] = (), retries: int | None = None) -> list[str]:
        """Send cmd, return the fields of its answer; re-sends after a timeout or a bad frame."""
        ser, c = self._ser, self.config
        answer = ANSWER[cmd]
        problems: list[str] = []
        tries = (c.retries if retries is None else retries) + 1
        seen = 0  # problems before the last attempt
        cut = ""  # the last attempt's frame cut short: its read timed out mid-line
        for _ in range(tries):
            seen, cut = len(problems), ""
            self._seq = (self._seq + 1) & 0xFF
            seq = str(self._seq)
            try:
                if problems:
                    ser.reset_input_buffer()
                ser.write(protocol.encode(cmd, seq, *args))
                deadline = time.monotonic() + c.timeout_s
                while True:
                    line = ser.read_until(b"\n", protocol.MAX_LINE)
                    if line and line[-1:] != b"\n" and len(line) < protocol.MAX_LINE:
                        # the whole timeout passed mid-line: the link went quiet (a device
                        # slow or gone), not a garbled frame
                        cut = f"a frame cut short: {line[:32]!r}"
                        break
                    if line:
                        try:
                            f = protocol.decode(line)
                        except protocol.FrameError as exc:
                            problems.append(f"{exc.kind}: {exc}")
                            self.resyncs += 1
                            f = None
                        if f is not None and len(f) >= 2 and f[1] == seq:
                            if f[0] == answer:
                                if cmd == "I":
                                    return f
                                flags = _hex(f[2] if len(f) > 2 and f[2] else "0")
                                if flags is not None:
                                    self.flags = flags
                                    return f
                                problems.append(f"bad status flags in {f}")
                                break
                            if f[0] == "E":
                                problems.append(f"error response {','.join(f[2:])}")
                                break
                            problems.append(f"unexpected answer {f}")
                        # else: an answer to an older request: skip it
                    if time.monotonic() >= deadline or not line:
                        break
            except self._link_errors as exc:
                raise DriverConnectionError(f"serial port {c.port}: link lost: {exc}") from None
            except ValueError as exc:  # pyserial: operation on a closed port
                raise DriverConnectionError(f"serial port {c.port}: {exc}") from None
        if len(problems) > seen:  # the last attempt got bad frames: the link garbles
            raise DriverProtocolError(f"serial {cmd} request: no valid answer in {tries} "
                                      f"attempt(s); last: {problems[-1]}")
        # the last attempt got nothing: the link is silent now, whatever came before (a frame
        # cut short as the line went quiet)
        last = cut or (problems[-1] if problems else "")
        before = f"; before that: {last}" if last else ""
        raise DriverTimeoutError(f"serial {cmd} request: no answer within {c.timeout_s * 1e3:g} "
                                 f"ms, {tries} attempt(s){before}")


def _hex(text: str) -> int | None:
    try:
        return int(text, 16)
    except ValueError:
        return None
