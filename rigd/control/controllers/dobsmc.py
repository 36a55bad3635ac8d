"""The paper's fixed-gain comparison laws: DOB-SMC [35] (A1)-(A5), DOB-SMC [36] (B1)-(B6),
NDO-SMC [27] (C1)-(C5)."""

from __future__ import annotations

from typing import Sequence

import cython
from cython.cimports.libc.math import exp  # math's in Python, C's when compiled (accel.py)
from pydantic import ConfigDict, Field

from ..bounds import GAIN, GAIN_MIN
from ..params import Params
from .base import Law, NoAdaptation, equivalent_one, sign


class Dobsmc35Gains(Params):
    """[controller.dobsmc35]: Table 2's gains, each at most bounds.GAIN."""

    C: float = Field(5.0, ge=GAIN_MIN, le=GAIN)
    omega: float = Field(10.5, ge=GAIN_MIN, le=GAIN)


class Dobsmc36Gains(Params):
    """[controller.dobsmc36]: Table 2's gains (`lambda` in TOML, a Python keyword), each at
    most bounds.GAIN."""

    model_config = ConfigDict(populate_by_name=True)  # merged with Params' strict settings

    C: float = Field(10.5, ge=GAIN_MIN, le=GAIN)
    omega1: float = Field(0.5, ge=GAIN_MIN, le=GAIN)
    omega2: float = Field(5.5, ge=GAIN_MIN, le=GAIN)
    lambda_: float = Field(0.9, ge=GAIN_MIN, le=GAIN, alias="lambda")


class NdosmcGains(Params):
    """[controller.ndosmc]: Table 2's gains, each at most bounds.GAIN."""

    C: float = Field(2.5, ge=GAIN_MIN, le=GAIN)
    omega: float = Field(10.25, ge=GAIN_MIN, le=GAIN)


@cython.cclass  # compiled (rigd/accel.py): an extension type, its fields C (dobsmc.pxd)
class _Switching(NoAdaptation):
    """The constructor and gains of the one-omega switching laws, DOB-SMC [35], NDO-SMC [27].
    sigma and the output u are buffers of n values, refilled by every update()."""

    # its fields, the same in pure Python and compiled (dobsmc.pxd types them)
    __slots__ = ("g", "gains", "c", "omega", "sigma", "_u")

    def __init__(self, g: tuple[float, ...], gains: Dobsmc35Gains | NdosmcGains) -> None:
        self.g = g
        self.sigma = [0.0] * len(g)
        self._u = [0.0] * len(g)
        self.set_gains(gains)

    def set_gains(self, gains: Dobsmc35Gains | NdosmcGains) -> None:
        self.gains, self.c, self.omega = gains, gains.C, gains.omega


@cython.cclass
class DOBSMC35(_Switching):
    """s = C e + C dhat_dot (A1); u = -(CG)^-1 [C F + C dhat_dot - C yr_dot + omega sign(s)] (A5)."""

    __slots__ = ()

    kind = "dobsmc35"

    def update_c(self, e: cython.double[::1], F: cython.double[::1],
                 dhat_dot: cython.double[::1], yr_dot: Sequence[float],
                 t_c: float) -> list[float]:
        c: float; s: float; ei: float; dd: float; gi: float  # C doubles when compiled: each
        i: cython.Py_ssize_t  # item read into one before its arithmetic; a C index
        c, g, sigma, u = self.c, self.g, self.sigma, self._u
        for i in range(len(u)):
            ei, dd, gi = e[i], dhat_dot[i], g[i]
            s = c * ei + c * dd  # (A1)
            sigma[i] = s
            u[i] = equivalent_one(gi, F[i], dd, yr_dot[i]) \
                - self.omega * sign(s) / (c * gi)  # (A5)
        return u


