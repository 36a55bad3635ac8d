"""ABLSMC, Theorem 4, (43)-(48): the paper's proposed adaptive boundary-layer law."""

from __future__ import annotations

import math
from array import array

import cython
from cython.cimports.libc.math import tanh  # math's in Python, C's when compiled

from typing import Literal, Mapping, Sequence

from pydantic import Field

from ..bounds import GAIN, GAIN_MIN
from ..params import Params
from .base import (BETA, KAPPA, CompiledLaw, Law, any_saturated, checked_state, equivalent_one,
                   groups_for)


class AblsmcGains(Params):
    """[controller.ablsmc]: Table 2's gains, plus the bounds and choices the paper leaves open;
    every gain at most bounds.GAIN."""

    C: float = Field(30.5, ge=GAIN_MIN, le=GAIN)
    w: float = Field(0.15, ge=GAIN_MIN, le=GAIN)
    rho1: float = Field(0.05, ge=GAIN_MIN, le=GAIN)
    rho2: float = Field(0.12, ge=GAIN_MIN, le=GAIN)
    beta0: float = Field(0.5, ge=0.0, le=GAIN)
    kappa0: float = Field(0.5, ge=GAIN_MIN, le=GAIN)
    beta_max: float = Field(1000.0, ge=GAIN_MIN, le=GAIN, description="adaptive gain bound")
    kappa_max: float = Field(1000.0, ge=GAIN_MIN, le=GAIN, description="adaptive gain bound")
    dydu: Literal["G", "G_Ts", "constant"] = Field(
        "G", description="dy/du in S = C (dy/du) (CG)^-1 of (44)-(45): G gives S = I, G_Ts gives "
        "S = Ts I, constant gives S = dydu_value / g")
    dydu_value: float = Field(1.0, ge=GAIN_MIN, le=GAIN)
    per_tank: bool = Field(False, description="one set of adaptive gains per tank "
                           "(printed form: shared)")


def phi(kappa: float, sigma: float) -> float:
    """(47): (1 - e^{-k s}) / (1 + e^{-k s}) = tanh(k s / 2); the tanh form never overflows.
    The law's update() calls it (as C when compiled: ablsmc.pxd)."""
    return tanh(0.5 * kappa * sigma)


def psi(sigma: float, p: float) -> float:
    """(48) from the same tick's p = phi(kappa, sigma) (47): s e^{-k s} / (1 + e^{-k s})^2 =
    s / (4 cosh^2(k s / 2)) = s (1 - phi^2) / 4, as 1/cosh^2 = 1 - tanh^2. It never overflows;
    where psi is negligible (|k s| beyond ~30) the subtraction leaves it accurate to about
    |s| 1e-16 absolute, not relative (0 for |k s| beyond ~38). The law's adapt() calls it."""
    return 0.25 * sigma * (1.0 - p * p)


