"""The paper's fixed-gain comparison laws: DOB-SMC [35] (A1)-(A5), DOB-SMC [36] (B1)-(B6),
NDO-SMC [27] (C1)-(C5)."""

from __future__ import annotations

from math import exp

from pydantic import ConfigDict, Field

from ..bounds import GAIN, GAIN_MIN
from ..params import Params
from .base import Law, NoAdaptation, equivalent, sign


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


class _Switching(NoAdaptation):
    """The constructor and gains of the one-omega switching laws, DOB-SMC [35], NDO-SMC [27]."""

    def __init__(self, g: tuple[float, ...], gains: Dobsmc35Gains | NdosmcGains) -> None:
        self.g = g
        self.sigma = [0.0] * len(g)
        self.set_gains(gains)

    def set_gains(self, gains: Dobsmc35Gains | NdosmcGains) -> None:
        self.gains, self.c, self.omega = gains, gains.C, gains.omega


class DOBSMC35(_Switching):
    """s = C e + C dhat_dot (A1); u = -(CG)^-1 [C F + C dhat_dot - C yr_dot + omega sign(s)] (A5)."""

    kind = "dobsmc35"

    def update(self, e: list[float], F: list[float], dhat_dot: list[float],
               yr_dot: list[float], t_c: float) -> list[float]:
        c, g = self.c, self.g
        s = self.sigma = [c * ei + c * dd for ei, dd in zip(e, dhat_dot)]  # (A1)
        u = equivalent(g, F, dhat_dot, yr_dot)
        return [ui - self.omega * sign(si) / (c * gi) for ui, si, gi in zip(u, s, g)]  # (A5)


class DOBSMC36(NoAdaptation):
    """s = C e + C dhat_dot, s' = s - s(0) exp(-lambda t) (B1) with s(0) at the control start;
    u = -(CG)^-1 [C F + C dhat_dot - C yr_dot + lambda s(0) exp(-lambda t) + omega1 s'
    + omega2 sign(s')] (B6). sigma logged is s'."""

    kind = "dobsmc36"

    def __init__(self, g: tuple[float, ...], gains: Dobsmc36Gains) -> None:
        self.g = g
        self.s0 = [0.0] * len(g)
        self.sigma = [0.0] * len(g)
        self.set_gains(gains)

    def set_gains(self, gains: Dobsmc36Gains) -> None:
        """New gains; s(0) stays the start's (it is not adaptive state: it restarts with the
        law, at every start)."""
        self.gains, self.c, self.omega1 = gains, gains.C, gains.omega1
        self.omega2, self.lam = gains.omega2, gains.lambda_

    def start(self, e: list[float], F: list[float], dhat_dot: list[float],
              yr_dot: list[float], u: list[float]) -> None:
        """s(0) of s = C e + C dhat_dot (B1). Not bumpless: (B6) is fixed by s and s(0)."""
        self.s0 = [self.c * ei + self.c * dd for ei, dd in zip(e, dhat_dot)]

    def update(self, e: list[float], F: list[float], dhat_dot: list[float],
               yr_dot: list[float], t_c: float) -> list[float]:
        c, g, lam = self.c, self.g, self.lam
        decay = exp(-lam * t_c)
        u = equivalent(g, F, dhat_dot, yr_dot)
        sp = self.sigma = [c * ei + c * dd - s0 * decay
                           for ei, dd, s0 in zip(e, dhat_dot, self.s0)]  # (B1)
        return [ui - (lam * s0 * decay + self.omega1 * si + self.omega2 * sign(si)) / (c * gi)
                for ui, si, s0, gi in zip(u, sp, self.s0, g)]  # (B6)


class NDOSMC(_Switching):
    """s = C e (C1); u = -(CG)^-1 [C F + C dhat_dot - C yr_dot + omega sign(s)] (C5)."""

    kind = "ndosmc"

    def update(self, e: list[float], F: list[float], dhat_dot: list[float],
               yr_dot: list[float], t_c: float) -> list[float]:
        c, g = self.c, self.g
        s = self.sigma = [c * ei for ei in e]  # (C1)
        u = equivalent(g, F, dhat_dot, yr_dot)
        return [ui - self.omega * sign(si) / (c * gi) for ui, si, gi in zip(u, s, g)]  # (C5)


LAW_35 = Law("dobsmc35", "DOB-SMC [35], (A1)-(A5)", Dobsmc35Gains,
             lambda gains, model, period_s: DOBSMC35(model.k_even, gains))
LAW_36 = Law("dobsmc36", "DOB-SMC [36], (B1)-(B6)", Dobsmc36Gains,
             lambda gains, model, period_s: DOBSMC36(model.k_even, gains))
LAW_NDO = Law("ndosmc", "NDO-SMC [27], (C1)-(C5)", NdosmcGains,
              lambda gains, model, period_s: NDOSMC(model.k_even, gains))
