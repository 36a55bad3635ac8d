"""The simulated rig as a first-class driver: real dynamics, not a command mirror.

read(t) integrates the plant up to rig time t with the last command held, then senses.
"""

from __future__ import annotations

from typing import Sequence

from ..base import Driver, Reading
from .config import SimDriverConfig
from .plant import Plant


class SimDriver(Driver):
    kind = "sim"

    def __init__(self, config: SimDriverConfig, n_tanks: int) -> None:
        self.config = config
        self.plant = Plant(config.plant_params(n_tanks))
        self._zero = [0.0] * n_tanks

    def open(self) -> None:
        self.plant.reset()

    def read(self, t: float) -> Reading:
        plant = self.plant
        plant.advance_to(t)
        return Reading(t, plant.measure(t))

    def write(self, t: float, u: Sequence[float]) -> None:
        self.plant.command(u)

    def safe_state(self) -> None:
        self.plant.command(self._zero)
