"""The fixed-rate loop: clock -> driver.read -> reference -> control law -> driver.write ->
record. The daemon and the offline simulation are this loop on a wall or a virtual clock.

Nothing after driver.write may delay the next tick: sinks take records without waiting.

Every way out is a tick in the log, where the pumps can still be reached (rigd.runtime.way_out:
the ramp, the safe tick, the safe sample, the last gasp):
- the run's last tick (k = duration / period) is its safe tick: the law still steps, the pumps
  get 0 V, and that is the last sample;
- a stop request ramps the pumps to 0 V over ramp_down_s, then the safe tick;
- a fault mid-tick (a driver error, a reading that fails the boundary check, a blocked call
  caught by the watchdog, an internal error) ends in the safe sample; a safety trip's own tick
  already sends 0 V and is the last sample.
Then the ending event (`completed`, `stopped`, `driver_<code>`, `safety_<code>`,
`internal_<type>`) and `state_stopped`, after the last sample in file order.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import cython

from rigd.drivers.base import CompiledDriver, DriverError, Reading

from . import boundary
from .clock import Tick, VirtualClock
from ..control.controllers.base import LawOutputError
from ..control.law import ControlLaw
from ..control.metrics import TankStats
from ..control.signals import value_at
from ..errors import EXIT_OK, FAULTS, RigdInterrupt, SafetyTrip, fault_ending
from .events import EventLog
from .record import saturation_mask
from ..safety.supervisor import Supervisor
from ..safety.command import finite
from ..safety.watchdog import INTERRUPT, LinkHung, Watchdog, interrupter, new_beat
from .timing import PHASES, Histogram, TickTimes
from .way_out import (CONTROL, EXITING, P_CHECK, P_CLOCK, P_READ, P_RECORD, P_UPDATE, P_WRITE,
                      PHASE_NAMES, SAFE, WayOut)


SKIP_EVENT_S = 1.0  # at most one overrun_skip event per second of rig time

_DRIVER_CALLS = {P_READ: "read", P_WRITE: "write"}


def default_late_ns(period_s: float) -> int:
    """A tick is late when it starts more than half a period after its deadline."""
    return int(0.5 * period_s * 1e9)


class Sink(Protocol):
    def submit(self, record: tuple) -> None: ...
    def event(self, t: float, severity: str, code: str, message: str) -> None: ...


class ForcedStop(RigdInterrupt):
    """A second stop signal while the loop had not yet taken the first (it is blocked)."""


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
    events: list[Event] = field(default_factory=EventLog)  # bounded (rigd.runtime.events)
    exit_code: int = EXIT_OK
    stop_reason: str = "completed"
    rig_time_s: float = 0.0
    wall_time_s: float = 0.0
    rt: dict = field(default_factory=dict)  # real-time settings applied (rigd.runtime.rt.report)
    tick_modules: dict = field(default_factory=dict)  # compiled or source (rigd.accel.status)
    cpu_s: float = 0.0  # process CPU time over the run
    error: BaseException | None = None  # the exception that ended it (for --debug), if any
    started: bool = False  # the loop ran (False: the run ended during start-up)
    abandoned: list[str] = field(default_factory=list)  # threads given up on the way out
    # what the MCAP log's queue dropped, counted where it dropped them (rigd.sinks.base)
    log_dropped: dict = field(default_factory=lambda: {"samples": 0, "events": 0})
    log: str | None = None  # where the MCAP log is: its file, or a split log's directory

    def histograms(self) -> dict[str, Histogram]:
        """The timing histograms by TickTimes.NAMES: what a tick's timing row folds into."""
        return {"lateness": self.lateness, "compute": self.compute, **self.phases}

    def end(self, kind: str, code: str, message: str) -> tuple[str, str, str]:
        """Set the ending (kind: "completed" | "stopped" | a FAULTS kind); returns its event
        (severity, code, message), from which replay rebuilds the same ending."""
        if kind in FAULTS:
            self.stop_reason, self.exit_code = fault_ending(kind, code, message)
            return "error", f"{kind}_{code}", message
        self.stop_reason, self.exit_code = (message if kind == "stopped" else "completed"), EXIT_OK
        return "info", kind, message


