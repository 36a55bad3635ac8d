"""Fault injection in the simulated rig, scheduled from config or added by tests.

The injector sits between the plant and the loop: sense() alters what the level sensors
report (value, sample time, stale flag), actuate() what the pumps receive, before_read() drops
the link and opens leaks. Faults are windows [at_s, at_s + for_s); outside every window the
driver pays one float comparison per call. Sample times stay honest: a delayed, slow or
intermittent sensor reports the time its value was taken, so the supervisor can see its age.
"""

from __future__ import annotations

import random
from collections import deque
from dataclasses import replace
from math import nan
from typing import Sequence

import cython

from ..base import DriverConnectionError, Reading
from .fault_config import FaultSpec

INF = float("inf")


class _Active:
    """One fault and the little state its kind needs (held value, history, last update)."""

    __slots__ = ("spec", "ch", "held", "held_t", "hist", "started")

    def __init__(self, spec: FaultSpec) -> None:
        self.spec = spec
        self.ch = spec.channel
        self.held: float | None = spec.value if spec.kind == "stuck" else None
        self.held_t = -INF
        self.hist: deque[tuple[float, float]] = deque()
        self.started = False

    def start_s(self) -> float:
        """When the window opens; a delayed fault starts recording delay_s earlier."""
        s = self.spec
        return max(0.0, s.at_s - s.delay_s) if s.kind == "delayed" else s.at_s

    def _delayed(self, t: float, v: float) -> tuple[float, float]:
        """(value, its time) as of delay_s ago, from the recorded history."""
        h = self.hist
        h.append((t, v))
        cut = t - self.spec.delay_s
        while len(h) > 1 and h[1][0] <= cut:
            h.popleft()
        return h[0][1], h[0][0]

    def _up(self, t: float) -> bool:
        """Intermittent: the first duty fraction of each cycle works."""
        s = self.spec
        return ((t - s.at_s) % s.period_s) < s.duty * s.period_s

    def apply(self, t: float, v: float, ts: float, rng: random.Random, lo: float, hi: float,
              off: float) -> tuple[float, float, bool]:
        """(value, sample time, stale) of one channel under this fault at time t; `off` is
        what a dead channel gives (NaN for a sensor, 0 V for a pump)."""
        s, k = self.spec, self.spec.kind
        if k == "delayed":
            dv, dts = self._delayed(t, v)
            return (dv, dts, False) if t >= s.at_s else (v, ts, False)
        if not self.started:
            self.started, self.held_t = True, t
            if self.held is None:
                self.held = v
        if k == "off" or k == "failure":
            return off, self.held_t, True
        if k == "stuck":
            return self.held, ts, False
        if k == "garbage":
            return rng.uniform(s.low if s.low is not None else lo,
                               s.high if s.high is not None else hi), ts, False
        if k == "wrong":
            return v * s.scale + s.bias, ts, False
        if k == "slow":
            if t - self.held_t >= 1.0 / s.rate_hz:
                self.held, self.held_t = v, t
                return v, ts, False
            return self.held, self.held_t, True
        # intermittent: works in the up phase, drops out (old value, old time) in the down phase
        if self._up(t):
            self.held, self.held_t = v, t
            return v, ts, False
        return self.held, self.held_t, True


@cython.cclass  # compiled (rigd/accel.py): an extension type the sim driver reads as C (faults.pxd)
class FaultInjector:
    """All faults of one sim driver, for n tanks; pump values are clamped to the plant range."""

    # its fields, the same in pure Python and compiled (faults.pxd types them)
    __slots__ = ("n", "pump_range", "rng", "pending", "active", "next_s", "sensing",
                 "actuating", "armed", "_drop", "_sensors", "_pumps", "_base_k")

    SENSOR_RANGE = (-50.0, 100.0)

    def __init__(self, specs: Sequence[FaultSpec], n: int, seed: int,
                 pump_range: tuple[float, float]) -> None:
        self.n, self.pump_range = n, pump_range
        self.rng = random.Random(seed + 0x5AFE)
        self.pending: list[_Active] = []
        self.active: list[_Active] = []
        self.next_s = INF  # next time the active set changes
        self.sensing = self.actuating = False
        self.armed = False  # any fault scheduled or active (read by the driver every tick)
        self._drop: _Active | None = None  # an active link drop
        self._sensors: list[_Active] = []  # the active faults on sensors, and on pumps
        self._pumps: list[_Active] = []
        self._base_k: tuple[float, ...] | None = None
        for s in specs:
            self.add(s)

    def add(self, spec: FaultSpec) -> None:
        """Schedule one more fault (tests call this between runs or mid-run)."""
        a = _Active(spec)
        if a.ch >= self.n:
            raise ValueError(f"fault on {spec.target}, but the rig has {self.n} tank(s)")
        self.pending.append(a)
        self.pending.sort(key=_Active.start_s)
        self.armed = True
        self.next_s = min(self.next_s, a.start_s())

    def _update(self, t: float) -> list[float]:
        """Open the windows that start by t, close those that have ended; the extra outflow
        of each tank's active leaks."""
        while self.pending and self.pending[0].start_s() <= t:
            self.active.append(self.pending.pop(0))
        self.active = [a for a in self.active if a.spec.end_s > t]
        nxt = [a.spec.end_s for a in self.active]
        if self.pending:
            nxt.append(self.pending[0].start_s())
        self.next_s = min(nxt, default=INF)
        self.armed = bool(self.pending or self.active)
        self._sensors = [a for a in self.active if a.spec.target.startswith("sensor")]
        self._pumps = [a for a in self.active if a.spec.target.startswith("pump")]
        self.sensing, self.actuating = bool(self._sensors), bool(self._pumps)
        self._drop = next((a for a in self.active if a.spec.kind == "drop"), None)
        leaks = [0.0] * self.n
        for a in self.active:
            if a.spec.kind == "leak":
                leaks[a.ch] += a.spec.leak_k
        return leaks

    def before_read(self, t: float, plant) -> None:
        """Advance the schedule; raise on a dropped link; set leaks in the plant physics."""
        if t >= self.next_s:
            leaks = self._update(t)
            base = self._base_k = self._base_k or plant.params.k_odd
            k = tuple([b - lk for b, lk in zip(base, leaks)])  # leak: extra outflow (64)-(65)
            if k != plant.params.k_odd:
                plant.params = replace(plant.params, k_odd=k)
        self.link(t)

    def link(self, t: float) -> None:
        if self._drop is not None:
            raise DriverConnectionError(f"link dropped (injected fault at "
                                        f"{self._drop.spec.at_s:g} s)")

    def sense(self, t: float, y: list) -> Reading:
        """The Reading the faulty sensors give for the true measurement y at t."""
        stale = [False] * len(y)
        ts = [t] * len(y)
        lo, hi = self.SENSOR_RANGE
        for a in self._sensors:
            i = a.ch
            y[i], ts[i], stale[i] = a.apply(t, y[i], ts[i], self.rng, lo, hi, nan)
        return Reading(min(ts), y, stale=stale)

    def actuate(self, t: float, u: Sequence[float]) -> Sequence[float]:
        """What the faulty pumps actually apply for the command u at t."""
        self.link(t)
        if not self.actuating:
            return u  # Plant.command copies it
        out = list(u)
        lo, hi = self.pump_range
        for a in self._pumps:
            i = a.ch
            out[i] = a.apply(t, out[i], t, self.rng, lo, hi, 0.0)[0]
        return out
