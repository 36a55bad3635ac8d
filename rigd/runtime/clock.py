"""The loop's clocks. Both hand out ticks the same way, so one loop serves the daemon and the
offline simulation.

WallClock: absolute deadlines t0 + k period on time.monotonic_ns (next += period, no drift);
sleeps until `spin` before the deadline, then busy-waits; a missed deadline is handled by an
explicit policy (catch_up: run the missed ticks at once; skip: realign to the next future
deadline) and always counted. dt handed to the controller is the measured time since the last
tick. Time and sleep are injectable, so tests drive it with a fake time source.

VirtualClock: t_k = k period exactly, as fast as possible or paced at `speed` x real time.

DeviceClock: device-paced (Quanser's hardware-clock tasks, ros2_control's blocking read): the
driver's sample clock blocks until the device has latched the next sample and returns its
timestamp; t is that timestamp, lateness the pick-up delay after it, and samples the device
made while the loop was busy are counted as skipped.

Housekeeping: a clock with an `idle(now_ns, budget_ns)` hook calls it when a tick has slack
(wall: before sleeping, with the time left before the spin window; virtual: every 4096 ticks),
so work such as garbage collection (rigd.runtime.rt) runs between ticks, never inside one.
"""

from __future__ import annotations

import time

import cython
from typing import Callable

Idle = Callable[[int, int], None]  # (now_ns, budget_ns): slack the clock can give away


@cython.cclass  # compiled (rigd/accel.py): its fields C fields, read by the loop as C
class Tick:
    """The clock's current tick: one object per clock, rewritten by each next()."""
    # its fields, the same in pure Python and compiled (clock.pxd types them)
    __slots__ = ("k", "t", "dt", "lateness_ns", "skipped")

    def __init__(self) -> None:
        self.k = -1  # deadline index: t_sched = k period
        self.t = 0.0  # rig time of this tick [s]
        self.dt = 0.0  # measured time since the previous tick [s] (0 on the first)
        self.lateness_ns = 0  # start - deadline
        self.skipped = 0  # deadlines dropped just before this tick (skip policy)


@cython.cclass  # compiled (rigd/accel.py): an extension type, its attributes C struct fields
class VirtualClock:
    virtual = True
    # its fields, the same in pure Python and compiled (clock.pxd types them)
    __slots__ = ("period_s", "speed", "_time_ns", "_sleep", "tick", "_w0", "idle")

    def __init__(self, period_s: float, speed: float = 0.0,
                 time_ns: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.period_s, self.speed = period_s, speed
        self._time_ns, self._sleep = time_ns, sleep
        self.tick = Tick()
        self._w0 = 0
        self.idle: Idle | None = None

    def start(self) -> None:
        self._w0 = self._time_ns()
        self.tick = Tick()

    def next(self) -> Tick:
        t: float  # a C double when compiled
        tk: Tick = self.tick
        tk.k += 1
        t = tk.k * self.period_s
        tk.dt = t - tk.t if tk.k else 0.0
        tk.t = t
        if self.idle is not None and not tk.k & 4095:
            self.idle(self._time_ns(), 1 << 62)  # no deadline: any budget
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
        self.idle: Idle | None = None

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
            if wait > 0 and self.idle is not None:
                self.idle(now, wait)
                now = now_f()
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

    def slack_ns(self) -> int:
        """For another thread (rigd.api.gate): ns until this clock's thread next wakes, at
        the start of its spin window; negative while it spins, runs a tick or is late."""
        return self._t0 + (self.tick.k + 1) * self.period_ns - self.spin_ns - self._time_ns()


SampleWait = Callable[[float], int]  # (timeout_s) -> monotonic ns at which the sample was taken


class DeviceClock:
    """Paced by the device: next() blocks in the driver's sample clock (sample_clock(period_s)
    -> wait), then stamps the tick with the device's sample time. A device that gives no
    sample within timeout_s raises the driver's timeout error (a link fault: exit 3)."""

    virtual = False

    def __init__(self, period_s: float, driver, timeout_s: float = 0.5,
                 time_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self.period_s, self.period_ns = period_s, int(round(period_s * 1e9))
        self.driver, self.timeout_s = driver, timeout_s
        self._time_ns = time_ns
        self._wait: SampleWait | None = None
        self.tick = Tick()
        self._t0 = 0
        self._last = 0
        self.idle: Idle | None = None

    def start(self) -> None:
        from rigd.drivers.base import DriverError

        make = getattr(self.driver, "sample_clock", None)
        if make is None:
            raise DriverError(f"driver kind {getattr(self.driver, 'kind', '?')!r} has no sample "
                              "clock: loop.clock = \"device\" needs a driver whose read is paced "
                              "by the device (sample_clock); use loop.clock = \"wall\"")
        self._wait = make(self.period_s)
        self.tick = Tick()
        self._t0 = -1

    def next(self) -> Tick:
        tk = self.tick
        if self.idle is not None and self._t0 >= 0:  # slack before the next expected sample
            now = self._time_ns()
            budget = self._last + self.period_ns - self.period_ns // 4 - now
            if budget > 0:
                self.idle(now, budget)
        ts = self._wait(self.timeout_s)  # blocks until the device latches a sample
        now = self._time_ns()
        if self._t0 < 0:  # the first sample is rig time 0
            self._t0 = self._last = ts
            tk.k, tk.skipped, tk.dt = 0, 0, 0.0
        else:
            gap = ts - self._last
            steps = (gap + self.period_ns // 2) // self.period_ns  # periods since the last one
            steps = steps if steps > 1 else 1
            tk.k += steps
            tk.skipped = steps - 1  # samples the device took that this loop never saw
            tk.dt = gap * 1e-9
            self._last = ts
        tk.t = (ts - self._t0) * 1e-9
        tk.lateness_ns = now - ts
        return tk

    def slack_ns(self) -> int:
        """For another thread (rigd.api.gate): ns until the device's next sample is due."""
        return self._last + self.period_ns - self._time_ns()
