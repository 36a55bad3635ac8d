"""CAN driver: sensor frames arrive on python-can's Notifier thread and the freshest of each id
is kept; read() uses it and flags it stale past `stale_s`; write() sends the command frames.

python-can 4.6 facts this relies on: the Notifier's thread hands an exception of bus.recv to
the listener's on_error and then calls recv again (so a dead adapter would spin it: on_error
throttles); interfaces raise can.CanError subclasses, but slcan also lets pyserial's errors
and a ValueError from an unparseable adapter line through, and its shutdown() writes "C" to
the adapter first (which fails when the adapter is gone, before the port is closed).
"""

from __future__ import annotations

import time
from typing import Sequence

from ..base import (Driver, DriverConnectionError, DriverError, DriverProtocolError,
                    DriverTimeoutError, Reading)
from ..calibration import Calibration
from . import frames
from .config import NOTIFIER_POLL_S, CanDriverConfig


class _Latest:
    """The Notifier-side listener: freshest payload per sensor id, and the first bad frame."""

    def __init__(self, lengths: dict[int, int]) -> None:
        self.lengths = lengths
        self.data: dict[int, tuple[bytes, float]] = {}
        self.fault: DriverError | None = None
        self.link_errors: tuple[type[BaseException], ...] = (OSError,)  # + can.CanError

    def __call__(self, msg) -> None:  # can.Listener protocol: Notifier calls listeners
        need = self.lengths.get(msg.arbitration_id)
        if need is None:
            return
        if msg.is_error_frame or msg.is_remote_frame or len(msg.data) < need:
            if self.fault is None:
                self.fault = DriverProtocolError(
                    f"malformed sensor frame 0x{msg.arbitration_id:X}: {len(msg.data)} data "
                    f"byte(s), expected {need}" + (" (error frame)" if msg.is_error_frame else ""))
            return
        self.data[msg.arbitration_id] = (bytes(msg.data), time.monotonic())

    def on_error(self, exc: Exception) -> None:
        """An exception in the Notifier's thread: the adapter or the link failed (a CanError or
        an OSError, pyserial's included), or what the adapter sent could not be parsed."""
        if self.fault is None:
            if isinstance(exc, self.link_errors):
                self.fault = DriverConnectionError(f"CAN bus error: {exc}")
            else:
                self.fault = DriverProtocolError(f"CAN adapter sent what python-can cannot "
                                                 f"parse: {type(exc).__name__}: {exc}")
        time.sleep(NOTIFIER_POLL_S)  # the Notifier calls recv again at once: do not spin


class CanDriver(Driver):
    kind = "can"
    config_model = CanDriverConfig

    def __init__(self, config: CanDriverConfig, n_tanks: int) -> None:
        self.config, self.n = config, n_tanks
        self.levels, self.pumps = config.levels[:n_tanks], config.pumps[:n_tanks]
        self.cal = Calibration(self.levels, self.pumps)
        self.listener = _Latest(frames.frame_lengths(self.levels))
        self._ext = {s.id: s.extended for s in self.pumps}
        self._lengths = frames.frame_lengths(self.pumps)  # the pump frames' layout, fixed
        self.bus = None
        self._notifier = None
        self._message = None
        self._can_error: tuple[type[BaseException], ...] = (OSError,)
        self._link_down = False  # a link failure was met (and raised, or logged by the loop)

    def open(self) -> None:
        import can  # python-can, only when this driver is chosen

        c = self.config
        self._message, self._can_error = can.Message, (can.CanError, OSError)
        self.listener.link_errors = self._can_error
        try:
            self.bus = can.Bus(**c.bus_kwargs())
            self.bus.set_filters([{"can_id": i, "can_mask": 0x1FFFFFFF}
                                  for i in self.listener.lengths])
            self._notifier = can.Notifier(self.bus, [self.listener], timeout=NOTIFIER_POLL_S)
        except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
            self._link_down = True  # close() releases what was opened, quietly
            raise DriverConnectionError(f"{c.where()}: cannot open: {exc}") from None

    def activate(self) -> None:
        """Wait for one frame of every sensor id: no node, no run."""
        c, L = self.config, self.listener
        deadline = time.monotonic() + c.timeout_s
        while len(L.data) < len(L.lengths) and L.fault is None:
            if time.monotonic() > deadline:
                missing = [f"0x{i:X}" for i in L.lengths if i not in L.data]
                raise DriverConnectionError(f"{c.where()}: no sensor frame {', '.join(missing)} "
                                            f"within {c.timeout_s:g} s: is the node on the bus?")
            time.sleep(0.002)
        if L.fault is not None:
            raise L.fault

    def read(self, t: float) -> Reading:
        L, c = self.listener, self.config
        if L.fault is not None:
            raise L.fault
        now = time.monotonic()
        raw, stale = [], []
        for s in self.levels:
            data, at = L.data[s.id]
            age = now - at
            if age > c.timeout_s:
                raise DriverTimeoutError(f"{c.where()}: no sensor frame 0x{s.id:X} for "
                                         f"{age * 1e3:.0f} ms (limit {c.timeout_s * 1e3:g} ms)")
            stale.append(age > c.stale_s)
            raw.append(frames.unpack(data, s))
        return Reading(t, self.cal.levels(raw), "stale" if any(stale) else "ok", stale)

    def write(self, t: float, u: Sequence[float]) -> None:
        payloads = frames.pack(self.pumps, self.cal.pump_raw(u), self._lengths)
        try:
            for fid, data in payloads.items():
                self.bus.send(self._message(arbitration_id=fid, data=data,
                                            is_extended_id=self._ext[fid]),
                              timeout=self.config.timeout_s)  # longer: a link fault
        except self._can_error as exc:
            self._link_down = True
            raise DriverConnectionError(f"{self.config.where()}: send failed: {exc}") from None

    def safe_state(self) -> None:
        """0 V in every pump frame, each send bounded by timeout_s; never raises."""
        if self.bus is None:
            return
        try:
            self.write(0.0, [0.0] * self.n)
        except Exception:  # noqa: BLE001 - never raises
            pass  # best effort; the node's watchdog zeroes its pumps

    def close(self) -> None:
        """Release the bus and the Notifier. A failure to shut the bus down is a
        DriverConnectionError, unless the link was already known to be down (then it is that
        fault again, reported by the call that met it)."""
        notifier, bus = self._notifier, self.bus
        self._notifier = self.bus = None
        try:
            if notifier is not None:
                notifier.stop(self.config.timeout_s + NOTIFIER_POLL_S)
            if bus is not None:
                bus.shutdown()
        except self._can_error as exc:
            if not (self._link_down or self.listener.fault is not None):
                raise DriverConnectionError(f"{self.config.where()}: shutdown: {exc}") from None