@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def _now_ns() -> cython.longlong:
    """time.perf_counter_ns(), the watchdog's clock too: compiled, that clock (CLOCK_MONOTONIC on
    Linux, where rigd runs; tests/runtime/test_loop.py holds the two equal) read in C, not through a
    Python call."""
    if not cython.compiled:
        return time.perf_counter_ns()
    ts = cython.declare(timespec)
    clock_gettime(CLOCK_MONOTONIC, cython.address(ts))
    return ts.tv_sec * 1_000_000_000 + ts.tv_nsec


@cython.cfunc
def _record(seq, k, t, wall, lat_ns, c_ns, r_ns, u_ns, w_ns, sink_us, y, yr, yrd, u,
            law) -> tuple:
    """The tick's record, in rigd.runtime.record.fields order (the one place it is built)."""
    return (seq, k, t, wall, lat_ns * 1e-3, c_ns * 1e-3, r_ns * 1e-3, u_ns * 1e-3, w_ns * 1e-3,
            sink_us, *y, *yr, *yrd, *law.u_raw, *u, *law.xhat, *law.dhat, *law.dhat_dot,
            *law.controller.sigma, *law.law_fields(), saturation_mask(law.saturated), law.held,
            law.closed_loop)


def record(seq, k, t, wall, lat_ns, c_ns, r_ns, u_ns, w_ns, sink_us, y, yr, yrd, u,
           law) -> tuple:
    """The tick's record, for the way out (rigd.runtime.way_out): the tick's own builder."""
    return _record(seq, k, t, wall, lat_ns, c_ns, r_ns, u_ns, w_ns, sink_us, y, yr, yrd, u, law)


