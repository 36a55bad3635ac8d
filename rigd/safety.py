"""The safety supervisor: sits between the driver, the control law and the pumps.

Each tick the loop calls check() on the Reading before the law runs (a sample that fails it
never reaches the law) and command() on the law's u before driver.write (range, slew, dry-run
guard, gain bounds). States: starting -> running -> tripped -> (running again | stopped); every
transition is an event `state_<new>`. A trip zeroes the pumps in the same tick; with policy
"stop" (and always for a fatal cause) the loop raises `trip` after recording the tick, which
ends the run with exit code 4; with "hold" the pumps stay at 0 V until every check has passed
for resume_s. A thread watches the loop itself on the wall clock: a silent loop gets its pumps
zeroed from the thread, and the trip is logged when the loop comes back.
"""

from __future__ import annotations

import threading
import time
from math import isfinite
from typing import Callable, Sequence

import cython

from rigd.drivers.base import Driver, Reading

from .control.law import ControlLaw
from .errors import SafetyTrip
from .safety_config import SafetyConfig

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

    # the compiled class's fields (rigd/accel.py); public: tests and the watchdog see them
    cfg = cython.declare(object, visibility="public")
    n = cython.declare(object, visibility="public")
    law = cython.declare(object, visibility="public")
    period_s = cython.declare(object, visibility="public")
    emit = cython.declare(object, visibility="public")
    state = cython.declare(object, visibility="public")
    trip = cython.declare(object, visibility="public")
    cause = cython.declare(object, visibility="public")
    trips = cython.declare(object, visibility="public")
    beats = cython.declare(object, visibility="public")
    watchdog_msg = cython.declare(object, visibility="public")
    _wd_ns = cython.declare(object, visibility="public")
    _umin = cython.declare(object, visibility="public")
    _umax = cython.declare(object, visibility="public")
    _ymin = cython.declare(object, visibility="public")
    _ymax = cython.declare(object, visibility="public")
    _high = cython.declare(object, visibility="public")
    _rate = cython.declare(object, visibility="public")
    _jump = cython.declare(object, visibility="public")
    _bad_max = cython.declare(object, visibility="public")
    _stale_s = cython.declare(object, visibility="public")
    _stuck_s = cython.declare(object, visibility="public")
    _slew = cython.declare(object, visibility="public")
    _dry_s = cython.declare(object, visibility="public")
    _stuck_du = cython.declare(object, visibility="public")
    _dry_u = cython.declare(object, visibility="public")
    _dry_rise = cython.declare(object, visibility="public")
    _gmax = cython.declare(object, visibility="public")
    _gains = cython.declare(object, visibility="public")
    _wd = cython.declare(object, visibility="public")
    zero = cython.declare(object, visibility="public")
    u_last = cython.declare(object, visibility="public")
    y_good = cython.declare(object, visibility="public")
    _t_good = cython.declare(object, visibility="public")
    _bad = cython.declare(object, visibility="public")
    _fresh_t = cython.declare(object, visibility="public")
    _stuck_y = cython.declare(object, visibility="public")
    _moved_t = cython.declare(object, visibility="public")
    _stuck_lo = cython.declare(object, visibility="public")
    _stuck_hi = cython.declare(object, visibility="public")
    _dry_t = cython.declare(object, visibility="public")
    _dry_y = cython.declare(object, visibility="public")
    _healthy_since = cython.declare(object, visibility="public")
    _pending = cython.declare(object, visibility="public")
    _commanded = cython.declare(object, visibility="public")
    _logs = cython.declare(object, visibility="public")

    def __init__(self, cfg: SafetyConfig, n: int, law: ControlLaw, period_s: float) -> None:
        self.cfg, self.n, self.law, self.period_s = cfg, n, law, period_s
        self.emit: Emit = _no_emit
        self.state = STARTING
        self.trip: SafetyTrip | None = None  # set when the loop must stop after this tick
        self.cause = ""  # code of the active (or last) trip
        self.trips = 0
        self.beats = 0  # ticks seen, read by the watchdog thread
        self.watchdog_msg: str | None = None  # set by the watchdog thread
        self._wd_ns = int(cfg.watchdog_s * 1e9)
        self._thresholds(cfg)
        self._gains = law.peak_gain  # every tank's group
        self._wd: _Watchdog | None = None
        self.zero = [0.0] * n
        self.u_last = [0.0] * n
        self.y_good = [0.0] * n  # last plausible level per channel
        self._t_good = [None] * n  # its time (None: no good sample yet)
        self._bad = [0] * n
        self._fresh_t = [0.0] * n
        self._stuck_y = [None] * n
        self._moved_t: list[float | None] = [None] * n  # when the pump had moved stuck_du
        self._stuck_lo = [0.0] * n
        self._stuck_hi = [0.0] * n
        self._dry_t: list[float | None] = [None] * n
        self._dry_y = [0.0] * n
        self._healthy_since: float | None = None
        self._pending: tuple[str, str] | None = None
        self._commanded = False  # a command has reached the driver (stuck evidence starts)
        self._logs: list = []  # MCAP sinks whose failure is a safety matter (on_log_failure)

    def _thresholds(self, cfg: SafetyConfig) -> None:
        """The checks' limits, copied into C fields (the tick reads them, not cfg)."""
        law = self.law
        self._umin, self._umax = cfg.pump_range(min(law.limits.u_min), max(law.limits.u_max))
        self._ymin, self._ymax, self._high = cfg.y_min, cfg.y_max, cfg.level_high
        self._rate = cfg.rate_cm_s if cfg.rate_cm_s else float("inf")
        self._jump, self._bad_max, self._stale_s = cfg.jump_cm, cfg.bad_samples, cfg.stale_s
        self._stuck_s, self._slew, self._dry_s = cfg.stuck_s, cfg.slew_v_s, cfg.dry_s
        self._stuck_du, self._dry_u, self._dry_rise = cfg.stuck_du, cfg.dry_u, cfg.dry_rise_cm
        self._gmax = cfg.gain_max

    def retune(self, cfg: SafetyConfig) -> None:
        """New thresholds for a running supervisor (a reload or a live command, between two
        ticks); its state (tripped, held, the windows) carries on. enabled and watchdog_s are
        not retuned: the watchdog thread runs with the value it started with."""
        self.cfg = cfg
        self._thresholds(cfg)

    # ---- lifecycle -----------------------------------------------------------------------

    def bind(self, emit: Emit) -> None:
        """The loop hands over its event function (log + sinks)."""
        self.emit = emit

    def begin(self, driver: Driver, wall: bool) -> None:
        """Start of the run; on the wall clock the watchdog thread starts watching."""
        if wall and self._wd_ns:
            self._wd = _Watchdog(self, driver, self.cfg.watchdog_s)
            self._wd.start()

    def end(self, t: float, why: str) -> None:
        """End of the run (pumps already at 0 V): stop the watchdog, enter `stopped`."""
        if self._wd is not None:
            self._wd.halt()
            self._wd = None
        if self.state != STOPPED:
            self._to(t, STOPPED, "info", why)

    def watch(self, sinks: Sequence[object]) -> None:
        """Watch the MCAP log sinks (attribute `failed` set by a dead writer)."""
        self._logs = [s for s in sinks if getattr(s, "name", "") == "mcap"]

    def _log_check(self, t: float) -> tuple[str, str] | None:
        """A dead log: a fatal trip (stop policy) or one warning and on without it. A disk
        about to fill (the sink's free-space guard, `disk_low`) stops in either case."""
        for s in self._logs:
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

    def check(self, t: float, lateness_ns: int, reading: Reading) -> bool:
        """Judge one sample; True when it may reach the law. Trips or resumes as it finds."""
        self.beats += 1
        n = self.n
        y = reading.levels
        if len(y) < n:  # before the watchdog's message is taken, so that one is not lost
            return self._fault(t, ("range", f"driver gave {len(y)} level(s), expected {n}"), False)
        fault = None
        if self.watchdog_msg is not None:
            fault, self.watchdog_msg = ("watchdog", self.watchdog_msg), None
        elif self._wd_ns and lateness_ns > self._wd_ns:
            fault = ("watchdog", f"tick {lateness_ns * 1e-6:.0f} ms late "
                     f"(watchdog {self.cfg.watchdog_s:g} s)")
        v: float; ymin: float; ymax: float; rate: float; jump: float; high: float
        age_r: float; i: cython.Py_ssize_t  # C doubles and a C index when compiled (accel.py)
        ok = True
        ymin, ymax, rate, jump = self._ymin, self._ymax, self._rate, self._jump
        yg, tg, stale, stale_s = self.y_good, self._t_good, reading.stale, self._stale_s
        bad, fresh, high = self._bad, self._fresh_t, self._high
        stuck = self._stuck_s and self._commanded  # the window opens with the first command
        sy = self._stuck_y
        age_r = t - reading.t  # the sample's own age
        for i in range(n):
            v = y[i]
            tp = tg[i]
            # the common case in one test: finite (v - v == 0), in range, rate (jump) plausible
            if not (v - v == 0.0 and ymin <= v <= ymax
                    and (tp is None or abs(v - yg[i]) <= rate * (t - tp) + jump)):
                ok = False
                bad[i] += 1
                if bad[i] >= self._bad_max and fault is None:
                    fault = self._implausible(t, i, v)
                continue
            bad[i] = 0
            yg[i], tg[i] = v, t
            if v > high and fault is None:
                fault = ("level_high", f"tank {i + 1} level {v:.2f} cm above {high:g} cm")
            if not (stale and stale[i]):
                fresh[i] = t
                if stuck:
                    if v != sy[i]:  # a level that moves is not stuck: restart its window
                        sy[i], self._moved_t[i] = v, None
                        self._stuck_lo[i] = self._stuck_hi[i] = self.u_last[i]
                    else:
                        self._stuck(t, i, v)
            if stale_s and fault is None and (age_r > stale_s or t - fresh[i] > stale_s):
                age = max(age_r, t - fresh[i])
                fault = ("stale", f"tank {i + 1} sample {age:.3f} s old "
                         f"(limit {stale_s:g} s)")
        if self._pending is not None and fault is None:
            fault, self._pending = self._pending, None
        if self._logs and not (self.beats & SINK_POLL) and fault is None:
            fault = self._log_check(t)
        if fault is None and ok and self.state == RUNNING:
            return True
        return self._fault(t, fault, ok)

    def _implausible(self, t: float, i: int, v: float) -> tuple[str, str]:
        """Why sample v of tank i failed check(), after bad_samples of them in a row."""
        cfg, k = self.cfg, f", {self._bad[i]} sample(s) in a row"
        if not isfinite(v):
            return "nan", f"tank {i + 1} level reads {v}{k}"
        if v < cfg.y_min or v > cfg.y_max:
            return "range", (f"tank {i + 1} level {v:.3g} cm outside "
                             f"[{cfg.y_min:g}, {cfg.y_max:g}]{k}")
        allow = self._rate * (t - self._t_good[i]) + self._jump
        return "rate", (f"tank {i + 1} level jumped {v - self.y_good[i]:+.3g} cm from its last "
                        f"good sample (allowed {allow:.3g}){k}")

    def _stuck(self, t: float, i: int, v: float) -> None:
        """Level v of tank i is bit-for-bit the last one (check() restarts the window when it
        moves): after its pump has moved by stuck_du, stuck_s of that is a stuck sensor (a
        noiseless level at rest with its pump at rest is not)."""
        t0 = self._moved_t[i]
        if t0 is None:
            u = self.u_last[i]
            if u < self._stuck_lo[i]:
                self._stuck_lo[i] = u
            elif u > self._stuck_hi[i]:
                self._stuck_hi[i] = u
            if self._stuck_hi[i] - self._stuck_lo[i] >= self._stuck_du:
                self._moved_t[i] = t
        elif t - t0 >= self._stuck_s:
            self._pending = ("stuck", f"tank {i + 1} level stuck at {v:.4g} cm for "
                             f"{t - t0:.2f} s since pump {i + 1} moved "
                             f"{self._stuck_hi[i] - self._stuck_lo[i]:.2f} V")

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
        if not ok or max(self.y_good) > self.cfg.level_high - self.cfg.level_hysteresis:
            self._healthy_since = None
        elif self._healthy_since is None:
            self._healthy_since = t
        elif t - self._healthy_since >= self.cfg.resume_s:
            self._to(t, RUNNING, "info", f"healthy for {t - self._healthy_since:.2f} s after "
                     f"{self.cause}")
            self._reset_windows(t)
            self._healthy_since = None
        return ok

    def command(self, t: float, dt: float, u: list[float]) -> list[float]:
        """Filter the law's u into what the driver gets; the law is told what was applied."""
        if self.state != TRIPPED:
            if self._gains() > self._gmax:  # NaN (no adaptive law) passes
                gains = ", ".join(f"{k}={max(v):.4g}" for k, v in
                                  self.law.controller.state().items())
                self._trip(t, "gain_bound", f"adaptive gains {gains} exceed {self._gmax:g}")
        if self.state == TRIPPED:
            return self._apply(u, self.zero)
        v: float; lo: float; hi: float  # C doubles when compiled (rigd/accel.py)
        out, lo, hi = u, self._umin, self._umax
        for v in u:
            if not lo <= v <= hi:  # out of range, or NaN: the slow path sorts out which
                out = self._limit(t, u)
                if out is None:
                    return self._apply(u, self.zero)
                break
        if self._slew and dt > 0.0:
            out = self._slew_limit(dt, out)
        if self._dry_s:
            dry_u, dry_t = self._dry_u, self._dry_t
            for i in range(self.n):
                if out[i] >= dry_u or dry_t[i] is not None:  # a window is open or opens
                    self._dry_run(t, out)
                    if self.state == TRIPPED:
                        return self._apply(u, self.zero)
                    break
        self._commanded = True
        if out is not u:
            return self._apply(u, out)
        self.u_last = u
        return u

    def _limit(self, t: float, u: list[float]) -> list[float] | None:
        """u clamped to the safety pump range; None (and a trip) when a value is not finite."""
        lo, hi = self._umin, self._umax
        if not all(v - v == 0.0 for v in u):
            self._trip(t, "u_nonfinite", f"control law output {list(u)}")
            return None
        return [lo if v < lo else hi if v > hi else v for v in u]

    def _slew_limit(self, dt: float, out: list[float]) -> list[float]:
        """out with each channel's change since the last command held to slew_v_s dt."""
        d = self._slew * dt
        lim = [p - d if w < p - d else p + d if w > p + d else w
               for w, p in zip(out, self.u_last)]
        return out if lim == out else lim

    def _apply(self, u: list[float], out: list[float]) -> list[float]:
        """The model (74) must see the voltage actually applied; a changed channel freezes
        adaptation next tick, as saturation does (anti-windup)."""
        law = self.law
        law.u = out = list(out)
        law.saturated = [a != b for a, b in zip(out, u)]
        self.u_last = out
        return out

    def _dry_run(self, t: float, out: list[float]) -> None:
        """A pump near full for dry_s that does not raise its level: dry pump, leak or failure."""
        dry_u, dry_rise = self._dry_u, self._dry_rise
        for i in range(self.n):
            if out[i] < dry_u:
                self._dry_t[i] = None
                continue
            t0 = self._dry_t[i]
            if t0 is None:
                self._dry_t[i], self._dry_y[i] = t, self.y_good[i]
            elif t - t0 >= self._dry_s:
                rise = self.y_good[i] - self._dry_y[i]
                if rise < dry_rise:
                    self._trip(t, "dry_run", f"pump {i + 1} at >= {dry_u:g} V for "
                               f"{t - t0:.1f} s raised tank {i + 1} by {rise:+.2f} cm "
                               f"(< {dry_rise:g})")
                    return
                self._dry_t[i], self._dry_y[i] = t, self.y_good[i]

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
        self._reset_windows(t)

    def _reset_windows(self, t: float) -> None:
        for i in range(self.n):
            self._stuck_y[i] = None
            self._dry_t[i] = None
            self._fresh_t[i] = t
        self._pending = None

    def finish(self, driver: Driver, clock, t: float, stop_requested: str | None) -> float:
        """The loop is over. A signal stop ramps the pumps down (ramp_down_s); a run that
        reaches its end still tripped (hold policy, never healthy again) raises SafetyTrip,
        so it exits 4 like a stop-policy trip. Returns the rig time at the end."""
        if stop_requested is not None:
            return self._ramp_down(driver, clock, t)
        if self.state == TRIPPED:
            raise SafetyTrip(self.cause, f"run ended still tripped ({self.cause}, hold policy: "
                             f"{self.trips} trip(s), never healthy for {self.cfg.resume_s:g} s "
                             f"since the last)")
        return t

    def _ramp_down(self, driver: Driver, clock, t: float) -> float:
        """Pumps from the last command to 0 V linearly, still paced by the clock."""
        steps = int(round(self.cfg.ramp_down_s / self.period_s))
        if steps <= 0 or self.state == TRIPPED or not any(self.u_last):
            return t
        u0 = list(self.u_last)
        self.emit(t, "info", "ramp_down", f"pumps {', '.join(f'{v:.2f}' for v in u0)} V to 0 V "
                  f"over {self.cfg.ramp_down_s:g} s")
        for k in range(1, steps + 1):
            t = clock.next().t
            self.beats += 1  # alive for the watchdog
            driver.read(t)
            f = 1.0 - k / steps
            self.u_last = [v * f for v in u0]
            driver.write(t, self.u_last)
        return t


