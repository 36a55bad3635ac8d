"""Nominal tank model (74): x_i' = k_odd_i sqrt(x_i) + k_even_i u_i, per tank.

(67) prints tank 2 as k3 sqrt(x1) + k4 u1; (74) has the correct k3 sqrt(x2) + k4 u2, used here.
Levels are clamped at 0 under the root: an empty tank cannot go negative (docs/paper.md, "The plant").
"""

from __future__ import annotations

import cython
from cython.cimports.libc.math import sqrt  # math's in Python, C's when compiled (accel.py)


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
        """Drift F(x) of (74)."""
        return [k * sqrt(xi if xi > 0.0 else 0.0) for k, xi in zip(self.k_odd, x)]

    def step(self, x: list[float], u: list[float], dt: float) -> list[float]:
        """One RK4 step of (74) with u held over dt (the applied, saturated voltage)."""
        ko: float; ke: float; xi: float; b: float; xn: float  # C doubles when compiled
        k1: float; k2: float; k3: float; k4: float; x2: float; x3: float; x4: float
        i: cython.Py_ssize_t  # a C index when compiled
        k_odd, k_even, n = self.k_odd, self.k_even, len(x)
        out = [0.0] * n
        for i in range(n):
            ko, ke, xi = k_odd[i], k_even[i], x[i]
            b = ke * u[i]
            k1 = ko * sqrt(xi if xi > 0.0 else 0.0) + b
            x2 = xi + 0.5 * dt * k1
            k2 = ko * sqrt(x2 if x2 > 0.0 else 0.0) + b
            x3 = xi + 0.5 * dt * k2
            k3 = ko * sqrt(x3 if x3 > 0.0 else 0.0) + b
            x4 = xi + dt * k3
            k4 = ko * sqrt(x4 if x4 > 0.0 else 0.0) + b
            xn = xi + dt * (k1 + 2.0 * (k2 + k3) + k4) / 6.0
            out[i] = xn if xn > 0.0 else 0.0
        return out
