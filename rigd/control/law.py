"""One control step: nominal model (74), output DO, a control law, pump saturation and
anti-windup, composed so the daemon, replay and offline simulation call the same thing.

Order within a tick k (measured dt = t_k - t_{k-1}):
  1. advance xhat (74) with the previously applied u, dhat (DO) with the previous y, and the
     law's state (adaptive gains, integrators) over the measured dt with the applied u;
  2. dhat_dot = alpha (y - xhat - dhat); sigma and u_raw from the law (before open_loop.until_s
     the open-loop signals; at the first tick after, the law starts from the applied u);
  3. saturate u_raw to the pump range; flag channels at a limit (freezes adaptation next tick).
**Decision** (docs/paper.md, "What x is on the rig"): x in the laws and the DO is xhat.
"""

from __future__ import annotations

import math
from array import array
from operator import itemgetter
from typing import Callable, Sequence

import cython

from . import controllers
from .controllers.base import CompiledLaw, Controller, LawOutputError, checked_output
from .controllers.open_loop import OpenLoop, OpenLoopGains
from .model import TankModel, drift, rk4
from .observer import OutputDO, dhat_rate, zoh_step

_NAN1 = (math.nan,)


def _as_c(c: Controller) -> CompiledLaw | None:
    """c, when the step calls it as C: a CompiledLaw whose update() is CompiledLaw's (a Python
    subclass that overrides update() is called as Python, its override honoured; one that
    overrides update_c() is called as C, its override dispatched as cpdef does)."""
    return c if isinstance(c, CompiledLaw) and type(c).update is CompiledLaw.update else None


def record_picker(controller: Controller, n: int) -> Callable[[], tuple]:
    """() -> the record's law fields this tick (the registry's union, rigd.runtime.record): the law's
    own values where it has the field, NaN elsewhere. Built once per law: a constant for a law
    without fields, else its record() through one C-level itemgetter."""
    own = controllers.law(controller.kind).fields(n)
    union = [name for f in controllers.record_fields() for name in f.names(n)]
    if not own:
        nans = (math.nan,) * len(union)
        return lambda: nans
    get, record = itemgetter(*[own.index(name) if name in own else len(own)
                               for name in union]), controller.record
    if len(union) == 1:
        return lambda: (get(record() + _NAN1),)
    return lambda: get(record() + _NAN1)


@cython.dataclasses.dataclass(frozen=True)
@cython.cclass  # compiled (rigd/accel.py): an extension type the law reads as C (law.pxd)
class Limits:
    """Pump range per channel [V]; the law's output is clamped to it."""

    u_min: tuple[float, ...]
    u_max: tuple[float, ...]


