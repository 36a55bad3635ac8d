"""Nominal tank model (74): x_i' = k_odd_i sqrt(x_i) + k_even_i u_i, per tank.

(67) prints tank 2 as k3 sqrt(x1) + k4 u1; (74) has the correct k3 sqrt(x2) + k4 u2, used here.
Levels are clamped at 0 under the root: an empty tank cannot go negative (docs/paper.md, "The plant").

Each equation is one per-channel function, drift() and rk4(): the control tick
(rigd.control.law) calls them as C when compiled (model.pxd declares them cpdef, law.pxd
cimports them), the tests call the same functions from Python, and TankModel's list forms are
built from them.
"""

from __future__ import annotations

import cython
from cython.cimports.libc.math import sqrt  # math's in Python, C's when compiled (accel.py)


def drift(ko: float, x: float) -> float:
    """F_i(x) = k_odd_i sqrt(x_i) of (74), the level clamped at 0 under the root."""
    return ko * sqrt(x if x > 0.0 else 0.0)


def rk4(ko: float, ke: float, x: float, u: float, dt: float) -> float:
    """One RK4 step of (74) for one tank, with u held over dt (the applied, saturated voltage);
    the new level clamped at 0."""
    b: float; k1: float; k2: float; k3: float; k4: float; xn: float  # C doubles when compiled
    b = ke * u
    k1 = drift(ko, x) + b
    k2 = drift(ko, x + 0.5 * dt * k1) + b
    k3 = drift(ko, x + 0.5 * dt * k2) + b
    k4 = drift(ko, x + dt * k3) + b
    xn = x + dt * (k1 + 2.0 * (k2 + k3) + k4) / 6.0
    return xn if xn > 0.0 else 0.0


@cython.dataclasses.dataclass(frozen=True)
@cython.cclass  # compiled (rigd/accel.py): an extension type the law reads as C (model.pxd)
class TankModel:
    """k_odd = (k1, k3), k_even = (k2, k4): F(x) = k_odd sqrt(x), G = diag(k_even)  (74)."""

    k_odd: tuple[float, ...]
    k_even: tuple[float, ...]

    @property
    def n(self) -> int:
        return len(self.k_odd)

    def F(self, x: list[float]) -> list[float]:
        """Drift F(x) of (74), per tank (drift())."""
        return [drift(k, xi) for k, xi in zip(self.k_odd, x)]

    def step(self, x: list[float], u: list[float], dt: float) -> list[float]:
        """One RK4 step of (74) per tank (rk4()) with u held over dt."""
        return [rk4(ko, ke, xi, ui, dt) for ko, ke, xi, ui in zip(self.k_odd, self.k_even, x, u)]
