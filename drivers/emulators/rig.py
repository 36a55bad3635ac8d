"""The plant behind an emulated device: its own clock, a command watchdog, fault timing.

Thread-safe: a protocol server thread and a watchdog poll share one EmulatedRig.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Callable, Sequence

from rigd.drivers.sim.plant import Plant

from .config import EmulatorConfig


Log = Callable[[str], None]


def stdout_log(msg: str) -> None:
    """One write per line, newline included (a line said from a signal handler or another
    thread never lands inside it)."""
    sys.stdout.write(f"rigd emulate: {msg}\n")
    sys.stdout.flush()


class EmulatedRig:
    """Plant time is this object's own monotonic time since construction, not the daemon's."""

    def __init__(self, cfg: EmulatorConfig, n: int, log: Log = stdout_log,
                 time_fn: Callable[[], float] = time.monotonic) -> None:
        self.cfg, self.n, self.log, self._time = cfg, n, log, time_fn
        self.plant = Plant(cfg.plant.plant_params(n))
        self._lock = threading.Lock()
        self._t0 = time_fn()
        self.first_cmd: float | None = None
        self.last_cmd: float | None = None
        self.tripped = False  # watchdog zeroed the pumps and no command came since
        self.trips = 0
        self.commands = 0
        self.zeroed_by: str | None = None  # who last turned running pumps off: host | watchdog
        self._ran = False  # a non-zero command has come

    def now(self) -> float:
        return self._time() - self._t0

    def sample(self) -> list[float]:
        """Sensed levels [cm] at the device's current plant time."""
        with self._lock:
            t = self.now()
            self.plant.advance_to(t)
            return self.plant.measure(t)

    def command(self, u: Sequence[float]) -> None:
        """A pump command [V] from the host: applied now, and it feeds the watchdog."""
        with self._lock:
            t = self.now()
            self.plant.advance_to(t)
            self.plant.command(u)
            self.zeroed_by = "host" if not any(self.plant.cmd) else None
            self.commands += 1
            self.last_cmd = t
            if self.first_cmd is None:
                self.first_cmd = t
                self.log(f"t={t:.3f} first command {self._fmt(u)}")
            if not self._ran and any(self.plant.cmd):
                self._ran = True
                self.log(f"t={t:.3f} pumps on {self._fmt(self.plant.cmd)}")
            if self.tripped:
                self.tripped = False
                self.log(f"t={t:.3f} commands again after a watchdog trip")

    def drive(self, u: Sequence[float]) -> None:
        """Pump voltages from the device's own outputs (firmware in the loop: the MCU's PWM
        through its filter and amplifier), applied now. Not a host command: the device's
        firmware, not this object, keeps the watchdog."""
        with self._lock:
            t = self.now()
            self.plant.advance_to(t)
            self.plant.command(u)

    def contact(self) -> None:
        """The host's first bytes reached a device that does not decode them here (the
        firmware): fault timing starts now, as it does at the first command elsewhere."""
        with self._lock:
            if self.first_cmd is None:
                self.first_cmd = self.now()

    def poll_watchdog(self) -> bool:
        """Zero the pumps if the last command is older than watchdog_s; True when it trips."""
        with self._lock:
            t = self.now()
            if self.last_cmd is None or self.tripped or t - self.last_cmd <= self.cfg.watchdog_s:
                return False
            self.plant.advance_to(t)
            before = list(self.plant.cmd)
            self.plant.command([0.0] * self.n)
            if any(before):
                self.zeroed_by = "watchdog"
            self.tripped = True
            self.trips += 1
        self.log(f"t={t:.3f} watchdog: no command for {t - self.last_cmd:.2f} s "
                 f"(limit {self.cfg.watchdog_s:g} s), pumps {self._fmt(before)} -> "
                 f"{self._fmt(self.pumps)}")
        return True

    def meter(self) -> str:
        """What a ruler on each tank and a voltmeter across each pump read now (the plant's
        levels and pump voltages): a rehearsal's stand-in for them, for `rigd calibrate`
        (`rigd emulate` says it on SIGUSR1)."""
        with self._lock:
            t = self.now()
            self.plant.advance_to(t)
            h, u = list(self.plant.h), list(self.plant.cmd)
        return (f"t={t:.3f} meter: levels [{', '.join(f'{v:.5f}' for v in h)}] cm, pumps "
                f"[{', '.join(f'{v:.5f}' for v in u)}] V")

    @property
    def pumps(self) -> list[float]:
        return list(self.plant.cmd)

    def fault(self) -> str | None:
        """The configured fault mode while it is active, else None."""
        f = self.cfg.fault
        if f.mode == "none" or self.first_cmd is None:
            return None
        age = self.now() - self.first_cmd
        return f.mode if f.after_s <= age < f.end_s else None

    def summary(self) -> str:
        state = (f"zeroed by {self.zeroed_by}" if self.zeroed_by else
                 "still on" if any(self.pumps) else "never on")
        return (f"t={self.now():.3f} stopped: {self.commands} commands, {self.trips} watchdog "
                f"trip(s), pumps {self._fmt(self.pumps)} ({state})")

    @staticmethod
    def _fmt(u: Sequence[float]) -> str:
        return "[" + ", ".join(f"{v:.3f}" for v in u) + "] V"