@cython.cclass  # compiled (rigd/accel.py): an extension type, its fields C (dobsmc.pxd)
class DOBSMC36(NoAdaptation):
    """s = C e + C dhat_dot, s' = s - s(0) exp(-lambda t) (B1) with s(0) at the control start;
    u = -(CG)^-1 [C F + C dhat_dot - C yr_dot + lambda s(0) exp(-lambda t) + omega1 s'
    + omega2 sign(s')] (B6). sigma logged is s'; it, s(0) and u are buffers of n values."""

    # its fields, the same in pure Python and compiled (dobsmc.pxd types them)
    __slots__ = ("g", "gains", "c", "omega1", "omega2", "lam", "s0", "sigma", "_u")

    kind = "dobsmc36"

    def __init__(self, g: tuple[float, ...], gains: Dobsmc36Gains) -> None:
        self.g = g
        self.s0 = [0.0] * len(g)
        self.sigma = [0.0] * len(g)
        self._u = [0.0] * len(g)
        self.set_gains(gains)

    def set_gains(self, gains: Dobsmc36Gains) -> None:
        """New gains; s(0) stays the start's (it is not adaptive state: it restarts with the
        law, at every start)."""
        self.gains, self.c, self.omega1 = gains, gains.C, gains.omega1
        self.omega2, self.lam = gains.omega2, gains.lambda_

    def start(self, e: list[float], F: list[float], dhat_dot: list[float],
              yr_dot: list[float], u: list[float]) -> None:
        """s(0) of s = C e + C dhat_dot (B1). Not bumpless: (B6) is fixed by s and s(0)."""
        c: float; ei: float; dd: float  # C doubles when compiled
        i: cython.Py_ssize_t
        c, s0 = self.c, self.s0
        for i in range(len(s0)):
            ei, dd = e[i], dhat_dot[i]
            s0[i] = c * ei + c * dd

    def update_c(self, e: cython.double[::1], F: cython.double[::1],
                 dhat_dot: cython.double[::1], yr_dot: Sequence[float],
                 t_c: float) -> list[float]:
        c: float; lam: float; decay: float; s: float; s0i: float; ei: float; dd: float
        gi: float  # C doubles when compiled: each item read into one before its arithmetic
        i: cython.Py_ssize_t  # and a C index
        c, g, lam, s0, sigma, u = self.c, self.g, self.lam, self.s0, self.sigma, self._u
        decay = exp(-lam * t_c)
        for i in range(len(u)):
            ei, dd, gi, s0i = e[i], dhat_dot[i], g[i], s0[i]
            s = c * ei + c * dd - s0i * decay  # (B1)
            sigma[i] = s
            u[i] = equivalent_one(gi, F[i], dd, yr_dot[i]) - (
                lam * s0i * decay + self.omega1 * s + self.omega2 * sign(s)) / (c * gi)  # (B6)
        return u


@cython.cclass
class NDOSMC(_Switching):
    """s = C e (C1); u = -(CG)^-1 [C F + C dhat_dot - C yr_dot + omega sign(s)] (C5)."""

    __slots__ = ()

    kind = "ndosmc"

    def update_c(self, e: cython.double[::1], F: cython.double[::1],
                 dhat_dot: cython.double[::1], yr_dot: Sequence[float],
                 t_c: float) -> list[float]:
        c: float; s: float; ei: float; gi: float  # C doubles when compiled: each item read
        i: cython.Py_ssize_t  # into one before its arithmetic; a C index
        c, g, sigma, u = self.c, self.g, self.sigma, self._u
        for i in range(len(u)):
            ei, gi = e[i], g[i]
            s = c * ei  # (C1)
            sigma[i] = s
            u[i] = equivalent_one(gi, F[i], dhat_dot[i], yr_dot[i]) \
                - self.omega * sign(s) / (c * gi)  # (C5)
        return u


LAW_35 = Law("dobsmc35", "DOB-SMC [35], (A1)-(A5)", Dobsmc35Gains,
             lambda gains, model, period_s: DOBSMC35(model.k_even, gains))
LAW_36 = Law("dobsmc36", "DOB-SMC [36], (B1)-(B6)", Dobsmc36Gains,
             lambda gains, model, period_s: DOBSMC36(model.k_even, gains))
LAW_NDO = Law("ndosmc", "NDO-SMC [27], (C1)-(C5)", NdosmcGains,
              lambda gains, model, period_s: NDOSMC(model.k_even, gains))
