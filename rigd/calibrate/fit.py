"""The two-point fit of one channel, eng = gain * raw + offset, and the `[[driver.levels]]` /
`[[driver.pumps]]` tables it gives. Pure: no driver, no clock, no terminal."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence
from ..errors import RigdError

MIN_GAIN = 1e-9  # drivers.calibration.Channel's bound on |gain|


class FitError(RigdError, ValueError):
    """Two points that give no usable line; the message says which channel and why."""


@dataclass(frozen=True)
class Point:
    """One calibration point: the raw value (the mean of its samples) and the engineering value
    the operator read (cm on the ruler, V on the voltmeter)."""

    raw: float
    eng: float
    spread: float = 0.0  # the samples' standard deviation, raw units (0 for a command)


def line(name: str, a: Point, b: Point, min_span: float) -> tuple[float, float]:
    """(gain, offset) of the line through a and b; FitError when the two engineering values are
    less than min_span apart (a tank filled to the same mark twice), the raw values are equal
    (a sensor not wired, a channel not written) or the gain is outside the channel's bounds."""
    for p in (a, b):
        if not (math.isfinite(p.raw) and math.isfinite(p.eng)):
            raise FitError(f"{name}: a point is not a finite number (raw {p.raw}, {p.eng})")
    if abs(b.eng - a.eng) < min_span:
        raise FitError(f"{name}: the two points are {abs(b.eng - a.eng):.3g} apart, less than "
                       f"{min_span:g}: take them further apart")
    if b.raw == a.raw:
        raise FitError(f"{name}: both points read raw {a.raw:g}: the channel does not change "
                       f"(wiring, or the wrong channel)")
    gain = (b.eng - a.eng) / (b.raw - a.raw)
    if not MIN_GAIN <= abs(gain) <= 1e9:
        raise FitError(f"{name}: the fitted gain {gain:.3g} is outside [1e-9, 1e9] per raw unit")
    return gain, a.eng - gain * a.raw


def noise(samples: Sequence[float]) -> tuple[float, float]:
    """(mean, standard deviation) of a point's raw samples."""
    n = len(samples)
    mean = math.fsum(samples) / n
    return mean, math.sqrt(math.fsum((s - mean) ** 2 for s in samples) / n)


def channel_table(given: dict[str, Any], gain: float, offset: float) -> dict[str, Any]:
    """A channel's table as the config gave it, with the fitted gain and offset."""
    return {**given, "gain": gain, "offset": offset}


def tables(levels: Sequence[dict[str, Any]], pumps: Sequence[dict[str, Any]]) -> str:
    """The `[[driver.levels]]` and `[[driver.pumps]]` tables, as TOML."""
    import tomli_w

    return tomli_w.dumps({"driver": {"levels": list(levels), "pumps": list(pumps)}})
