"""The fixed-rate loop: clock -> driver.read -> reference -> control law -> driver.write ->
record. The daemon and the offline simulation are this loop on a wall or a virtual clock.

Nothing after driver.write may delay the next tick: sinks take records without waiting.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

from rigd.drivers.base import Driver, DriverError

from .control.law import ControlLaw
from .control.metrics import TankStats
from .control.signals import Signal
from .errors import EXIT_OK, SafetyTrip, fault_ending
from .events import EventLog
from .record import saturation_mask
from .safety import Supervisor
from .timing import PHASES, Histogram, TickTimes


SKIP_EVENT_S = 1.0  # at most one overrun_skip event per second of rig time


def default_late_ns(period_s: float) -> int:
    """A tick is late when it starts more than half a period after its deadline."""
    return int(0.5 * period_s * 1e9)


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
    phases: dict[str, Histogram] = field(  # read / update / write / sink durations [us]
        default_factory=lambda: {p: Histogram() for p in PHASES})
    tanks: list[TankStats] = field(default_factory=list)
    events: list[Event] = field(default_factory=EventLog)  # bounded (rigd.events)
    exit_code: int = EXIT_OK
    stop_reason: str = "completed"
    rig_time_s: float = 0.0
    wall_time_s: float = 0.0
    rt: dict = field(default_factory=dict)  # real-time settings applied (rigd.rt.report)
    tick_modules: dict = field(default_factory=dict)  # compiled or source (rigd.accel.status)
    cpu_s: float = 0.0  # process CPU time over the run

    def histograms(self) -> dict[str, Histogram]:
        """The timing histograms by TickTimes.NAMES: what a tick's timing row folds into."""
        return {"lateness": self.lateness, "compute": self.compute, **self.phases}


