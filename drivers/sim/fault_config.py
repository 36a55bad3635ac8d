"""Config of the sim's fault injection ([[driver.faults]]): what fails, how, when, how long.

Vocabulary after PX4's failure injection: a sensor or a pump can be off, stuck, garbage, wrong
(bias/scale), slow, delayed or intermittent; a pump can also fail for good; the link can drop;
a tank can leak.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from rigd.control.bounds import LEVEL_CM, YEAR_S
from rigd.control.params import At, Params, ordered

PX4_KINDS = ("off", "stuck", "garbage", "wrong", "slow", "delayed", "intermittent")
KINDS_BY_TARGET = {
    "sensor1": PX4_KINDS, "sensor2": PX4_KINDS,
    "pump1": PX4_KINDS + ("failure",), "pump2": PX4_KINDS + ("failure",),
    "link": ("drop",), "tank1": ("leak",), "tank2": ("leak",),
}


class FaultSpec(Params):
    """One scheduled fault; parameters not used by its kind keep their defaults."""

    target: Literal["sensor1", "sensor2", "pump1", "pump2", "link", "tank1", "tank2"]
    kind: Literal["off", "stuck", "garbage", "wrong", "slow", "delayed", "intermittent",
                  "failure", "drop", "leak"]
    at_s: float = Field(ge=0.0, le=YEAR_S, description="rig time the fault starts [s]")
    for_s: float | None = Field(None, gt=0.0, le=YEAR_S, description="how long [s]; omitted = "
                                "to the end")
    value: float | None = Field(None, ge=-LEVEL_CM, le=LEVEL_CM, description="stuck: the value "
                                "held [cm or V] (default: the value at onset)")
    bias: float = Field(0.0, ge=-LEVEL_CM, le=LEVEL_CM, description="wrong: added after "
                        "scaling [cm or V]")
    scale: float = Field(1.0, ge=-1e3, le=1e3, description="wrong: gain applied to the true "
                         "value")
    low: float | None = Field(None, ge=-LEVEL_CM, le=LEVEL_CM, description="garbage: lowest "
                              "value (sensor -50 cm, pump its u_min)")
    high: float | None = Field(None, ge=-LEVEL_CM, le=LEVEL_CM, description="garbage: highest "
                               "value (sensor 100 cm, pump its u_max)")
    rate_hz: float = Field(2.0, ge=1e-3, le=1e5, description="slow: update rate of the sensor "
                           "or pump, 1 mHz to 100 kHz")
    delay_s: float = Field(0.5, gt=0.0, le=10.0, description="delayed: age of what gets "
                           "through [s]; at most 10 s, as the fault keeps that much history "
                           "(200k samples at 20 kHz)")
    period_s: float = Field(1.0, ge=1e-3, le=YEAR_S, description="intermittent: one up + down "
                            "cycle [s]")
    duty: float = Field(0.5, ge=0.0, lt=1.0, description="intermittent: fraction of the cycle "
                        "that works")
    leak_k: float = Field(0.2, gt=0.0, le=10.0, description="leak: extra Torricelli outflow "
                          "coefficient [cm^0.5/s] (k_odd is -0.1795)")

    @model_validator(mode="after")
    def _fits(self) -> "FaultSpec":
        allowed = KINDS_BY_TARGET[self.target]
        if self.kind not in allowed:
            raise At("kind", f"{self.target} cannot have kind {self.kind!r}; expected one of "
                     f"{', '.join(allowed)}")
        if self.kind == "failure" and self.for_s is not None:
            raise At("for_s", "a pump failure is permanent: omit for_s (use kind = \"off\" for "
                     "a pump that comes back)")
        ordered(self, "low", "high", "garbage range")
        return self

    @property
    def channel(self) -> int:
        """The 0-based tank/pump channel of the target; -1 for the link."""
        return int(self.target[-1]) - 1 if self.target[-1].isdigit() else -1

    @property
    def end_s(self) -> float:
        return self.at_s + self.for_s if self.for_s is not None else float("inf")