class Loop:
    """Runs the law against the driver on the clock for duration_s of rig time (`parts`, a
    rigd.runtime.parts.LoopParts), built once, whole: `commands` (rigd.api.commands.Controls)
    applied at the update phase, `service` (rigd.service.daemon's housekeeping) called with
    (t, ticks) every 0.1 s of rig time on this thread after the tick's record, and no more
    often than its EVERY_S of wall time if it has one, its `t` and `ticks` set in between (a
    loop stuck in a driver call does not call it), `hard_exit` the daemon's last resort for
    the watchdog."""

    def __init__(self, parts, commands=None,
                 service: Callable[[float, int], None] | None = None,
                 hard_exit: Callable[[str], None] | None = None) -> None:
        self.parts = parts
        self.driver, self.law, self.refs, self.clock = parts.driver, parts.law, parts.refs, \
            parts.clock
        self.duration_s, self.period_s = parts.duration_s, parts.period_s
        self.sinks = parts.sinks
        self.late_ns = parts.late_ns
        self.progress, self.progress_s = parts.progress, parts.progress_s
        self.result = parts.result
        self.supervisor = parts.supervisor
        self.watchdog_s = parts.watchdog_s
        self.commands, self.service, self.hard_exit = commands, service, hard_exit
        self.event = parts.event
        self.beat = new_beat()  # the tick's driver stretch, for the watchdog
        self._watchdog: Watchdog | None = None
        self._skip_pending, self._skip_next_t = 0, 0.0
        self.way = WayOut(parts, record, self._skips, self.beat)

    @property
    def mode(self) -> int:
        """What the loop commands now (CONTROL, or a way out's): read by the signal handler."""
        return self.way.mode

    @property
    def stop_requested(self) -> str | None:
        return self.parts.stop_requested

    @property
    def forced(self) -> str | None:
        return self.parts.forced

    def request_stop(self, why: str) -> None:
        """Stop the run (a signal, a stop command): the tick reads it at its start."""
        self.parts.request_stop(why)

    def force(self, why: str) -> None:
        """A second stop: no ramp, no waiting on the way out."""
        self.parts.force(why)

    def _skips(self, t: float, n: int, final: bool = False) -> None:
        """Skipped ticks become an event at most once per SKIP_EVENT_S of rig time (the first at
        once), each naming how many were skipped since the last: counted, never a flood."""
        self._skip_pending += n
        if self._skip_pending and (final or t >= self._skip_next_t):
            self.event(t, "warning", "overrun_skip",
                       f"{self._skip_pending} tick(s) skipped since the last report "
                       f"({self.result.skipped_ticks} in all): deadlines missed")
            self._skip_pending, self._skip_next_t = 0, t + SKIP_EVENT_S

    def run(self) -> RunResult:
        res = self.result
        res.started = True
        clock, driver, law, refs, stats = self.clock, self.driver, self.law, self.refs, res.tanks
        if not (isinstance(law, ControlLaw)
                and (self.supervisor is None or isinstance(self.supervisor, Supervisor))
                and all(isinstance(s, TankStats) for s in stats)):
            raise TypeError("Loop: the law must be a ControlLaw, the supervisor a Supervisor or "
                            "None and the tank statistics TankStats (compiled, the tick calls "
                            "them as C methods)")
        # compiled, the tick's own types are C locals (loop.pxd) and their methods C calls; a
        # clock of another kind (wall, device) is called as Python
        law_c: ControlLaw = law
        sup_c: Supervisor = self.supervisor
        vclock: VirtualClock = clock if isinstance(clock, VirtualClock) else None
        # a CompiledDriver (the sim's, or a subclass: its overrides still win) is called as C,
        # any other driver as Python
        cdrv: CompiledDriver = driver if isinstance(driver, CompiledDriver) else None
        rdg: Reading
        tank: TankStats
        n = len(refs)
        last_k: cython.longlong = (int(round(self.duration_s / self.period_s))
                                   if self.duration_s < math.inf
                                   else 1 << 62)  # no end: a stop command, a signal or a fault
        service = self.service  # called every every_k ticks: one int compare per tick
        every_k: cython.Py_ssize_t = max(1, int(0.1 / self.period_s))  # every 0.1 s rig time
        service_k: cython.Py_ssize_t = 0 if service is not None else 1 << 62
        # and no more often than its EVERY_S of wall time: a fast virtual clock (every 10
        # ticks, ~20,000 Python calls a second) calls it as often as a wall clock would
        service_every: cython.longlong = int(getattr(service, "EVERY_S", 0.0) * 1e9)
        service_ns: cython.longlong = 0
        sinks = self.sinks
        late_ns: cython.longlong = self.late_ns
        times = TickTimes(res.histograms())
        buf: cython.longlong[::1] = times.buf  # raw ns per tick, folded a block at a time
        buf_end: cython.Py_ssize_t = times.size
        j: cython.Py_ssize_t = 0
        sink_us = 0.0  # the previous tick's sink time: a record cannot hold its own
        wall_ns = time.time_ns
        wall0, cpu0 = time.monotonic(), time.process_time()
        next_progress = wall0 + self.progress_s if self.progress and self.progress_s else None
        t: cython.double = 0.0
        dt: cython.double
        lat_ns: cython.longlong
        sup = self.supervisor
        beat: cython.longlong[::1] = self.beat  # the watchdog's two slots, set as C
        stop, way = self.parts.stop, self.way
        ticks: cython.Py_ssize_t = 0  # res.ticks, kept here and written back (it is read
        # between ticks only by the progress line and the way out)
        cmds = self.commands  # idle: one truth test and one compare per tick
        inbox = cmds.inbox if cmds is not None else ()
        next_at: cython.double = cmds.next_at if cmds is not None else math.inf
        yr, yrd = [0.0] * n, [0.0] * n  # refilled each tick; the law and records copy them
        # the modes and phases as C ints (compiled, a module global is an object: a lookup and
        # a conversion at each use)
        control: cython.int = CONTROL
        p_clock: cython.int = P_CLOCK
        p_read: cython.int = P_READ
        p_check: cython.int = P_CHECK
        p_update: cython.int = P_UPDATE
        p_write: cython.int = P_WRITE
        p_record: cython.int = P_RECORD
        mode: cython.int = control
        phase: cython.int = p_clock
        i: cython.Py_ssize_t
        rt: cython.double
        t_read: cython.double = float("-inf")  # the last reading's time: it never runs back
        tick: Tick = None
        reading = u = None
        c0: cython.longlong = 0
        c1: cython.longlong = 0
        c2: cython.longlong = 0
        c3: cython.longlong
        ending = None
        way.mode = CONTROL
        old_handler = self._watch()
        try:
            clock.start()  # a device clock's driver may have no sample clock: a driver fault
            while True:
                if mode == control and stop[0] is not None:
                    mode = way.wind_down(t)
                phase = p_clock
                tick = vclock.next() if vclock is not None else clock.next()
                if mode == control and tick.k >= last_k:
                    mode = way.mode = SAFE  # the run's last tick: the pumps go to 0 V
                c0 = _now_ns()
                beat[0] = c0
                phase = p_read
                t, dt, lat_ns = tick.t, tick.dt, tick.lateness_ns
                reading = cdrv.read(t) if cdrv is not None else driver.read(t)
                phase = p_check  # the boundary: n floats at a finite time that never runs back
                if type(reading) is Reading:  # its fields as C (a subclass's properties as
                    # Python, below)
                    rdg = cython.cast(Reading, reading)
                    y, rt, st = rdg.levels, rdg.t, rdg.stale
                else:
                    y, rt, st = reading.levels, reading.t, reading.stale
                if not (rt - rt == 0.0 and rt >= t_read and len(y) == n) or (st and len(st) != n):
                    raise boundary.contract(driver, reading, n, t_read)
                for i in range(n):
                    if not isinstance(y[i], float):
                        raise boundary.contract(driver, reading, n, t_read)
                t_read = rt
                c1 = _now_ns()
                phase = p_update
                if mode == control and (inbox or t >= next_at):  # commands: refs and law first
                    next_at = cmds.apply(t)
                for i in range(n):
                    yr[i], yrd[i] = value_at(refs[i], t)  # rigd's own signals: a C call
                if mode:  # ramp-down or the safe tick: the loop's own command
                    u = way.command(mode, t, dt, lat_ns, reading, y, yr, yrd)
                elif sup is None:
                    u = law_c.step(t, dt, y, yr, yrd)
                    if not finite(u):  # whatever the safety setting: never to a driver
                        raise SafetyTrip("u_nonfinite", f"control law output {list(u)} "
                                         f"([safety] is disabled: the loop's own check)")
                else:  # a sample that fails the checks never reaches the law
                    u = sup_c.command(t, dt, law_c.step(t, dt, y, yr, yrd)
                                      if sup_c.judge(t, lat_ns, y, rt, st) else None)
                c2 = _now_ns()
                phase = p_write
                if cdrv is not None:
                    cdrv.write(t, u)
                else:
                    driver.write(t, u)
                c3 = _now_ns()
                beat[1] = c3
                phase = p_record
                ticks += 1
                if lat_ns > late_ns:
                    res.late_ticks += 1
                if tick.skipped:
                    res.skipped_ticks += tick.skipped
                    self._skips(t, tick.skipped)
                for i in range(n):
                    tank = stats[i]
                    tank.add(t, y[i], yr[i], u[i])
                buf[j], buf[j + 1], buf[j + 2] = lat_ns, c3 - c0, c1 - c0
                buf[j + 3], buf[j + 4] = c2 - c1, c3 - c2
                if sinks:
                    c4 = _now_ns()
                    rec = _record(ticks - 1, tick.k, t, wall_ns(), lat_ns, c3 - c0, c1 - c0,
                                  c2 - c1, c3 - c2, sink_us, y, yr, yrd, u, law)
                    for s in sinks:
                        s.submit(rec)
                    buf[j + 5] = sink_ns = _now_ns() - c4
                    sink_us = sink_ns * 1e-3
                else:
                    buf[j + 5] = 0
                j += 6
                if j == buf_end:
                    times.fold(j)
                    j = 0
                if sup is not None and sup_c.trip is not None:
                    raise sup_c.trip  # pumps got 0 V this tick and the tick is recorded
                if ticks >= service_k:  # housekeeping (rigd.service): notify, state file
                    service_k = ticks + every_k
                    if c3 >= service_ns:
                        service_ns = c3 + service_every
                        service(t, ticks)
                    else:  # between calls, its t and ticks still current (a reload's stamp)
                        service.t, service.ticks = t, ticks
                if mode:
                    if way.safe_done:
                        break
                    mode = way.mode  # a ramp that reached its end asks for the safe tick
                if next_progress is not None and not (ticks & 255):
                    now = time.monotonic()
                    if now >= next_progress:
                        next_progress = now + self.progress_s
                        res.ticks = ticks
                        self.progress(t, self.duration_s, res)
            if self.stop_requested is not None:
                ending = ("stopped", "", f"stopped by {self.stop_requested}"
                          + (" (second signal: ramp cut short)" if self.forced else ""))
            else:
                ending = ("completed", "", f"completed: {t:.3f} s of rig time")
                if sup is not None:
                    sup.finish(None)  # a hold run that ends still tripped is a trip
        except LinkHung as exc:
            if self._watchdog is not None:
                self._watchdog.acked.set()
            ending = ("driver", "timeout", way.hung(exc, self._watchdog))
            res.error = exc
        except ForcedStop as exc:
            ending = ("stopped", "", f"stopped by {self.stop_requested} (forced by a second "
                      f"{exc}{way.stuck_in(phase, c0)})")
        except KeyboardInterrupt:  # no signal handlers (a library caller): Ctrl-C
            ending = ("stopped", "", "stopped by SIGINT")
        except DriverError as exc:
            ending = ("driver", exc.code, str(exc))
            res.error = exc
        except SafetyTrip as exc:
            ending = ("safety", exc.code, str(exc))
        except LawOutputError as exc:  # the law's output is checked like a driver's reading
            ending = ("safety", "law_output", str(exc))
        except Exception as exc:  # noqa: BLE001 - a driver's (by phase) or rigd's own
            res.error = exc
            if phase == P_CHECK:
                err = boundary.contract(driver, reading, n, t_read)
                ending = ("driver", err.code, str(err))
            elif phase in _DRIVER_CALLS or (phase == P_CLOCK and hasattr(clock, "driver")):
                err = boundary.crash(driver, _DRIVER_CALLS.get(phase, "sample_clock"), exc)
                ending = ("driver", err.code, str(err))
            else:
                ending = ("internal", type(exc).__name__, f"{exc} (in the loop, at "
                          f"{PHASE_NAMES[phase]})")
        res.ticks = ticks
        way.mode = EXITING
        self._unwatch(old_handler)
        way.begin()
        if P_READ <= phase <= P_WRITE or not way.zero(u):  # the last sample is not at 0 V
            t, j = way.safe_sample(tick, phase, reading, t, c0, c1, c2, times.buf, j,
                                     sink_us, times)
        else:  # the last sample is the pumps at 0 V: their safe state once more, to be sure
            boundary.bounded(driver.safe_state, self.parts.call_s, "safe-state")
        times.fold(j)
        self._skips(t, 0, final=True)
        if cmds is not None:
            cmds.finish(t)
        severity, code, message = res.end(*ending)
        self.event(t, severity, code, message)
        if sup is not None:
            sup.end(t, res.stop_reason)
        res.rig_time_s = t
        res.wall_time_s = time.monotonic() - wall0
        res.cpu_s = time.process_time() - cpu0  # every thread of this process (not the writer)
        return res

    def last_gasp(self, why: str) -> None:
        """The watchdog's last resort (rigd.runtime.way_out), from its thread while the control
        thread is stuck in a driver call: the 0 V sample where the watchdog's safe_state()
        returned, and the ending event."""
        wd = self._watchdog
        self.way.last_gasp(why, bool(wd is not None and wd.zeroed))

    # ---- the watchdog --------------------------------------------------------------------

    def _watch(self):
        """Start the watchdog (watchdog_s > 0) and, on the main thread, its interrupt handler;
        returns the handler it replaced."""
        if not self.watchdog_s:
            return None
        here = threading.current_thread()
        old = None
        if here is threading.main_thread():
            def on_interrupt(signum, frame):
                wd = self._watchdog
                if wd is not None and wd.message is not None and self.way.mode != EXITING:
                    wd.acked.set()
                    raise LinkHung(wd.message)
            old = signal.signal(INTERRUPT, on_interrupt)
        self.beat[0] = self.beat[1] = 0
        self._watchdog = Watchdog(self.beat, self.driver, self.watchdog_s, interrupter(here),
                                  self.hard_exit, here)
        self._watchdog.start()
        return old

    def _unwatch(self, old) -> None:
        wd = self._watchdog
        if wd is not None:
            wd.halt()
        if old is not None:
            signal.signal(INTERRUPT, old)