@cython.cclass  # compiled (rigd/accel.py): an extension type, its attributes C struct fields
class ControlLaw:
    """Stateful but pure: everything it knows comes in through step() and applied(); results
    are attributes (u, u_raw, xhat, dhat, dhat_dot, saturated, held, closed_loop), sigma and
    law_fields(), read by the recorder, and peak_gain(), read by the supervisor. Only its own
    methods change its state: whoever changes what reaches the pumps (the supervisor's filter, a
    trip, the loop's ramp-down) says so through applied()."""
    # its fields, the same in pure Python and compiled (law.pxd types them)
    __slots__ = ("model", "observer", "_controller", "limits", "open_loop_until_s", "_open_loop",
                 "_cl", "_ocl", "_xhat", "_dhat", "_dhat_dot", "u_raw", "u", "saturated",
                 "closed_loop", "held", "_y", "_t0", "law_fields", "_e", "_F", "_ua", "_ub",
                 "_sat", "_xv", "_dv", "_ddv", "_ev", "_Fv")

    def __init__(self, model: TankModel, observer: OutputDO, controller: Controller,
                 limits: Limits, x0: list[float] | None = None,
                 open_loop_until_s: float = 0.0, open_loop: Controller | None = None) -> None:
        """open_loop drives the pumps before open_loop_until_s (default: 0 V); the controller
        starts at the first tick at or after it (never, for an infinite until)."""
        n = model.n
        self.model, self.observer, self.limits = model, observer, limits
        self.controller = controller
        self.open_loop_until_s = open_loop_until_s
        self.open_loop = (open_loop if open_loop is not None
                          else OpenLoop(n, OpenLoopGains(u=[0.0] * n)))
        # () -> the record's law fields this tick, NaN where the law has none (rigd.runtime.record)
        self.law_fields = record_picker(controller, n)
        # the estimates and the law's inputs: float arrays, refilled in place each tick, read
        # and set as C through their views (_xv...; in pure Python the arrays themselves)
        self._xhat = array("d", x0 if x0 is not None else [0.0] * n)
        self._dhat, self._dhat_dot = array("d", [0.0] * n), array("d", [0.0] * n)
        self._e, self._F = array("d", [0.0] * n), array("d", [0.0] * n)
        self._xv, self._dv, self._ddv = self._xhat, self._dhat, self._dhat_dot
        self._ev, self._Fv = self._e, self._F
        # step()'s u, two lists in turn: the one refilled is never the last step's, which the
        # supervisor may still hold as its last command; and its saturation flags
        self._ua, self._ub, self._sat = [0.0] * n, [0.0] * n, [False] * n
        self.u_raw = [0.0] * n
        self.u = [0.0] * n
        self.saturated = [False] * n
        self.closed_loop = False
        self.held = False
        self._y = None  # previous measurement, for the DO's ZOH step
        self._t0 = 0.0

    @property
    def controller(self) -> Controller:
        """The closed-loop law (the loop's, or a live switch's)."""
        return self._controller

    @controller.setter
    def controller(self, controller: Controller) -> None:
        self._controller, self._cl = controller, _as_c(controller)

    @property
    def open_loop(self) -> Controller:
        """What drives the pumps before open_loop_until_s (the [open_loop] law, or drive()'s
        source)."""
        return self._open_loop

    @open_loop.setter
    def open_loop(self, source: Controller) -> None:
        self._open_loop, self._ocl = source, _as_c(source)

    @property
    def xhat(self) -> array:
        """The nominal model's state (74) per channel, a float array refilled by each step
        (read-only: a state file's is copied in by resume())."""
        return self._xhat

    @property
    def dhat(self) -> array:
        """The DO's disturbance estimate per channel, refilled by each step."""
        return self._dhat

    @property
    def dhat_dot(self) -> array:
        """dhat_dot = alpha (y - xhat - dhat) per channel, refilled by each step."""
        return self._dhat_dot

    @property
    def sigma(self) -> Sequence[float]:
        """The sliding variable C e (25)-(30) of the last step, per channel."""
        return self.controller.sigma

    def applied(self, u: list[float], clamped: list[bool]) -> None:
        """What reached the pumps this tick, where it differs from step()'s u: the model (74)
        advances with it next tick, and a clamped channel freezes adaptation next tick, as
        saturation does (anti-windup)."""
        self.u = list(u)
        self.saturated = list(clamped)

    def take_over(self, controller: Controller) -> None:
        """`controller` acts from the next step: started there (start() with the applied u);
        its adaptation skips that tick. The one that ran keeps its state (a live switch)."""
        self.controller = controller
        self.law_fields = record_picker(controller, len(self.u))
        self.closed_loop = False

    def unwrap(self, controller: Controller) -> None:
        """A wrapper that has done its job (a finished blend) gives way to the controller it
        wraps, which runs on without a restart."""
        self.controller = controller
        self.law_fields = record_picker(controller, len(self.u))

    def drive(self, source: Controller) -> None:
        """The pumps follow `source` until release(); the closed-loop law pauses (it does not
        adapt while it does not act, so nothing winds up)."""
        self.open_loop = source
        self.open_loop_until_s = math.inf
        self.closed_loop = False

    def release(self, t: float) -> None:
        """Back from drive(): the open-loop phase ends at t."""
        self.open_loop_until_s = t

    def resume(self, xhat: Sequence[float], dhat: Sequence[float]) -> None:
        """A state file's estimates (rigd.service.state), copied into the law's arrays; the
        law acts from the first step, without start(): the restored state is its memory."""
        n = len(self.u)
        if len(xhat) != n or len(dhat) != n:
            raise ValueError(f"xhat and dhat need {n} value(s) each, got {len(xhat)} and "
                             f"{len(dhat)}")
        for i in range(n):
            self._xhat[i], self._dhat[i] = xhat[i], dhat[i]
        self.open_loop_until_s = -math.inf
        self.closed_loop = True

    def closed_for(self, t: float) -> float:
        """How long the controller has acted at rig time t (-1: not yet)."""
        return t - self._t0 if self.closed_loop else -1.0

    def peak_gain(self) -> float:
        """The active law's largest adaptive gain (NaN: none), for the safety supervisor."""
        cl: CompiledLaw = self._cl
        return cl.peak_gain() if cl is not None else self._controller.peak_gain()

    def step(self, t: float, dt: float, y: Sequence[float], yr: Sequence[float],
             yr_dot: Sequence[float]) -> list[float]:
        """Advance the estimators over dt, then compute and return the pump voltages for y.

        Per channel it calls the model's and the observer's functions, C calls when compiled
        (law.pxd cimports them): xhat, dhat, dhat_dot and the controller's inputs e and F are
        float arrays refilled in place, read and set as C. A built-in law (a CompiledLaw) gets
        e, F and dhat_dot as those arrays (update_c, a C call); any other controller as lists
        of its own. The u it returns is one of two lists it refills in turn (valid until the
        step after next: a caller that keeps it longer copies it)."""
        g: float; a: float; yi: float; xi: float; di: float; v: float; m: float  # C doubles
        ri: float; lo: float; hi: float; t_c: float
        i: cython.Py_ssize_t; n: cython.Py_ssize_t  # and a C index when compiled (accel.py)
        obs: OutputDO; model: TankModel  # their fields read as C
        xhat: cython.double[::1] = self._xv
        dhat: cython.double[::1] = self._dv
        dd: cython.double[::1] = self._ddv
        e: cython.double[::1] = self._ev
        F: cython.double[::1] = self._Fv
        yp = self._y
        n = len(self.u)
        obs, model = self.observer, self.model
        k_odd: tuple = model.k_odd  # typed: items read inline
        ctrl = self._controller
        cl: CompiledLaw = self._cl  # a built-in law: called as C (else None)
        src_c: CompiledLaw
        if yp is not None and dt > 0.0:
            g = obs.gain(dt)
            k_even: tuple = model.k_even
            u0: list = self.u  # a list: step() and applied() make it one
            for i in range(n):  # in place: channel i reads only its own old values
                xi = xhat[i]
                dhat[i] = zoh_step(g, yp[i], xi, dhat[i])  # the DO over dt, with the previous y
                xhat[i] = rk4(k_odd[i], k_even[i], xi, u0[i], dt)  # (74), with the applied u
            if self.closed_loop:
                self.held = (cl.adapt(dt, self.u, self.saturated) if cl is not None
                             else ctrl.adapt(dt, self.u, self.saturated))
        self._y = y
        a = obs.alpha
        for i in range(n):
            yi, xi, di, ri = y[i], xhat[i], dhat[i], yr[i]
            dd[i] = dhat_rate(a, yi, xi, di)  # dhat_dot
            e[i] = yi - ri  # (25)
            F[i] = drift(k_odd[i], xi)  # F(xhat) of (74)
        if t < self.open_loop_until_s:
            src, src_c, t_c = self._open_loop, self._ocl, t
        else:
            if not self.closed_loop:  # the law takes over from what the pumps have now
                self.closed_loop, self._t0 = True, t
                ctrl.start(list(self._e), list(self._F), list(self._dhat_dot), yr_dot, self.u)
            src, src_c, t_c = ctrl, cl, t - self._t0
        if src_c is not None:  # a built-in law: as C, on the arrays
            u_raw = src_c.update_c(e, F, dd, yr_dot, t_c)
        else:
            u_raw = src.update(list(self._e), list(self._F), list(self._dhat_dot), yr_dot, t_c)
        # the law's output is a boundary (a plugin's above all): n floats, else law_output
        if type(u_raw) is not list or len(u_raw) != n:
            u_raw = self._checked(src, u_raw)
        u_min: tuple = self.limits.u_min
        u_max: tuple = self.limits.u_max
        ur: list = u_raw  # a list of n, checked above
        u = self._ub if self.u is self._ua else self._ua
        sat = self._sat
        for i in range(n):
            w = ur[i]
            if not isinstance(w, float):
                u_raw = self._checked(src, u_raw)  # raises: names the item
            v, lo, hi = w, u_min[i], u_max[i]
            if v - v == 0.0:  # finite: = min(max(v, lo), hi)
                m = lo if lo > v else v
                m = hi if hi < m else m
            else:  # NaN or inf is not clamped away: the command check trips u_nonfinite
                m = v
            u[i] = m
            sat[i] = m != v
        self.u_raw = u_raw
        self.u, self.saturated = u, sat
        return u

    def _checked(self, src: Controller, u_raw: object) -> list[float]:
        """u_raw as n floats (controllers.base.checked_output), or LawOutputError; the record's
        u_raw is NaN then (what the law gave cannot be logged)."""
        try:
            return checked_output(src, u_raw, len(self.u))
        except LawOutputError:
            self.u_raw = [math.nan] * len(self.u)
            raise