@cython.cclass  # compiled (rigd/accel.py): an extension type, its attributes C struct fields
class ABLSMC(CompiledLaw):
    """u = -(CG)^-1 [C F + C dhat_dot - C yr_dot + w sigma + beta ||C|| phi(kappa, sigma)] (43),
    phi_j = tanh(kappa sigma_j / 2) (47), psi_i = sigma_i / (4 cosh^2(kappa sigma_i / 2)) (48),
    beta' = rho1 sigma^T S phi (44), kappa' = rho2 beta sigma^T S psi (45), S = C (dy/du) (CG)^-1.

    dy/du is not defined in the paper (docs/paper.md, ABLSMC, **Decision (dy/du)**: a named choice):
    "G" gives S = I, "G_Ts" gives S = Ts I, "constant" gives S_i = dydu_value / g_i.
    """
    # its fields, the same in pure Python and compiled (ablsmc.pxd types them)
    __slots__ = ("_g", "gains", "c", "w", "rho1", "rho2", "beta_max", "kappa_max", "dydu",
                 "dydu_value", "groups", "beta", "kappa", "_sigma", "_phi", "_gid", "_S", "_u",
                 "_s_all", "_sv", "_pv", "_gv")

    kind = "ablsmc"

    def __init__(self, g: tuple[float, ...], gains: AblsmcGains) -> None:
        self._g = tuple(g)
        self._gv = array("d", g)
        # sigma and phi: float arrays, refilled each tick, read and set as C through their
        # views (in pure Python the arrays themselves); read-only properties to Python
        self._sigma, self._phi = array("d", [0.0] * len(g)), array("d", [0.0] * len(g))
        self._sv, self._pv = self._sigma, self._phi
        self._u = [0.0] * len(g)  # update()'s output, refilled each tick
        self.groups = []
        self.set_gains(gains)

    @property
    def g(self) -> tuple[float, ...]:
        """G = diag(g) of (74): the model's k_even, fixed at construction."""
        return self._g

    @property
    def sigma(self) -> array:
        """sigma = C e (27) per channel, refilled by each update."""
        return self._sigma

    def _phis(self) -> array:
        return self._phi

    # phi(kappa, sigma) (47) per channel, refilled by each update (a property made by hand:
    # Cython takes a method named phi for the module's phi)
    phi = property(_phis, doc="phi(kappa, sigma) (47) per channel, refilled by each update")

    def set_gains(self, gains: AblsmcGains) -> None:
        """New gains; beta and kappa carry over (clamped to new bounds), or restart from beta0
        and kappa0 when per_tank changes the number of gain groups."""
        g = self._g
        self.gains = gains
        self.c, self.w, self.rho1, self.rho2 = gains.C, gains.w, gains.rho1, gains.rho2
        self.beta_max, self.kappa_max = gains.beta_max, gains.kappa_max
        self.dydu, self.dydu_value = gains.dydu, gains.dydu_value
        self._S = tuple(gains.dydu_value / gi for gi in g)  # S_i of the "constant" reading
        # S of every channel for "G" (1) and "G_Ts" (dt, in adapt()); NaN: the "constant" S_i
        self._s_all = 1.0 if gains.dydu == "G" else 0.0 if gains.dydu == "G_Ts" else math.nan
        groups = groups_for(len(g), gains.per_tank)
        if len(groups) != len(self.groups):
            self.groups = groups
            self.reset()
        else:
            self.beta = [min(b, self.beta_max) for b in self.beta]
            self.kappa = [min(k, self.kappa_max) for k in self.kappa]
        gid = array("q", [0] * len(g))
        for j, grp in enumerate(self.groups):
            for i in grp:
                gid[i] = j
        self._gid = gid

    def reset(self) -> None:
        self.beta = [self.gains.beta0] * len(self.groups)
        self.kappa = [self.gains.kappa0] * len(self.groups)

    def state(self) -> dict[str, list[float]]:
        return {"beta": list(self.beta), "kappa": list(self.kappa)}

    def restore(self, state: Mapping[str, Sequence[float]]) -> None:
        st = checked_state(self.kind, self.state(), state,
                           {"beta": (0.0, self.beta_max), "kappa": (0.0, self.kappa_max)})
        self.beta, self.kappa = st["beta"], st["kappa"]

    def start(self, e: list[float], F: list[float], dhat_dot: list[float],
              yr_dot: list[float], u: list[float]) -> None:
        """Not bumpless: (43) is a static map of sigma and the adaptive gains, so its first u is
        what it is; bending beta or kappa to meet the applied u would falsify (44)-(45)."""
        return None

    def update_c(self, e: cython.double[::1], F: cython.double[::1],
                 dhat_dot: cython.double[::1], yr_dot: Sequence[float],
                 t_c: float) -> list[float]:
        c: float; w: float; cabs: float; s: float; p: float; ui: float; gi: float; bj: float
        kj: float  # C doubles when compiled (accel.py): each item read into one before its
        i: cython.Py_ssize_t; j: cython.Py_ssize_t  # arithmetic, and C indices
        g: cython.double[::1] = self._gv
        sigma: cython.double[::1] = self._sv  # refilled, as phi and u: no list per tick
        phis: cython.double[::1] = self._pv
        gid: cython.longlong[::1] = self._gid
        c, w = self.c, self.w
        beta = self.beta
        kappa = self.kappa
        cabs = abs(c)
        u = self._u
        for i in range(len(sigma)):
            s = c * e[i]  # (27)
            sigma[i], j = s, gid[i]
            kj, bj, gi = kappa[j], beta[j], g[i]
            phis[i] = p = phi(kj, s)  # (47)
            ui = equivalent_one(gi, F[i], dhat_dot[i], yr_dot[i])
            u[i] = ui - (w * s + bj * cabs * p) / (c * gi)  # (43)
        return u

    def adapt(self, dt: float, u: Sequence[float], saturated: Sequence[bool]) -> bool:
        s: float; p: float; S: float; q: float; db: float; dk: float; b: float; k: float
        beta: float; rho1: float; rho2: float; s_all: float  # C doubles when compiled
        i: cython.Py_ssize_t; j: cython.Py_ssize_t; m: cython.Py_ssize_t  # and C indices
        one: cython.bint; held: cython.bint  # C flags when compiled (rigd/accel.py)
        sigma: cython.double[::1] = self._sv
        phis: cython.double[::1] = self._pv
        held = False
        S_c, rho1, rho2 = self._S, self.rho1, self.rho2
        s_all = self._s_all
        one = s_all == s_all
        if one and s_all == 0.0:  # "G_Ts": S = Ts I
            s_all = dt
        groups: list = self.groups
        betas = self.beta
        kappas = self.kappa
        for j in range(len(groups)):
            grp: list = groups[j]
            if any_saturated(grp, saturated):  # anti-windup: frozen while a pump saturates
                held = True
                continue
            beta = betas[j]
            db = dk = 0.0
            for m in range(len(grp)):
                i = grp[m]
                s, p = sigma[i], phis[i]
                S = s_all if one else S_c[i]  # S = C dy/du (CG)^-1
                q = psi(s, p)  # (48)
                db += s * S * p
                dk += s * S * q
            b = beta + dt * rho1 * db  # (44)
            k = kappas[j] + dt * rho2 * beta * dk  # (45)
            if b > self.beta_max:
                b, held = self.beta_max, True
            if k > self.kappa_max:
                k, held = self.kappa_max, True
            betas[j], kappas[j] = b, k
        return held

    def record(self) -> tuple[float, ...]:
        return self.beta[0], self.kappa[0]

    def peak_gain(self) -> float:
        """max(max(beta), max(kappa)), each max as the builtin's (the first of equals kept, a
        later value only when greater) in a C loop: the supervisor asks every tick."""
        b: float; k: float; v: float  # C doubles when compiled (rigd/accel.py)
        beta, kappa = self.beta, self.kappa
        b, k = beta[0], kappa[0]
        for v in beta:
            if v > b:
                b = v
        for v in kappa:
            if v > k:
                k = v
        return b if b > k else k


LAW = Law("ablsmc", "ABLSMC, Theorem 4 (43)-(48)", AblsmcGains,
          lambda gains, model, period_s: ABLSMC(model.k_even, gains), (BETA, KAPPA))
