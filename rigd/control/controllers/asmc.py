"""ASMC, Theorem 3, (31)-(32)."""

from __future__ import annotations

from math import sqrt
from typing import Mapping, Sequence

from pydantic import Field

from ..bounds import GAIN
from ..params import Params
from .base import BETA, Law, checked_state, equivalent, groups_for, sign


class AsmcGains(Params):
    """[controller.asmc]: Table 2's gains, plus the adaptive gain's bound; every gain at most
    bounds.GAIN."""

    C: float = Field(0.1, gt=0.0, le=GAIN)
    w: float = Field(1.1, gt=0.0, le=GAIN)
    delta: float = Field(10.15, gt=0.0, le=GAIN)
    beta0: float = Field(0.5, ge=0.0, le=GAIN)
    beta_max: float = Field(1000.0, gt=0.0, le=GAIN, description="adaptive gain bound")
    per_tank: bool = Field(False, description="one adaptive gain per tank (printed form: "
                           "shared)")


class ASMC:
    """u = -(CG)^-1 [C F + C dhat_dot - C yr_dot + w sigma + beta ||C|| ||sigma||^(1/2) sign(sigma)]
    (31), beta' = delta ||C|| ||sigma||^(3/2) (32). ||sigma|| is the 2-norm over the group,
    sign elementwise (equations.md)."""

    kind = "asmc"

    def __init__(self, g: tuple[float, ...], gains: AsmcGains) -> None:
        self.g = g
        self.sigma = [0.0] * len(g)
        self.groups: list[list[int]] = []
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

    def update(self, e: list[float], F: list[float], dhat_dot: list[float],
               yr_dot: list[float], t_c: float) -> list[float]:
        c, g = self.c, self.g
        sigma = self.sigma = [c * ei for ei in e]  # (27)
        u = equivalent(g, F, dhat_dot, yr_dot)
        for j, grp in enumerate(self.groups):
            norm = sqrt(sum(sigma[i] * sigma[i] for i in grp))
            self._norm[j] = norm
            r = self.beta[j] * abs(c) * sqrt(norm)  # ||C|| = max|c_i| = |c|
            for i in grp:
                u[i] -= (self.w * sigma[i] + r * sign(sigma[i])) / (c * g[i])  # (31)
        return u

    def adapt(self, dt: float, u: list[float], saturated: list[bool]) -> bool:
        held = False
        for j, grp in enumerate(self.groups):
            if any(saturated[i] for i in grp):  # anti-windup: frozen while a pump saturates
                held = True
                continue
            b = self.beta[j] + dt * self.delta * abs(self.c) * self._norm[j] ** 1.5  # (32)
            if b > self.beta_max:
                b, held = self.beta_max, True
            self.beta[j] = b
        return held

    def record(self) -> tuple[float, ...]:
        return (self.beta[0],)

    def peak_gain(self) -> float:
        return max(self.beta)


LAW = Law("asmc", "ASMC, Theorem 3 (31)-(32)", AsmcGains,
          lambda gains, model, period_s: ASMC(model.k_even, gains), (BETA,))
