"""The safety supervisor's state machine: sits between the driver, the control law and the pumps.

Each tick the loop calls judge() on the Reading's fields (check() takes the Reading itself)
before the law runs (a sample that fails it never reaches the law) and command() on the law's
u before driver.write. The findings come
from the sensor checks (sensors.py), the command filter (command.py), the tick's lateness and
the MCAP log's health; this module decides what they do. States: starting -> running ->
tripped -> (running again | stopped); every transition is an event `state_<new>`. A trip zeroes
the pumps in the same tick; with policy "stop" (and always for a fatal cause) the loop raises
`trip` after recording the tick, which ends the run with exit code 4; with "hold" the pumps stay
at 0 V until every check has passed for resume_s. A tick that starts more than watchdog_s late
trips `watchdog`; a driver call that does not return is the loop's watchdog's (watchdog.py).
"""

from __future__ import annotations

from typing import Callable, Sequence

import cython

from rigd.drivers.base import Reading

from ..control.law import ControlLaw
from ..errors import SafetyTrip
from .config import SafetyConfig
from .command import CommandFilter
from .sensors import SensorChecks

STARTING, RUNNING, TRIPPED, STOPPED = "starting", "running", "tripped", "stopped"
# latched causes that no waiting cures (a broken law, a pump that cannot fill its tank):
# every policy stops on them
FATAL = frozenset({"u_nonfinite", "gain_bound", "dry_run", "log_failed", "disk_low"})
SINK_POLL = 63  # ticks between looks at the log sink (a mask: every 64th tick)

Emit = Callable[[float, str, str, str], None]


def _no_emit(t: float, severity: str, code: str, message: str) -> None:
    return None


