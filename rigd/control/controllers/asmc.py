"""ASMC, Theorem 3, (31)-(32)."""

from __future__ import annotations

from typing import Mapping, Sequence

import cython
from cython.cimports.libc.math import sqrt  # math's in Python, C's when compiled (accel.py)
from pydantic import Field

from ..bounds import GAIN, GAIN_MIN
from ..params import Params
from .base import (BETA, CompiledLaw, Law, any_saturated, checked_state, equivalent_one, groups_for,
                   sign)


class AsmcGains(Params):
    """[controller.asmc]: Table 2's gains, plus the adaptive gain's bound; every gain at most
    bounds.GAIN."""

    C: float = Field(0.1, ge=GAIN_MIN, le=GAIN)
    w: float = Field(1.1, ge=GAIN_MIN, le=GAIN)
    delta: float = Field(10.15, ge=GAIN_MIN, le=GAIN)
    beta0: float = Field(0.5, ge=0.0, le=GAIN)
    beta_max: float = Field(1000.0, ge=GAIN_MIN, le=GAIN, description="adaptive gain bound")
    per_tank: bool = Field(False, description="one adaptive gain per tank (printed form: "
                           "shared)")


@cython.cclass  # compiled (rigd/accel.py): an extension type, its attributes C struct fields
class ASMC(CompiledLaw):
    """u = -(CG)^-1 [C F + C dhat_dot - C yr_dot + w sigma + beta ||C|| ||sigma||^(1/2) sign(sigma)]
    (31), beta' = delta ||C|| ||sigma||^(3/2) (32). ||sigma|| is the 2-norm over the group,
    sign elementwise (docs/paper.md, ASMC (31)-(32))."""
    # its fields, the same in pure Python and compiled (asmc.pxd types them)
    __slots__ = ("g", "gains", "c", "w", "delta", "beta_max", "groups", "beta", "sigma", "_norm",
                 "_u")

    kind = "asmc"

    def __init__(self, g: tuple[float, ...], gains: AsmcGains) -> None:
        self.g = g
        self.sigma = [0.0] * len(g)
        self._u = [0.0] * len(g)  # update()'s output, refilled each tick
        self.groups = []  # lists of channels (groups_for)
        self.set_gains(gains)

    def set_gains(self, gains: AsmcGains) -> None:
        """New gains; beta carries over (clamped to the new bound), or restarts from beta0
        when per_tank changes the number of gain groups."""
        self.gains = gains
        self.c, self.w, self.delta, self.beta_max = gains.C, gains.w, gains.delta, gains.beta_max
        groups = groups_for(len(self.g), gains.per_tank)
        if len(groups) != len(self.groups):
            self.groups, self._norm = groups, [0.0] * len(groups)
            self.reset()
        else:
            self.beta = [min(b, self.beta_max) for b in self.beta]

    def reset(self) -> None:
        self.beta = [self.gains.beta0] * len(self.groups)

    def state(self) -> dict[str, list[float]]:
        return {"beta": list(self.beta)}

    def restore(self, state: Mapping[str, Sequence[float]]) -> None:
        self.beta = checked_state(self.kind, self.state(), state,
                                  {"beta": (0.0, self.beta_max)})["beta"]

    def start(self, e: list[float], F: list[float], dhat_dot: list[float],
              yr_dot: list[float], u: list[float]) -> None:
        """Not bumpless: (31) is a static map of sigma and beta (see ABLSMC.start)."""
        return None

    def update_c(self, e: cython.double[::1], F: cython.double[::1],
                 dhat_dot: cython.double[::1], yr_dot: Sequence[float],
                 t_c: float) -> list[float]:
        c: float; w: float; s: float; acc: float; norm: float; r: float; ui: float
        i: cython.Py_ssize_t; j: cython.Py_ssize_t; m: cython.Py_ssize_t  # C doubles and C
        # indices when compiled (accel.py): each list item read into a double first
        c, g, w = self.c, self.g, self.w
        sigma = self.sigma  # refilled, as u: no list per tick
        u = self._u
        for i in range(len(sigma)):
            sigma[i] = c * e[i]  # (27)
            u[i] = equivalent_one(g[i], F[i], dhat_dot[i], yr_dot[i])
        groups, beta, norms = self.groups, self.beta, self._norm
        for j in range(len(groups)):
            grp = groups[j]
            acc = 0.0  # sum()'s float path: 0.0 + each square in turn
            for m in range(len(grp)):
                s = sigma[grp[m]]
                acc += s * s
            norm = sqrt(acc)
            norms[j] = norm
            r = beta[j] * abs(c) * sqrt(norm)  # ||C|| = max|c_i| = |c|
            for m in range(len(grp)):
                i = grp[m]
                s, ui = sigma[i], u[i]
                u[i] = ui - (w * s + r * sign(s)) / (c * g[i])  # (31)
        return u

    @cython.cpow(True)  # compiled, x ** 1.5 of C doubles is C's pow(), as Python's float **
    # (Cython's default takes it through complex pow: other last bits)
    def adapt(self, dt: float, u: Sequence[float], saturated: Sequence[bool]) -> bool:
        b: float; nj: float; j: cython.Py_ssize_t  # C when compiled
        held: cython.bint  # a C flag when compiled
        held = False
        groups, beta, norms = self.groups, self.beta, self._norm
        for j in range(len(groups)):
            grp = groups[j]
            if any_saturated(grp, saturated):  # anti-windup: frozen while a pump saturates
                held = True
                continue
            nj = norms[j]
            b = beta[j] + dt * self.delta * abs(self.c) * nj ** 1.5  # (32)
            if b > self.beta_max:
                b, held = self.beta_max, True
            beta[j] = b
        return held

    def record(self) -> tuple[float, ...]:
        return (self.beta[0],)

    def peak_gain(self) -> float:
        """max(beta) as the builtin's (a later value only when greater), in a C loop."""
        b: float; v: float  # C doubles when compiled (rigd/accel.py)
        beta = self.beta
        b = beta[0]
        for v in beta:
            if v > b:
                b = v
        return b


LAW = Law("asmc", "ASMC, Theorem 3 (31)-(32)", AsmcGains,
          lambda gains, model, period_s: ASMC(model.k_even, gains), (BETA,))