class Loop:
    """Runs `law` against `driver` on `clock` for `duration_s` of rig time."""

    def __init__(self, driver: Driver, law: ControlLaw, references: Sequence[Signal], clock,
                 duration_s: float, period_s: float, tank_stats: list[TankStats],
                 sinks: Sequence[Sink] = (), late_threshold_s: float | None = None,
                 progress: Callable[[float, float, RunResult], None] | None = None,
                 progress_s: float = 2.0, supervisor: Supervisor | None = None) -> None:
        self.driver, self.law, self.refs, self.clock = driver, law, list(references), clock
        self.duration_s, self.period_s = duration_s, period_s
        self.sinks = list(sinks)
        self.late_ns = (int(late_threshold_s * 1e9) if late_threshold_s is not None
                        else default_late_ns(period_s))
        self.progress, self.progress_s = progress, progress_s
        self.result = RunResult(tanks=tank_stats)
        self.stop_requested: str | None = None  # set by a signal handler: the reason
        self._skip_pending, self._skip_next_t = 0, 0.0
        self.supervisor = supervisor  # rigd.safety: checks each reading, filters each u
        # housekeeping (rigd.service.daemon): called with t every few ticks, on this thread
        self.service: Callable[[float], None] | None = None
        if supervisor is not None:
            supervisor.bind(self.event)

    def _skips(self, t: float, n: int, final: bool = False) -> None:
        """Skipped ticks become an event at most once per SKIP_EVENT_S of rig time (the first at
        once), each naming how many were skipped since the last: counted, never a flood."""
        self._skip_pending += n
        if self._skip_pending and (final or t >= self._skip_next_t):
            self.event(t, "warning", "overrun_skip",
                       f"{self._skip_pending} tick(s) skipped since the last report "
                       f"({self.result.skipped_ticks} in all): deadlines missed")
            self._skip_pending, self._skip_next_t = 0, t + SKIP_EVENT_S

    def event(self, t: float, severity: str, code: str, message: str) -> None:
        self.result.events.append(Event(t, severity, code, message))
        for s in self.sinks:
            s.event(t, severity, code, message)

    def run(self) -> RunResult:
        res = self.result
        clock, driver, law, refs, stats = self.clock, self.driver, self.law, self.refs, res.tanks
        n = len(refs)
        last_k = (int(round(self.duration_s / self.period_s)) if self.duration_s < math.inf
                  else 1 << 62)  # a run without an end: a stop command, a signal or a fault
        service = self.service  # called every every_k ticks: one int compare per tick
        every_k = max(1, int(0.1 / self.period_s))  # every 0.1 s of rig time
        service_k = 0 if service is not None else 1 << 62
        sinks = self.sinks
        late_ns = self.late_ns
        times = TickTimes(res.histograms())
        buf, buf_end, j = times.buf, times.size, 0  # raw ns per tick, folded a block at a time
        sink_us = 0.0  # the previous tick's sink time: a record cannot hold its own
        perf, wall_ns = time.perf_counter_ns, time.time_ns
        wall0, cpu0 = time.monotonic(), time.process_time()
        next_progress = wall0 + self.progress_s if self.progress and self.progress_s else None
        t = 0.0
        sup = self.supervisor
        yr, yrd = [0.0] * n, [0.0] * n  # refilled each tick; the law and records copy them
        if sup is not None:
            sup.begin(driver, wall=not getattr(clock, "virtual", False))
        try:
            clock.start()  # a device clock's driver may have no sample clock: a driver fault
            while self.stop_requested is None:
                tick = clock.next()
                if tick.k > last_k:
                    break
                c0 = perf()
                t, dt, lat_ns = tick.t, tick.dt, tick.lateness_ns
                reading = driver.read(t)
                c1 = perf()
                y = reading.levels
                for i in range(n):
                    yr[i], yrd[i] = refs[i](t)
                if sup is None:
                    u = law.step(t, dt, y, yr, yrd)
                else:  # a sample that fails the checks never reaches the law
                    u = sup.command(t, dt, law.step(t, dt, y, yr, yrd)
                                    if sup.check(t, lat_ns, reading) else law.u)
                c2 = perf()
                driver.write(t, u)
                c3 = perf()
                res.ticks += 1
                if lat_ns > late_ns:
                    res.late_ticks += 1
                if tick.skipped:
                    res.skipped_ticks += tick.skipped
                    self._skips(t, tick.skipped)
                for i in range(n):
                    stats[i].add(t, y[i], yr[i], u[i])
                buf[j], buf[j + 1], buf[j + 2] = lat_ns, c3 - c0, c1 - c0
                buf[j + 3], buf[j + 4] = c2 - c1, c3 - c2
                if sinks:
                    c4 = perf()
                    rec = (res.ticks - 1, tick.k, t, wall_ns(), lat_ns * 1e-3, (c3 - c0) * 1e-3,
                           (c1 - c0) * 1e-3, (c2 - c1) * 1e-3, (c3 - c2) * 1e-3, sink_us,
                           *y, *yr, *yrd, *law.u_raw, *u, *law.xhat, *law.dhat, *law.dhat_dot,
                           *law.controller.sigma, *law.law_fields(),
                           saturation_mask(law.saturated), law.held, law.closed_loop)
                    for s in sinks:
                        s.submit(rec)
                    buf[j + 5] = sink_ns = perf() - c4
                    sink_us = sink_ns * 1e-3
                else:
                    buf[j + 5] = 0
                j += 6
                if j == buf_end:
                    times.fold(j)
                    j = 0
                if sup is not None and sup.trip is not None:
                    raise sup.trip  # pumps got 0 V this tick and the tick is recorded
                if tick.k >= service_k:
                    service_k = tick.k + every_k
                    service(t)
                if next_progress is not None and not (res.ticks & 255):
                    now = time.monotonic()
                    if now >= next_progress:
                        next_progress = now + self.progress_s
                        self.progress(t, self.duration_s, res)
            if sup is not None:  # ramp down on a signal; a run ending tripped is a trip
                t = sup.finish(driver, clock, t, self.stop_requested)
        except DriverError as exc:
            res.stop_reason, res.exit_code = fault_ending("driver", exc.code, str(exc))
            self.event(t, "error", f"driver_{exc.code}", str(exc))
        except SafetyTrip as exc:
            res.stop_reason, res.exit_code = fault_ending("safety", exc.code, str(exc))
            self.event(t, "error", f"safety_{exc.code}", str(exc))
        finally:
            driver.safe_state()
            times.fold(j)
        self._skips(t, 0, final=True)
        if self.stop_requested is not None and res.exit_code == EXIT_OK:
            res.stop_reason = f"stopped by {self.stop_requested}"
            self.event(t, "info", "stopped", res.stop_reason)
        if sup is not None:
            sup.end(t, res.stop_reason)
        res.rig_time_s = t
        res.wall_time_s = time.monotonic() - wall0
        res.cpu_s = time.process_time() - cpu0  # every thread of this process (not the writer)
        return res