@cython.cclass  # compiled (rigd/accel.py): an extension type, its attributes C struct fields
class Supervisor:
    """Checks samples and filters commands for n pump/tank channels; see the module doc."""
    # its fields, the same in pure Python and compiled (supervisor.pxd types them)
    __slots__ = ("cfg", "n", "period_s", "emit", "state", "trip", "cause", "trips", "beats",
                 "sensors", "commands", "u_last", "commanded", "_wd_ns", "_healthy_since",
                 "_logs")

    def __init__(self, cfg: SafetyConfig, n: int, law: ControlLaw, period_s: float) -> None:
        self.cfg, self.n, self.period_s = cfg, n, period_s
        self.emit: Emit = _no_emit
        self.state = STARTING
        self.trip: SafetyTrip | None = None  # set when the loop must stop after this tick
        self.cause = ""  # code of the active (or last) trip
        self.trips = 0
        self.beats = 0  # samples judged (a mask of it paces the log check)
        self.sensors = SensorChecks(cfg, n)
        self.commands = CommandFilter(cfg, n, law, self.sensors.y_good)
        self.u_last = [0.0] * n  # the last command sent (zeros of a trip included)
        self.commanded = False  # a command has reached the driver (stuck evidence starts)
        self._wd_ns = int(cfg.watchdog_s * 1e9)
        self._healthy_since: float | None = None
        self._logs: list = []  # MCAP sinks whose failure is a safety matter (on_log_failure)

    # ---- lifecycle -----------------------------------------------------------------------

    def bind(self, emit: Emit) -> None:
        """The loop hands over its event function (log + sinks)."""
        self.emit = emit

    def end(self, t: float, why: str) -> None:
        """End of the run (pumps already at 0 V): enter `stopped`."""
        if self.state != STOPPED:
            self._to(t, STOPPED, "info", why)

    def finish(self, stop_requested: str | None) -> None:
        """The run reached its end: one that is still tripped (hold policy, never healthy
        again) raises SafetyTrip, so it exits 4 like a stop-policy trip, and so does one whose
        log's free-space guard spoke after the last look at it (a disk about to fill is no
        completed run); a user's stop stays a clean stop."""
        if stop_requested is None:
            for s in self._logs:
                if s.disk_low is not None:
                    raise SafetyTrip("disk_low", s.disk_low)
        if stop_requested is None and self.state == TRIPPED:
            raise SafetyTrip(self.cause, f"run ended still tripped ({self.cause}, hold policy: "
                             f"{self.trips} trip(s), never healthy for {self.cfg.resume_s:g} s "
                             f"since the last)")

    def retune(self, cfg: SafetyConfig) -> None:
        """New thresholds for a running supervisor (a reload, between two ticks); its state
        (tripped, held, the windows) carries on. `enabled` and `watchdog_s` are not retuned:
        the loop's watchdog thread runs with the value it started with."""
        self.cfg = cfg
        self.sensors.retune(cfg)
        self.commands.retune(cfg)

    def watch(self, sinks: Sequence[object]) -> None:
        """Watch the MCAP log sinks (attribute `failed` set by a dead or stalled writer)."""
        self._logs = [s for s in sinks if getattr(s, "name", "") == "mcap"]

    def _log_check(self, t: float) -> tuple[str, str] | None:
        """A dead log: a fatal trip (stop policy) or one warning and on without it. A disk
        about to fill (the sink's free-space guard, `disk_low`) stops in either case."""
        for s in self._logs:
            s.check_stall()
            if s.disk_low is not None:
                return "disk_low", s.disk_low
            if s.failed is not None:
                self._logs = [x for x in self._logs if x is not s]
                why = f"MCAP log {getattr(s, 'path', '')} failed: {s.failed}"
                if self.cfg.on_log_failure == "stop":
                    return "log_failed", why
                self.emit(t, "warning", "log_lost", f"{why}; on_log_failure = continue: "
                          f"control goes on without a log")
        return None

    def _to(self, t: float, new: str, severity: str, why: str) -> None:
        old, self.state = self.state, new
        self.emit(t, severity, f"state_{new}", f"{old} -> {new}: {why}")

    # ---- per tick ------------------------------------------------------------------------

    def check(self, t: float, lateness_ns: cython.Py_ssize_t, reading: object) -> bool:
        """Judge one sample (a Reading, or any read result with its fields); True when it may
        reach the law. Trips or resumes as it finds."""
        r: Reading
        if type(reading) is Reading:  # its fields as C (a subclass's properties as Python)
            r = cython.cast(Reading, reading)
            return self.judge(t, lateness_ns, r.levels, r.t, r.stale)
        return self.judge(t, lateness_ns, reading.levels, reading.t, reading.stale)

    def judge(self, t: float, lateness_ns: cython.Py_ssize_t, y: Sequence[float], rt: float,
              stale: Sequence[bool] | None) -> bool:
        """check() of a sample given as its Reading's fields (levels y, time rt, stale flags),
        for the loop, which has read them once already at its boundary check."""
        self.beats += 1
        fault = None
        if self._wd_ns and lateness_ns > self._wd_ns:
            fault = ("watchdog", f"tick {lateness_ns * 1e-6:.0f} ms late "
                     f"(watchdog {self.cfg.watchdog_s:g} s)")
        found = self.sensors.check(t, y, rt, stale, self.u_last, self.commanded, fault)
        ok = True
        if found is not None:
            fault, ok = found
        if self._logs and not (self.beats & SINK_POLL) and fault is None:
            fault = self._log_check(t)
        if fault is None and ok and self.state == RUNNING:
            return True
        return self._fault(t, fault, ok)

    def _fault(self, t: float, fault: tuple[str, str] | None, ok: bool) -> bool:
        if fault is not None:
            self._healthy_since = None
            if self.state != TRIPPED or (fault[0] in FATAL and self.trip is None):
                self._trip(t, *fault)  # a latched cause while held escalates to a stop
            return ok
        if self.state == RUNNING:
            return ok
        if self.state == STARTING:
            if ok:
                self._to(t, RUNNING, "info", "first plausible sample")
            return ok
        # tripped, hold policy: resume after resume_s of healthy samples below the high level
        if not ok or max(self.sensors.y_good) > self.cfg.level_high - self.cfg.level_hysteresis:
            self._healthy_since = None
        elif self._healthy_since is None:
            self._healthy_since = t
        elif t - self._healthy_since >= self.cfg.resume_s:
            self._to(t, RUNNING, "info", f"healthy for {t - self._healthy_since:.2f} s after "
                     f"{self.cause}")
            self._reset(t)
            self._healthy_since = None
        return ok

    def command(self, t: float, dt: float, u: Sequence[float] | None) -> list[float]:
        """What the driver gets for the law's u (None: the sample failed check(), so the last
        command is held); the law is told what was applied."""
        if u is None:
            u = self.u_last
        if self.state != TRIPPED:
            out = self.commands.filter(t, dt, u, self.u_last)
            if out is not None:
                self.u_last, self.commanded = out, True
                return out
            self._trip(t, *self.commands.fault)
        out = self.u_last = self.commands.zeroed(u)
        return out

    # ---- trips ---------------------------------------------------------------------------

    def _trip(self, t: float, code: str, why: str) -> None:
        self.trips += 1
        self.cause = code
        stop = self.cfg.policy == "stop" or code in FATAL
        self._to(t, TRIPPED, "error", f"{code}: {why}; pumps to 0 V"
                 + ("" if stop else ", holding until healthy"))
        if stop:
            self.trip = SafetyTrip(code, why)
        else:
            self.emit(t, "error", f"safety_{code}", why)
        self._reset(t)

    def _reset(self, t: float) -> None:
        self.sensors.reset(t)
        self.commands.reset()


def supervisor(cfg: SafetyConfig, n: int, law: ControlLaw, period_s: float) -> Supervisor | None:
    """The configured supervisor, or None when [safety] enabled = false."""
    return Supervisor(cfg, n, law, period_s) if cfg.enabled else None
