"""The command filter: what the control law asks of the pumps, made safe to send.

Every u is checked finite (a NaN or inf is a fault: it never reaches a driver), clamped to the
safety pump range and slew-limited; the adaptive gains are held below gain_max; and the dry-run
guard watches each pump near full (dry_u for dry_s must raise its level by dry_rise_cm: a dry
pump, a failed pump or a leak otherwise). The law is told what was applied (law.applied), so
its model (74) sees the voltage actually sent and a changed channel freezes adaptation.
The filter finds faults; the state machine (supervisor.py) decides what a fault does.
"""

from __future__ import annotations

from typing import Sequence

import cython

from ..control.law import ControlLaw
from .config import SafetyConfig

Fault = tuple  # (code, message)


def finite(u: list[float]) -> bool:
    """Every value of u is a finite number (v - v is 0 only for those)."""
    v: float  # a C double when compiled (rigd/accel.py)
    for v in u:
        if not v - v == 0.0:
            return False
    return True


@cython.cclass  # compiled (rigd/accel.py): an extension type, its attributes C struct fields
class CommandFilter:
    """Filters the law's u for n pumps (the last command sent is the caller's: the
    supervisor owns it, zeros of a trip included)."""

    # its fields, the same in pure Python and compiled (command.pxd types them)

    __slots__ = ("n", "law", "fault", "_umin", "_umax", "_slew", "_dry_s", "_dry_u", "_dry_rise",
                 "_gmax", "zero", "_levels", "_dry_t", "_dry_y")

    def __init__(self, cfg: SafetyConfig, n: int, law: ControlLaw,
                 levels: list[float]) -> None:
        """`levels`: the sensor checks' last good level per channel (read by the dry-run
        guard; the sensor checks own it)."""
        self.n, self.law = n, law
        self.fault: Fault | None = None  # why the last filter() returned None
        self.retune(cfg)
        self.zero = [0.0] * n
        self._levels = levels
        self._dry_t: list[float | None] = [None] * n
        self._dry_y = [0.0] * n

    def retune(self, cfg: SafetyConfig) -> None:
        """The filter's limits, copied into C fields: at the start and for a live change (a
        reload, between two ticks; the dry-run windows carry on)."""
        law = self.law
        self._umin, self._umax = cfg.pump_range(min(law.limits.u_min), max(law.limits.u_max))
        self._slew, self._dry_s = cfg.slew_v_s, cfg.dry_s
        self._dry_u, self._dry_rise = cfg.dry_u, cfg.dry_rise_cm
        self._gmax = cfg.gain_max

    def filter(self, t: float, dt: float, u: Sequence[float],
               u_last: Sequence[float]) -> list[float] | None:
        """The command to send for the law's u (`u_last`: the last one sent), or None (a
        fault, in `fault`): the caller trips and sends zeroed()."""
        if self.law.peak_gain() > self._gmax:  # every tank's gain group; NaN (no adaptive
            # law) passes
            self.fault = self._gain_fault()
            return None
        v: float; lo: float; hi: float  # C doubles when compiled (rigd/accel.py)
        i: cython.Py_ssize_t; n: cython.Py_ssize_t  # and C indices
        out, lo, hi = u, self._umin, self._umax
        for v in u:
            if not lo <= v <= hi:  # out of range, or NaN: the slow path sorts out which
                if not finite(u):
                    self.fault = ("u_nonfinite", f"control law output {list(u)}")
                    return None
                out = [lo if w < lo else hi if w > hi else w for w in u]
                break
        if self._slew and dt > 0.0:
            out = self._slew_limit(dt, out, u_last)
        if self._dry_s:
            n = self.n
            dry_u, dry_t = self._dry_u, self._dry_t
            for i in range(n):
                if out[i] >= dry_u or dry_t[i] is not None:  # a window is open or opens
                    if self._dry_run(t, out):
                        return None
                    break
        if out is not u:
            return self._apply(u, out)
        return u

    def _gain_fault(self) -> Fault:
        """Which adaptive gains exceed gain_max (out of filter(): a C method holds no closure)."""
        gains = ", ".join(f"{k}={max(v):.4g}" for k, v in self.law.controller.state().items())
        return "gain_bound", f"adaptive gains {gains} exceed {self._gmax:g}"

    def zeroed(self, u: list[float]) -> list[float]:
        """The pumps at 0 V instead of the law's u (a trip, or held tripped)."""
        return self._apply(u, self.zero)

    def _slew_limit(self, dt: float, out: Sequence[float], u_last: Sequence[float]) -> list[float]:
        """out with each channel's change since the last command held to slew_v_s dt (out
        itself when no channel changed). A C method when compiled (command.pxd)."""
        d: float; w: float; p: float; m: float; i: cython.Py_ssize_t; n: cython.Py_ssize_t
        changed: cython.bint = False  # C doubles, a C index and flag when compiled
        d = self._slew * dt
        n = min(len(out), len(u_last))  # zip's length
        lim = [0.0] * n
        for i in range(n):
            w, p = out[i], u_last[i]
            m = p - d if w < p - d else p + d if w > p + d else w
            lim[i] = m
            changed = changed or m != w
        return lim if changed or n != len(out) else out

    def _apply(self, u: list[float], out: list[float]) -> list[float]:
        """The model (74) must see the voltage actually applied; a changed channel freezes
        adaptation next tick, as saturation does (anti-windup)."""
        out = list(out)
        self.law.applied(out, [a != b for a, b in zip(out, u)])
        return out

    def _dry_run(self, t: float, out: list[float]) -> bool:
        """A pump near full for dry_s that does not raise its level: dry pump, leak or failure.
        True (and `fault`) when one is found."""
        dry_u, dry_rise, y = self._dry_u, self._dry_rise, self._levels
        for i in range(self.n):
            if out[i] < dry_u:
                self._dry_t[i] = None
                continue
            t0 = self._dry_t[i]
            if t0 is None:
                self._dry_t[i], self._dry_y[i] = t, y[i]
            elif t - t0 >= self._dry_s:
                rise = y[i] - self._dry_y[i]
                if rise < dry_rise:
                    self.fault = ("dry_run", f"pump {i + 1} at >= {dry_u:g} V for "
                                  f"{t - t0:.1f} s raised tank {i + 1} by {rise:+.2f} cm "
                                  f"(< {dry_rise:g})")
                    return True
                self._dry_t[i], self._dry_y[i] = t, y[i]
        return False

    def reset(self) -> None:
        """After a trip or a resume: the dry-run windows start again."""
        for i in range(self.n):
            self._dry_t[i] = None
