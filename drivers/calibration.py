"""Per-channel calibration shared by every hardware driver: raw device units <-> cm and V.

eng = gain * raw + offset for both directions. Level channels check their limits (a reading
outside [lo, hi] is a sensor or wiring fault, not a level); pump channels clamp the command to
[lo, hi] before converting, so no driver can put more than the configured voltage on a pump.
Drivers embed `Channel` in their own per-channel config (a Modbus point, a CAN signal), so the
calibration keys read the same in every `[driver]` section.
"""

from __future__ import annotations

import math
from typing import Sequence

from pydantic import Field, model_validator

from rigd.control.bounds import LEVEL_CM
from rigd.control.params import At, Params, ordered

from .base import DriverRangeError


class Channel(Params):
    """One analog channel: eng = gain * raw + offset, valid in [lo, hi] engineering units;
    lo or hi left out (None) is no limit on that side."""

    gain: float = Field(1.0, ge=-1e9, le=1e9, description="engineering units (cm or V) per raw "
                        "unit, non-zero, |gain| in [1e-9, 1e9]")
    offset: float = Field(0.0, ge=-1e9, le=1e9, description="engineering value at raw = 0")
    lo: float | None = Field(None, ge=-LEVEL_CM, le=LEVEL_CM, description="lowest valid value "
                             "[cm] / lowest command [V]; none: no limit")
    hi: float | None = Field(None, ge=-LEVEL_CM, le=LEVEL_CM, description="highest valid value "
                             "[cm] / highest command [V]; none: no limit")

    @model_validator(mode="after")
    def _valid(self) -> "Channel":
        if abs(self.gain) < 1e-9:
            raise At("gain", f"must be non-zero, |gain| at least 1e-9, got {self.gain}")
        ordered(self, "lo", "hi")
        return self

    def limits(self) -> tuple[float, float]:
        """(lo, hi) with no limit as -inf / inf, for the compiled calibration."""
        return (-math.inf if self.lo is None else self.lo,
                math.inf if self.hi is None else self.hi)


class Calibration:
    """Compiled calibration of a driver's level inputs and pump outputs (plain floats, fast)."""

    __slots__ = ("_in", "_out")

    def __init__(self, levels: Sequence[Channel], pumps: Sequence[Channel]) -> None:
        self._in = [(c.gain, c.offset, *c.limits()) for c in levels]
        self._out = [(c.gain, c.offset, *c.limits()) for c in pumps]

    def levels(self, raw: Sequence[float]) -> list[float]:
        """Raw inputs -> levels [cm]; raises DriverRangeError for a value outside its limits."""
        out = []
        for i, (r, (g, o, lo, hi)) in enumerate(zip(raw, self._in)):
            v = g * r + o
            if not lo <= v <= hi:  # also catches NaN
                raise DriverRangeError(f"driver.levels[{i}]: {v:.4g} cm (raw {r}) is outside "
                                       f"[{lo:g}, {hi:g}]: sensor or wiring fault")
            out.append(v)
        return out

    def pump_raw(self, u: Sequence[float]) -> list[float]:
        """Pump commands [V] -> raw outputs, each clamped to its channel's [lo, hi] first."""
        out = []
        for v, (g, o, lo, hi) in zip(u, self._out):
            v = lo if v < lo else hi if v > hi else v
            out.append((v - o) / g)
        return out

    # the inverse directions, for device emulators that play the hardware behind a driver
    def level_raw(self, y: Sequence[float]) -> list[float]:
        """Levels [cm] -> raw inputs (what the device's ADC would report)."""
        return [(v - o) / g for v, (g, o, _, _) in zip(y, self._in)]

    def pumps_from_raw(self, raw: Sequence[float]) -> list[float]:
        """Raw outputs -> pump voltages [V] (what the device's DAC would put out)."""
        return [g * r + o for r, (g, o, _, _) in zip(raw, self._out)]


def check_channels(levels: Sequence[Channel], pumps: Sequence[Channel], n: int) -> None:
    """Raise ValueError unless at least n level and n pump channels are mapped."""
    if len(levels) < n or len(pumps) < n:
        raise ValueError(f"driver maps {len(levels)} level and {len(pumps)} pump channel(s), "
                         f"rig.tanks is {n}")
