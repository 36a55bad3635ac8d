"""The loop's clocks. Both hand out ticks the same way, so one loop serves the daemon and the
offline simulation.

WallClock: absolute deadlines t0 + k period on time.monotonic_ns (next += period, no drift);
sleeps until `spin` before the deadline, then busy-waits; a missed deadline is handled by an
explicit policy (catch_up: run the missed ticks at once; skip: realign to the next future
deadline) and always counted. dt handed to the controller is the measured time since the last
tick. Time and sleep are injectable, so tests drive it with a fake time source.

VirtualClock: t_k = k period exactly, as fast as possible or paced at `speed` x real time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable


@dataclass(slots=True)
class Tick:
    k: int = -1  # deadline index: t_sched = k period
    t: float = 0.0  # rig time of this tick [s]
    dt: float = 0.0  # measured time since the previous tick [s] (0 on the first)
    lateness_ns: int = 0  # start - deadline
    skipped: int = 0  # deadlines dropped just before this tick (skip policy)


class VirtualClock:
    virtual = True

    def __init__(self, period_s: float, speed: float = 0.0,
                 time_ns: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.period_s, self.speed = period_s, speed
        self._time_ns, self._sleep = time_ns, sleep
        self.tick = Tick()
        self._w0 = 0

    def start(self) -> None:
        self._w0 = self._time_ns()
        self.tick = Tick()

    def next(self) -> Tick:
        tk = self.tick
        tk.k += 1
        t = tk.k * self.period_s
        tk.dt = t - tk.t if tk.k else 0.0
        tk.t = t
        if self.speed > 0.0:  # pace rig time at speed x wall time
            ahead = t / self.speed - (self._time_ns() - self._w0) * 1e-9
            if ahead > 0.0:
                self._sleep(ahead)
        return tk


class WallClock:
    virtual = False

    def __init__(self, period_s: float, overrun: str = "catch_up", spin_s: float = 200e-6,
                 time_ns: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if overrun not in ("catch_up", "skip"):
            raise ValueError(f"overrun policy must be catch_up or skip, got {overrun!r}")
        self.period_ns = int(round(period_s * 1e9))
        self.overrun, self.spin_ns = overrun, int(spin_s * 1e9)
        self._time_ns, self._sleep = time_ns, sleep
        self.tick = Tick()
        self._t0 = 0
        self._last = 0

    def start(self) -> None:
        self._t0 = self._time_ns()
        self.tick = Tick()

    def next(self) -> Tick:
        tk = self.tick
        now_f = self._time_ns
        k = tk.k + 1
        deadline = self._t0 + k * self.period_ns
        now = now_f()
        skipped = 0
        if now >= deadline + self.period_ns and self.overrun == "skip" and k > 0:
            skipped = (now - deadline) // self.period_ns  # whole periods already gone
            k += skipped
            deadline += skipped * self.period_ns
        if now < deadline:
            wait = deadline - now - self.spin_ns
            if wait > 0:
                self._sleep(wait * 1e-9)
            now = now_f()
            while now < deadline:  # spin the last stretch
                now = now_f()
        tk.k, tk.skipped = k, skipped
        tk.lateness_ns = now - deadline
        tk.t = (now - self._t0) * 1e-9
        tk.dt = (now - self._last) * 1e-9 if k else 0.0
        self._last = now
        return tk
