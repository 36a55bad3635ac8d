"""The simulated rig as a first-class driver: real dynamics, not a command mirror.

read(t) integrates the plant up to rig time t with the last command held, then senses.
Faults scheduled in config ([[driver.faults]]) or added by tests (`driver.faults.add(spec)`)
sit between the plant and the loop (faults.py).
"""

from __future__ import annotations

from typing import Sequence

import cython

from ..base import CompiledDriver, Reading
from .config import SimDriverConfig
from .faults import FaultInjector
from .plant import Plant


@cython.cfunc
def _sample(t: float, levels: list) -> Reading:
    """Reading(t, levels): status ok, nothing stale. Compiled, its fields are set as C on a bare
    instance, without the dataclass constructor's argument parsing (a few hundred instructions
    a tick)."""
    r: Reading = Reading.__new__(Reading)
    r.t, r.levels, r.status, r.stale = t, levels, "ok", ()
    return r


@cython.cclass  # compiled (rigd/accel.py): an extension type, its plant and faults C calls
class SimDriver(CompiledDriver):
    """A Driver (CompiledDriver registers as one: an extension type cannot derive from an ABC),
    the contract third-party drivers keep by subclassing Driver; the loop calls its read and
    write as C."""

    # its fields, the same in pure Python and compiled (driver.pxd types them)
    __slots__ = ("config", "plant", "faults", "commanded", "_zero")

    kind = "sim"
    config_model = SimDriverConfig

    def __init__(self, config: SimDriverConfig, n_tanks: int) -> None:
        self.config = config
        self.plant = Plant(config.plant_params(n_tanks))
        self._zero = [0.0] * n_tanks
        self.faults = FaultInjector(config.faults, n_tanks, config.seed,
                                    (config.pump.u_min, config.pump.u_max))
        self.commanded = self._zero  # what the loop last asked of the pumps

    def open(self) -> None:
        self.plant.reset()

    def read(self, t: float) -> Reading:
        plant: Plant = self.plant
        faults: FaultInjector = self.faults
        if faults.armed:
            faults.before_read(t, plant)
        plant.advance_to(t)
        if faults.sensing:
            return faults.sense(t, plant.measure(t))
        return _sample(t, plant.measure(t))

    def write(self, t: float, u: Sequence[float]) -> None:
        faults: FaultInjector = self.faults
        self.commanded = u
        self.plant.command(faults.actuate(t, u) if faults.armed else u)

    def safe_state(self) -> None:
        self.commanded = self._zero
        self.plant.command(self._zero)

    def sample_clock(self, period_s: float):
        """loop.clock = "device": the emulated DAQ's sample clock paces the loop (its wait
        never times out: the simulated oscillator does not stop)."""
        from .sample_clock import SampleClock

        return SampleClock(period_s).wait

