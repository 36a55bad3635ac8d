"""The fixed-rate loop: clock -> driver.read -> reference -> control law -> driver.write ->
record. The daemon and the offline simulation are this loop on a wall or a virtual clock.

Nothing after driver.write may delay the next tick: sinks take records without waiting.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

from drivers.base import Driver, DriverError

from .control.law import ControlLaw
from .control.metrics import TankStats
from .control.signals import Signal
from .errors import EXIT_DRIVER, EXIT_OK, EXIT_SAFETY, SafetyTrip
from .record import saturation_mask
from .timing import Histogram


class Sink(Protocol):
    def submit(self, record: tuple) -> None: ...
    def event(self, t: float, severity: str, code: str, message: str) -> None: ...


@dataclass(slots=True)
class Event:
    t: float
    severity: str  # "info" | "warning" | "error"
    code: str
    message: str


@dataclass
class RunResult:
    ticks: int = 0
    late_ticks: int = 0
    skipped_ticks: int = 0
    lateness: Histogram = field(default_factory=Histogram)
    compute: Histogram = field(default_factory=Histogram)
    tanks: list[TankStats] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    exit_code: int = EXIT_OK
    stop_reason: str = "completed"
    rig_time_s: float = 0.0
    wall_time_s: float = 0.0


class Loop:
    """Runs `law` against `driver` on `clock` for `duration_s` of rig time."""

    def __init__(self, driver: Driver, law: ControlLaw, references: Sequence[Signal], clock,
                 duration_s: float, period_s: float, tank_stats: list[TankStats],
                 sinks: Sequence[Sink] = (), late_threshold_s: float | None = None,
                 progress: Callable[[float, float, RunResult], None] | None = None,
                 progress_s: float = 2.0) -> None:
        self.driver, self.law, self.refs, self.clock = driver, law, list(references), clock
        self.duration_s, self.period_s = duration_s, period_s
        self.sinks = list(sinks)
        self.late_ns = int((late_threshold_s if late_threshold_s is not None
                            else 0.5 * period_s) * 1e9)
        self.progress, self.progress_s = progress, progress_s
        self.result = RunResult(tanks=tank_stats)
        self.stop_requested: str | None = None  # set by a signal handler: the reason

    def event(self, t: float, severity: str, code: str, message: str) -> None:
        self.result.events.append(Event(t, severity, code, message))
        for s in self.sinks:
            s.event(t, severity, code, message)

    def run(self) -> RunResult:
        res = self.result
        clock, driver, law, refs, stats = self.clock, self.driver, self.law, self.refs, res.tanks
        n = len(refs)
        last_k = int(round(self.duration_s / self.period_s))
        sinks = self.sinks
        late_ns = self.late_ns
        lat_add, comp_add = res.lateness.add, res.compute.add
        perf = time.perf_counter_ns
        wall0 = time.monotonic()
        next_progress = wall0 + self.progress_s if self.progress and self.progress_s else None
        t = 0.0
        clock.start()
        try:
            while self.stop_requested is None:
                tick = clock.next()
                if tick.k > last_k:
                    break
                c0 = perf()
                t, dt = tick.t, tick.dt
                reading = driver.read(t)
                y = reading.levels
                yr = [0.0] * n
                yrd = [0.0] * n
                for i in range(n):
                    yr[i], yrd[i] = refs[i](t)
                u = law.step(t, dt, y, yr, yrd)
                driver.write(t, u)
                comp_us = (perf() - c0) * 1e-3
                lat_us = tick.lateness_ns * 1e-3
                res.ticks += 1
                if tick.lateness_ns > late_ns:
                    res.late_ticks += 1
                if tick.skipped:
                    res.skipped_ticks += tick.skipped
                    self.event(t, "warning", "overrun_skip",
                               f"{tick.skipped} tick(s) skipped: deadline missed by "
                               f"{tick.skipped * self.period_s * 1e3:.1f} ms or more")
                lat_add(lat_us if lat_us > 0.0 else 0.0)
                comp_add(comp_us)
                for i in range(n):
                    stats[i].add(t, y[i], yr[i], u[i])
                if sinks:
                    beta, kappa = law.controller.gains()
                    rec = (res.ticks - 1, t, time.time_ns(), lat_us, comp_us, *y, *yr, *yrd,
                           *law.u_raw, *u, *law.xhat, *law.dhat, *law.dhat_dot,
                           *law.controller.sigma, beta, kappa, saturation_mask(law.saturated),
                           law.held, law.closed_loop)
                    for s in sinks:
                        s.submit(rec)
                if next_progress is not None and not (res.ticks & 255):
                    now = time.monotonic()
                    if now >= next_progress:
                        next_progress = now + self.progress_s
                        self.progress(t, self.duration_s, res)
        except DriverError as exc:
            res.exit_code, res.stop_reason = EXIT_DRIVER, f"driver fault ({exc.code}): {exc}"
            self.event(t, "error", f"driver_{exc.code}", str(exc))
        except SafetyTrip as exc:
            res.exit_code, res.stop_reason = EXIT_SAFETY, f"safety trip ({exc.code}): {exc}"
            self.event(t, "error", f"safety_{exc.code}", str(exc))
        finally:
            driver.safe_state()
        if self.stop_requested is not None and res.exit_code == EXIT_OK:
            res.stop_reason = f"stopped by {self.stop_requested}"
            self.event(t, "info", "stopped", res.stop_reason)
        res.rig_time_s = t
        res.wall_time_s = time.monotonic() - wall0
        return res