class _Watchdog(threading.Thread):
    """Zeroes the pumps from outside the loop when the loop stops ticking for watchdog_s."""

    def __init__(self, sup: Supervisor, driver: Driver, timeout_s: float) -> None:
        super().__init__(name="rigd-watchdog", daemon=True)
        self.sup, self.driver, self.timeout_s = sup, driver, timeout_s
        self._halt = threading.Event()

    def run(self) -> None:
        last, since = -1, time.monotonic()
        poll = self.timeout_s / 4.0
        while not self._halt.wait(poll):
            beats, now = self.sup.beats, time.monotonic()
            if beats != last:
                last, since = beats, now
            elif now - since > self.timeout_s and self.sup.watchdog_msg is None:
                self.driver.safe_state()
                self.sup.watchdog_msg = (f"loop silent for {now - since:.2f} s "
                                         f"(watchdog {self.timeout_s:g} s); pumps zeroed "
                                         f"by the watchdog")
                since = now

    def halt(self) -> None:
        self._halt.set()
        self.join(timeout=1.0)


def supervisor(cfg: SafetyConfig, n: int, law: ControlLaw, period_s: float) -> Supervisor | None:
    """The configured supervisor, or None when [safety] enabled = false."""
    return Supervisor(cfg, n, law, period_s) if cfg.enabled else None

