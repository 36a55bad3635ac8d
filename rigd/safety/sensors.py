"""The sensor checks: is a sample plausible enough to reach the control law?

Per channel: finite, inside [y_min, y_max], a change from the last good sample no larger than
rate_cm_s x elapsed + jump_cm (after bad_samples implausible samples in a row it is a fault;
fewer hold the last command), below level_high, fresh (the sample's own time and the channel's
stale flag, stale_s), and not stuck (unchanged bit for bit for stuck_s after its pump moved by
stuck_du). The checks find faults; the state machine (supervisor.py) decides what a fault does.
"""

from __future__ import annotations

from array import array
from math import isfinite, nan
from typing import Sequence

import cython

from .config import SafetyConfig

Fault = tuple  # (code, message)


@cython.cclass  # compiled (rigd/accel.py): an extension type, its attributes C struct fields
class SensorChecks:
    """Judges each sample of n level channels; keeps the last good level per channel."""

    # its fields, the same in pure Python and compiled (sensors.pxd types them)

    __slots__ = ("cfg", "n", "_ymin", "_ymax", "_high", "_rate", "_jump", "_bad_max", "_stale_s",
                 "_stuck_s", "_stuck_du", "y_good", "_t_good", "_bad", "_fresh_t", "_stuck_y",
                 "_moved_t", "_stuck_lo", "_stuck_hi", "_pending")

    def __init__(self, cfg: SafetyConfig, n: int) -> None:
        self.n = n
        self.retune(cfg)
        self.y_good = [0.0] * n  # last plausible level per channel
        # per channel, C arrays (compiled: typed memoryviews, sensors.pxd), NaN for "none"
        self._t_good = array("d", [nan] * n)  # the last good level's time (NaN: none yet)
        self._bad = array("q", [0] * n)  # implausible samples in a row
        self._fresh_t = array("d", [0.0] * n)
        self._stuck_y = array("d", [nan] * n)  # the level the stuck window holds (NaN: none)
        self._moved_t = array("d", [nan] * n)  # when the pump had moved stuck_du (NaN: not yet)
        self._stuck_lo = array("d", [0.0] * n)
        self._stuck_hi = array("d", [0.0] * n)
        self._pending: Fault | None = None  # a stuck sensor found, reported next

    def retune(self, cfg: SafetyConfig) -> None:
        """The checks' limits, copied into C fields (the tick reads them, not cfg): at the
        start and for a live change (a reload, between two ticks; the windows carry on)."""
        self.cfg = cfg
        self._ymin, self._ymax, self._high = cfg.y_min, cfg.y_max, cfg.level_high
        self._rate = cfg.rate_cm_s if cfg.rate_cm_s else float("inf")
        self._jump, self._bad_max, self._stale_s = cfg.jump_cm, cfg.bad_samples, cfg.stale_s
        self._stuck_s, self._stuck_du = cfg.stuck_s, cfg.stuck_du

    def check(self, t: float, y: Sequence[float], rt: float, stale: Sequence[bool] | None,
              u_last: Sequence[float], commanded: bool, fault: Fault | None) -> tuple | None:
        """Judge one sample, given as a Reading's fields (levels y, time rt, stale flags: the
        caller has read them once): None when every channel is plausible and nothing is wrong
        (the common case, without a tuple), else (fault, ok): `fault` if given (an earlier
        finding wins) or the first fault found on the channels or None, and whether every
        channel was plausible. `u_last`: the pumps' last command, `commanded`: a command has
        reached the driver (stuck evidence starts)."""
        n = self.n
        v: float; ymin: float; ymax: float; rate: float; jump: float; high: float
        age_r: float; prev: float; since: float; i: cython.Py_ssize_t  # C doubles and a
        plausible: cython.bint  # C index when compiled (accel.py)
        tg: cython.double[::1]; fresh: cython.double[::1]; sy: cython.double[::1]
        bad: cython.longlong[::1]  # its C arrays
        none: float = nan
        ok = True
        ymin, ymax, rate, jump = self._ymin, self._ymax, self._rate, self._jump
        yg, stale_s, high = self.y_good, self._stale_s, self._high
        tg = self._t_good
        bad = self._bad
        fresh = self._fresh_t
        sy = self._stuck_y
        stuck = self._stuck_s and commanded  # the window opens with the first command
        age_r = t - rt  # the sample's own age
        for i in range(n):
            yo = y[i]  # the level as given, stored as it is
            v = yo
            since = tg[i]
            # the common case in one test: finite (v - v == 0), in range, rate (jump) plausible
            plausible = v - v == 0.0 and ymin <= v <= ymax
            if plausible and since == since:  # a good sample before (NaN: none yet)
                prev = yg[i]
                plausible = abs(v - prev) <= rate * (t - since) + jump
            if not plausible:
                ok = False
                bad[i] += 1
                if bad[i] >= self._bad_max and fault is None:
                    fault = self._implausible(t, i, v)
                continue
            bad[i] = 0
            yg[i] = yo
            tg[i] = t
            if v > high and fault is None:
                fault = ("level_high", f"tank {i + 1} level {v:.2f} cm above {high:g} cm")
            if not (stale and stale[i]):
                fresh[i] = t
                if stuck:
                    prev = sy[i]
                    if prev != prev or v != prev:  # none yet (NaN), or a level that moves:
                        # not stuck, its window restarts
                        sy[i], self._moved_t[i] = v, none
                        self._stuck_lo[i] = self._stuck_hi[i] = u_last[i]
                    else:
                        self._stuck(t, i, v, u_last)
            if stale_s and fault is None:
                since = fresh[i]
                if age_r > stale_s or t - since > stale_s:
                    age = max(age_r, t - since)
                    fault = ("stale", f"tank {i + 1} sample {age:.3f} s old "
                             f"(limit {stale_s:g} s)")
        if self._pending is not None and fault is None:
            fault, self._pending = self._pending, None
        return None if ok and fault is None else (fault, ok)
    def _implausible(self, t: float, i: int, v: float) -> Fault:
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

    def _stuck(self, t: float, i: cython.Py_ssize_t, v: float, u_last: Sequence[float]) -> None:
        """Level v of tank i is bit-for-bit the last one (check() restarts the window when it
        moves): after its pump has moved by stuck_du, stuck_s of that is a stuck sensor (a
        noiseless level at rest with its pump at rest is not)."""
        t0: float = self._moved_t[i]  # a C double when compiled
        if t0 != t0:  # NaN: the pump has not moved stuck_du yet
            u = u_last[i]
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

    def reset(self, t: float) -> None:
        """After a trip or a resume: the stuck and stale windows start again at t."""
        for i in range(self.n):
            self._stuck_y[i] = nan
            self._fresh_t[i] = t
        self._pending = None
