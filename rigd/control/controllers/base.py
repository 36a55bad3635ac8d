"""What every sliding-mode law of the paper shares.

All five laws have the form u = -(CG)^-1 [C F + C dhat_dot - C yr_dot + extra], C = c I and
G = diag(g): per channel u_i = -(F_i + dhat_dot_i - yr_dot_i) / g_i - extra_i / (c g_i).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Protocol

from ..model import TankModel
from ..params import Params

NAN = math.nan


def sign(v: float) -> float:
    """sign with sign(0) = 0, as the proofs assume."""
    return (v > 0.0) - (v < 0.0)


class Controller(Protocol):
    """Pure numerics: state in the object, inputs per call, no clock and no I/O."""

    kind: str
    sigma: list[float]

    def start(self, e: list[float], dhat_dot: list[float]) -> None:
        """Called on the first closed-loop tick (DOB-SMC [36] takes s(0) there)."""

    def update(self, e: list[float], F: list[float], dhat_dot: list[float],
               yr_dot: list[float], t_c: float) -> list[float]:
        """u_raw for tracking error e = y - yr (25); t_c = time since the control start."""
        ...

    def adapt(self, dt: float, saturated: list[bool]) -> bool:
        """Advance adaptive gains over dt; return True when adaptation was frozen or clamped."""
        ...

    def gains(self) -> tuple[float, float]:
        """(beta, kappa) of tank 1's group for the log; NaN where the law has none."""
        ...

    def peak_gains(self) -> tuple[float, float]:
        """The largest beta and kappa over all gain groups (per_tank: every tank's), for the
        safety supervisor's gain bound; NaN where the law has none."""
        ...


@dataclass(frozen=True)
class Law:
    """A control law as the registry (controllers/__init__.py) knows it: its kind, its gains
    model (a Params subclass whose defaults are Table 2's), and how to build it. `make(gains,
    model, period_s)` gets the validated gains, the nominal model (74) and the loop period."""

    kind: str
    title: str
    params: type[Params]
    make: Callable[[Any, TankModel, float], Controller]


def equivalent(g: tuple[float, ...], F: list[float], dhat_dot: list[float],
               yr_dot: list[float]) -> list[float]:
    """-(CG)^-1 (C F + C dhat_dot - C yr_dot) = -(F + dhat_dot - yr_dot) / g, per channel."""
    return [-(f + dd - yd) / gi for gi, f, dd, yd in zip(g, F, dhat_dot, yr_dot)]


class NoAdaptation:
    """Mixin for the fixed-gain laws (Appendices A-C)."""

    def start(self, e: list[float], dhat_dot: list[float]) -> None:
        return None

    def adapt(self, dt: float, saturated: list[bool]) -> bool:
        return False

    def gains(self) -> tuple[float, float]:
        return NAN, NAN

    def peak_gains(self) -> tuple[float, float]:
        return NAN, NAN


def groups_for(n: int, per_tank: bool) -> list[list[int]]:
    """Channels that share one set of adaptive gains: all of them as printed (equations.md),
    or one group per tank when configured."""
    return [[i] for i in range(n)] if per_tank else [list(range(n))]
