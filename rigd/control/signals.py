"""Time signals: reference profiles and disturbance profiles.

Each signal maps rig time t [s] to (value, derivative). References use the value as yr and the
derivative as yr_dot; the simulated rig uses the same signals as external disturbances (79).
Pure functions of t: no state, so replay and offline simulation see exactly what the daemon saw.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from typing import Protocol, Sequence


class Signal(Protocol):
    def __call__(self, t: float) -> tuple[float, float]:
        """Value and time derivative at rig time t."""
        ...


@dataclass(frozen=True, slots=True)
class Constant:
    value: float

    def __call__(self, t: float) -> tuple[float, float]:
        return self.value, 0.0


@dataclass(frozen=True, slots=True)
class Step:
    before: float
    after: float
    at_s: float

    def __call__(self, t: float) -> tuple[float, float]:
        return (self.after if t >= self.at_s else self.before), 0.0


@dataclass(frozen=True, slots=True)
class Sine:
    """offset + amplitude sin(omega t + phase), t absolute rig time as in (78)-(81)."""

    offset: float
    amplitude: float
    omega: float
    phase: float = 0.0

    def __call__(self, t: float) -> tuple[float, float]:
        a = self.omega * t + self.phase
        return (self.offset + self.amplitude * math.sin(a),
                self.amplitude * self.omega * math.cos(a))


@dataclass(frozen=True, slots=True)
class Square:
    """offset + amplitude square(omega t + phase), MATLAB's square(): +1 on the first half period."""

    offset: float
    amplitude: float
    omega: float
    phase: float = 0.0

    def __call__(self, t: float) -> tuple[float, float]:
        frac = ((self.omega * t + self.phase) / (2.0 * math.pi)) % 1.0
        return self.offset + (self.amplitude if frac < 0.5 else -self.amplitude), 0.0


@dataclass(frozen=True, slots=True)
class Piecewise:
    """Segment i is active for starts[i] <= t < starts[i+1]; before the first start the first
    segment holds. The derivative is the active segment's (a switch is a jump, not an impulse)."""

    starts: tuple[float, ...]
    segments: tuple[Signal, ...]

    def __post_init__(self) -> None:
        if len(self.starts) != len(self.segments) or not self.starts:
            raise ValueError("piecewise: one start per segment, at least one segment")
        if any(b <= a for a, b in zip(self.starts, self.starts[1:])):
            raise ValueError("piecewise: segment starts must increase")

    def __call__(self, t: float) -> tuple[float, float]:
        i = bisect_right(self.starts, t) - 1
        return self.segments[i if i > 0 else 0](t)


def paper_preset(name: str) -> Signal:
    """The paper's named profiles. Times and values as printed; see equations.md, Scenarios."""
    if name == "eq78":  # simulation reference (78): literal reading steps at 87.33 s
        return Piecewise((0.0, 87.33), (Constant(10.0), Sine(10.0, 3.0, 0.15)))
    if name == "eq79":  # simulation output disturbance (79)
        return Piecewise((0.0, 50.0, 100.12),
                         (Constant(0.0), Sine(0.0, 1.5, 0.014), Sine(1.5, 1.5, 0.014)))
    if name == "eq80":  # real-time reference, tank 1 (80); open loop before 40 s
        return Piecewise((0.0, 179.4, 538.28),
                         (Constant(10.0), Sine(10.0, 5.0, 0.035), Square(10.0, 3.0, 0.03)))
    if name == "eq81":  # real-time reference, tank 2 (81)
        return Constant(5.0)
    raise ValueError(f"unknown paper profile {name!r}: expected eq78, eq79, eq80 or eq81")


PAPER_PRESETS: Sequence[str] = ("eq78", "eq79", "eq80", "eq81")
