"""The loop's way out: the ramp to 0 V after a stop request, the safe tick, the safe sample
after a fault, and the watchdog's last gasp; each ends with the pumps at 0 V in the log.

- a stop request ramps the pumps from the last command to 0 V over ramp_down_s, each ramp tick
  a sample, then the safe tick; a second signal (`forced`) ends the ramp at the next tick;
- a fault mid-tick zeroes the pumps with safe_state(), bounded, and records that as the safe
  sample (levels NaN where the tick got none);
- the watchdog's last resort, while the control thread is stuck in a driver call, records the
  0 V sample at the stuck tick from the watchdog's thread.
The tick (rigd.runtime.loop) calls in here only once a way out has begun.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Callable

from . import boundary
from .record import fields
from .timing import TickTimes
from ..control.signals import value_at
from ..safety.watchdog import LinkHung, Watchdog

if TYPE_CHECKING:
    from .parts import LoopParts

# what the loop commands: the law (through the supervisor), a ramp to 0 V, the safe tick
CONTROL, RAMP, SAFE, EXITING = 0, 1, 2, 3
# where a tick is, to tell a driver's fault from rigd's own
P_CLOCK, P_READ, P_CHECK, P_UPDATE, P_WRITE, P_RECORD = 0, 1, 2, 3, 4, 5
PHASE_NAMES = ("the clock", "driver read", "the reading's check", "the law's update",
               "driver write", "the record")


class WayOut:
    """The way out of one loop, over its parts. `record` builds a tick's record (the loop's one
    builder), `skips` counts skipped ticks into the loop's events, `beat` is the tick's driver
    stretch (the watchdog's)."""

    def __init__(self, parts: LoopParts, record: Callable[..., tuple],
                 skips: Callable[[float, int], None], beat) -> None:
        self.parts, self.record, self.skips, self.beat = parts, record, skips, beat
        self.mode = CONTROL  # what the loop commands now (read by the signal handler)
        self.safe_done = False  # the safe tick (0 V) has been sent
        self._ramp_u0: list[float] = []
        self._ramp_steps = self._ramp_k = 0

    def begin(self) -> None:
        """The way out begins on the control thread: the sinks keep room for its last sample
        and events, or wait for it until a second signal (rigd.sinks.base.QueueSink.way_out),
        whatever a burst did to their queues."""
        for s in self.parts.sinks:
            way_out = getattr(s, "way_out", None)
            if way_out is not None:
                way_out(self._forced)

    def _forced(self) -> bool:
        return self.parts.forced is not None

    def wind_down(self, t: float) -> int:
        """A stop was requested: ramp from the last command to 0 V over ramp_down_s, or go to
        the safe tick at once (no ramp asked for, pumps already off, or the supervisor has
        them at 0 V)."""
        p = self.parts
        sup, u0 = p.supervisor, list(p.law.u)
        for s in p.sinks:  # the stop's events and the ramp may use the sinks' reserve
            stopping = getattr(s, "stopping", None)
            if stopping is not None:
                stopping()
        steps = int(round(p.ramp_down_s / p.period_s))
        if (steps > 1 and any(u0) and not p.forced
                and (sup is None or sup.state != "tripped")):
            self._ramp_u0, self._ramp_steps, self._ramp_k = u0, steps, 0
            p.event(t, "info", "ramp_down", f"pumps {', '.join(f'{v:.2f}' for v in u0)} V "
                    f"to 0 V over {p.ramp_down_s:g} s ({steps} ticks)")
            self.mode = RAMP
        else:
            self.mode = SAFE
        return self.mode

    def command(self, mode: int, t: float, dt: float, lat_ns: int, reading, y, yr,
                yrd) -> list[float]:
        """The command of a ramp or safe tick. The supervisor still judges the sample (a
        fault trips and zeroes at once), the law still steps on good samples (its estimates
        stay in the log) and is told what was applied instead of its own u."""
        sup, law = self.parts.supervisor, self.parts.law
        ok = sup.check(t, lat_ns, reading) if sup is not None else True
        if ok:
            law.step(t, dt, y, yr, yrd)
        if mode == RAMP and self.parts.forced is None:
            self._ramp_k += 1
            f = 1.0 - self._ramp_k / self._ramp_steps
            u = [v * f for v in self._ramp_u0]
            if sup is not None:
                u = sup.command(t, dt, u)
            if self._ramp_k >= self._ramp_steps - 1:
                self.mode = SAFE
        else:
            u = [0.0] * len(y)
            self.mode, self.safe_done = SAFE, True
        law.applied(u, [a != b for a, b in zip(u, law.u)])
        return u

    def safe_sample(self, tick, phase: int, reading, t: float, c0: int, c1: int, c2: int,
                    buf, j: int, sink_us: float, times: TickTimes) -> tuple[float, int]:
        """The pumps to 0 V with safe_state() (bounded), recorded as the last sample: at the
        interrupted tick (its levels where its reading passed the check, else NaN), or, when
        the fault fell between ticks, at the next deadline. Returns (t, j): the sample's rig
        time and the timing buffer's fill."""
        p = self.parts
        res, n, law = p.result, len(p.refs), p.law
        ok, exc = boundary.bounded(p.driver.safe_state, p.call_s, "safe-state")
        if not ok or exc is not None:
            why = (f"safe_state() did not return within {p.call_s:g} s" if not ok else
                   f"safe_state() raised {type(exc).__name__}: {exc}")
            p.event(t, "error", "safe_state_failed", f"{boundary.describe(p.driver)} "
                    f"{why}: the pumps could not be confirmed at 0 V")
            return t, j
        now = time.perf_counter_ns()
        if tick is None:
            return t, j  # the clock never started: no tick to speak of
        within = P_READ <= phase <= P_WRITE
        if within:  # the interrupted tick becomes the safe sample
            k, t, lat_ns = tick.k, tick.t, tick.lateness_ns
            if tick.skipped:
                res.skipped_ticks += tick.skipped
                self.skips(t, tick.skipped)
        else:  # between ticks: the next deadline
            k, lat_ns = tick.k + 1, 0
            t = k * p.period_s
            c0 = c1 = c2 = now
        read_ns = (c1 if phase > P_CHECK else now) - c0
        upd_ns = (c2 if phase > P_UPDATE else now) - c1 if phase > P_CHECK else 0
        wr_ns = now - c2 if phase == P_WRITE else 0
        y = list(reading.levels) if phase > P_CHECK and within else [float("nan")] * n
        yr, yrd = self.refs_at(t)
        u = [0.0] * n
        law.applied(u, [a != b for a, b in zip(u, law.u)])
        res.ticks += 1
        if lat_ns > p.late_ns:
            res.late_ticks += 1
        for i in range(n):
            res.tanks[i].add(t, y[i], yr[i], 0.0)
        if j + 6 > times.size:  # a full block whose fold was cut short (a library caller's
            # Ctrl-C inside numpy's Python, before its merge): folded now, the row after it
            times.fold(j)
            j = 0
        buf[j], buf[j + 1], buf[j + 2] = lat_ns, now - c0, read_ns
        buf[j + 3], buf[j + 4], buf[j + 5] = upd_ns, wr_ns, 0
        j += 6
        if j == times.size:
            times.fold(j)
            j = 0
        if p.sinks:
            rec = self.exit_record(res.ticks - 1, k, t, time.time_ns(), lat_ns, now - c0,
                                   read_ns, upd_ns, wr_ns, sink_us, y, yr, yrd)
            for s in p.sinks:
                try:
                    s.submit(rec)
                except Exception as exc:  # noqa: BLE001 - a broken sink must not stop the way out
                    p.event(t, "error", "sink_failed", f"{type(exc).__name__}: {exc}")
        return t, j

    def last_gasp(self, why: str, zeroed: bool) -> None:
        """The watchdog's last resort, from its thread while the control thread is stuck in a
        driver call it cannot be interrupted out of: the 0 V sample at the stuck tick (levels
        NaN; only when the watchdog's safe_state() returned) and the ending event."""
        p = self.parts
        res, n, tick = p.result, len(p.refs), p.clock.tick
        self.mode = EXITING
        t = tick.t
        self.begin()
        if zeroed and p.sinks:
            yr, yrd = self.refs_at(t)
            busy = time.perf_counter_ns() - self.beat[0]
            seq = tick.k - res.skipped_ticks - tick.skipped  # k = seq + every deadline skipped
            rec = self.exit_record(seq, tick.k, t, time.time_ns(), tick.lateness_ns, busy,
                                   busy, 0, 0, 0.0, [float("nan")] * n, yr, yrd)
            for s in p.sinks:
                s.submit(rec)
                hand_over = getattr(s, "hand_over", None)
                if hand_over is not None:
                    hand_over()  # before the event, from this thread too
        p.event(t, *res.end("driver", "timeout", why))

    def exit_record(self, seq: int, k: int, t: float, wall: int, lat_ns: int, c_ns: int,
                    r_ns: int, u_ns: int, w_ns: int, sink_us: float, y, yr, yrd) -> tuple:
        """The way out's 0 V record: the law's fields as the law left them, or NaN where they
        would not make a record (a law that returned a string or the wrong count: the fault
        being handled may be its own), so the safe sample is logged whatever the law's state."""
        law, n = self.parts.law, len(self.parts.refs)
        names = fields(n)
        try:
            rec = self.record(seq, k, t, wall, lat_ns, c_ns, r_ns, u_ns, w_ns, sink_us, y, yr,
                              yrd, [0.0] * n, law)
            if len(rec) == len(names) and all(isinstance(v, (int, float)) for v in rec):
                return rec
        except Exception:  # noqa: BLE001 - whatever the law left, the record is built below
            pass
        closed = law.closed_loop is True
        known = {"seq": seq, "k": k, "t": t, "wall_ns": wall, "lateness_us": lat_ns * 1e-3,
                 "compute_us": c_ns * 1e-3, "read_us": r_ns * 1e-3, "update_us": u_ns * 1e-3,
                 "write_us": w_ns * 1e-3, "sink_us": sink_us, "saturated": 0, "held": False,
                 "closed_loop": closed}
        for i in range(n):
            known[f"y{i + 1}"], known[f"yr{i + 1}"] = float(y[i]), float(yr[i])
            known[f"yr_dot{i + 1}"], known[f"u{i + 1}"] = float(yrd[i]), 0.0
        return tuple(known.get(name, math.nan) for name in names)

    def refs_at(self, t: float) -> tuple[list[float], list[float]]:
        """Each reference's (value, derivative) at t for the way out's last sample, NaN for one
        that raises or gives no pair of numbers: the fault being handled may be its own."""
        n = len(self.parts.refs)
        yr, yrd = [math.nan] * n, [math.nan] * n
        for i, ref in enumerate(self.parts.refs):
            try:
                v, d = value_at(ref, t)
                yr[i], yrd[i] = float(v), float(d)
            except Exception:  # noqa: BLE001 - whatever it is, the pumps are already at 0 V
                pass
        return yr, yrd

    @staticmethod
    def zero(u) -> bool:
        return u is not None and not any(u)

    @staticmethod
    def hung(exc: LinkHung, wd: Watchdog | None) -> str:
        """A link fault's message: the watchdog's own where it said one."""
        return wd.message if wd is not None and wd.message else str(exc)

    @staticmethod
    def stuck_in(phase: int, c0: int) -> str:
        """For a forced stop: where the loop was, when it was stuck in a driver call."""
        if P_READ <= phase <= P_WRITE:
            return (f"; the loop was in {PHASE_NAMES[phase]} for "
                    f"{(time.perf_counter_ns() - c0) * 1e-9:.2f} s")
        return ""
