"""rigd_pff: proportional control with the nominal model's holding voltage fed forward, the
worked example of a control law (docs/contributing.md, "Writing a controller").

u_i = -F_i(xhat) / k_even_i - kp e_i: the voltage that holds the model's level (74), plus a
push towards the reference. No adaptive state; one record field per tank, u_ff."""

import math

from pydantic import Field

from rigd.control.controllers.base import Law, LawField, NoAdaptation
from rigd.control.params import Params


class PffGains(Params):
    """[controller.pff]: the law's gains, validated like every section of the config."""

    kp: float = Field(2.0, gt=0.0, description="proportional gain [V/cm]")


class Pff(NoAdaptation):  # NoAdaptation: no state to keep, restore or reset; nothing adapts
    kind = "pff"

    def __init__(self, g: tuple[float, ...], gains: PffGains) -> None:
        self.g = g
        self.sigma = [math.nan] * len(g)  # no sliding variable
        self.ff = [0.0] * len(g)
        self.set_gains(gains)

    def set_gains(self, gains: PffGains) -> None:
        self.gains, self.kp = gains, gains.kp

    def update(self, e, F, dhat_dot, yr_dot, t_c):
        self.ff = [-f / gi for f, gi in zip(F, self.g)]  # holds xhat: F + g u = 0 in (74)
        return [ff - self.kp * ei for ff, ei in zip(self.ff, e)]

    def record(self):
        return tuple(self.ff)  # in the order of LAW's record fields: u_ff1, u_ff2


LAW = Law("pff", "P + the nominal model's holding voltage", PffGains,
          lambda gains, model, period_s: Pff(model.k_even, gains),
          (LawField("u_ff", "V", "pff: the model's holding voltage", per_tank=True),))
