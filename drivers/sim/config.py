"""Config of the simulated rig ([driver] with kind = "sim"); defaults are the paper's rig."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import Field, model_validator

from rigd.control.bounds import CHANNELS, ITEMS, LEVEL_CM, MODEL_K, VOLTS, YEAR_S
from rigd.control.params import Params, empty_list, ordered
from rigd.control.signal_spec import SignalSpec

from .fault_config import FaultSpec


class SimTank(Params):
    k_odd: float = Field(-0.1795, ge=-MODEL_K, lt=0.0, description="outflow coefficient k1/k3 "
                         "of (64)-(65) [cm^0.5/s]")
    k_even: float = Field(0.1944, gt=0.0, le=MODEL_K, description="pump gain k2/k4 [cm/s per V]")
    h0: float = Field(0.0, ge=0.0, le=LEVEL_CM, description="initial level [cm]")
    disturbance: SignalSpec | None = Field(None, description="output disturbance added to y (79)")
    noise_std: float = Field(0.0, ge=0.0, le=LEVEL_CM, description="sensor noise std [cm]")
    quant: float = Field(0.0, ge=0.0, le=LEVEL_CM, description="sensor quantisation step [cm], "
                         "0 = none")
    offset: float = Field(0.0, ge=-LEVEL_CM, le=LEVEL_CM, description="sensor offset [cm]")


_PATH = Annotated[float, Field(ge=-MODEL_K, le=MODEL_K)]


class SimCoupling(Params):
    """The coupling valve: a physical orifice by default, its coefficient calibrated against the
    paper's paths (orifice.py, docs/coupling.md); or those paths (75)-(76) as printed, taken as
    output disturbances (73) (config/sim-paths.toml); or none."""

    mode: Literal["paths", "orifice", "off"] = "orifice"
    open_at_s: float = Field(179.0, ge=0.0, le=YEAR_S, description="coupling valve opening "
                             "time [s]")
    path_a: tuple[_PATH, _PATH] = Field((-0.0255, -0.0202), strict=False)
    path_b: tuple[_PATH, _PATH] = Field((0.0462, 0.0499), strict=False)
    orifice_k: float = Field(0.1269, ge=0.0, le=MODEL_K, description="orifice flow coefficient "
                             "[cm^0.5/s] (orifice.py: the paths' best fit, bounded so tank 2 "
                             "stays holdable at 5 cm)")


class SimPump(Params):
    u_min: float = Field(0.0, ge=-VOLTS, le=VOLTS)
    u_max: float = Field(12.0, ge=-VOLTS, le=VOLTS)
    deadband: float = Field(0.0, ge=0.0, le=VOLTS, description="|u| below this gives no flow "
                            "[V]")
    lag_s: float = Field(0.0, ge=0.0, le=3600.0, description="first-order pump lag time "
                         "constant, 0 = none; at most an hour")

    @model_validator(mode="after")
    def _order(self) -> "SimPump":
        ordered(self, "u_min", "u_max")
        return self


class SimDriverConfig(Params):
    hardware: ClassVar[bool] = False  # may run without the safety supervisor (rigd.config)

    kind: Literal["sim"] = "sim"
    seed: int = Field(0, ge=0, le=2**64 - 1)
    tanks: list[SimTank] = Field(default_factory=lambda: [SimTank(), SimTank()],
                                 min_length=1, max_length=CHANNELS)
    coupling: SimCoupling = SimCoupling()
    pump: SimPump = SimPump()
    h_max: float = Field(30.0, gt=0.0, le=LEVEL_CM, description="tank height: level spills "
                         "over above it [cm]")
    max_step_s: float = Field(0.01, ge=1e-5, le=1.0, description="largest RK4 sub-step [s], "
                              "10 us (ten thousand sub-steps in a tick of 0.1 s, already far "
                              "past the tanks' dynamics) to 1 s")
    faults: list[FaultSpec] = Field(default_factory=empty_list, max_length=ITEMS,
                                    description="injected faults ([[driver.faults]], "
                                    "faults.py)")

    def check_tanks(self, n: int) -> None:
        """Config validation (rigd.config): a tank entry per tank, and every fault names a
        channel the rig has."""
        if len(self.tanks) < n:
            raise ValueError(f"driver.tanks lists {len(self.tanks)} tank(s), rig.tanks is {n}")
        for i, f in enumerate(self.faults):
            if f.channel >= n:
                raise ValueError(f"driver.faults[{i}] targets {f.target}, but rig.tanks is {n}")

    def plant_params(self, n: int):
        """PlantParams for the first n tanks."""
        from .plant import PlantParams

        tanks = self.tanks[:n]
        if len(tanks) < n:
            raise ValueError(f"driver.tanks lists {len(self.tanks)} tank(s), the rig uses {n}")
        return PlantParams(
            k_odd=tuple(t.k_odd for t in tanks), k_even=tuple(t.k_even for t in tanks),
            h0=tuple(t.h0 for t in tanks), h_max=self.h_max,
            coupling=self.coupling.mode if n == 2 else "off",
            coupling_open_s=self.coupling.open_at_s,
            path_a=self.coupling.path_a, path_b=self.coupling.path_b,
            orifice_k=self.coupling.orifice_k, u_min=self.pump.u_min, u_max=self.pump.u_max,
            deadband=self.pump.deadband, lag_s=self.pump.lag_s,
            noise_std=max(t.noise_std for t in tanks), quant=max(t.quant for t in tanks),
            offset=tuple(t.offset for t in tanks),
            disturbance=tuple(t.disturbance.build() if t.disturbance else None for t in tanks),
            max_step_s=self.max_step_s, seed=self.seed)
