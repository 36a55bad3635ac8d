"""The simulated rig's hardware sample clock, for device-paced loops (loop.clock = "device").

A DAQ with a sample clock latches its inputs at t0 + k period on its own oscillator; a blocking
read returns the newest latched sample and its timestamp. Here the oscillator is the host's
monotonic clock: wait() sleeps until the next edge (the last `spin_s` busy-waited, as a
hardware interrupt would be punctual), and a caller that comes back more than a period late
gets the newest edge at once, as a DAQ's single-sample buffer would give it.
"""

from __future__ import annotations

import time
from typing import Callable


class SampleClock:
    def __init__(self, period_s: float, spin_s: float = 200e-6,
                 time_ns: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.period_ns, self.spin_ns = int(round(period_s * 1e9)), int(spin_s * 1e9)
        self._time_ns, self._sleep = time_ns, sleep
        self._t0: int | None = None
        self._k = -1  # index of the last edge handed out

    def wait(self, timeout_s: float) -> int:
        """Block until the next sample edge; return its time [monotonic ns]. The simulated
        oscillator never stops, so timeout_s (the protocol's, for real devices) never fires."""
        now = self._time_ns()
        if self._t0 is None:
            self._t0 = now
        newest = (now - self._t0) // self.period_ns  # the last edge already passed
        if newest > self._k:  # caller late: the newest latched sample, no waiting
            self._k = newest
            return self._t0 + newest * self.period_ns
        self._k += 1
        edge = self._t0 + self._k * self.period_ns
        rest = edge - now - self.spin_ns
        if rest > 0:
            self._sleep(rest * 1e-9)
        while self._time_ns() < edge:
            pass
        return edge
