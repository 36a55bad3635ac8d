"""Parameter estimation for the tank model: the Section 6.1 estimator (68)-(70) and a
least-squares cross-check. Used on logged or live data to find k1..k4 for the model (74)."""

from __future__ import annotations

from dataclasses import dataclass, field
from math import sqrt

import numpy as np


@dataclass(slots=True)
class ParamEstimator:
    """Per tank: xhat' = a (xhat - x) + phi khat, khat' = -phi^T p (xhat - x) (70),
    phi = [sqrt(x), u] (69), a < 0, p > 0. Forward Euler over the sample interval."""

    a: float = -2.0
    p: float = 0.05
    k: list[float] = field(default_factory=lambda: [0.0, 0.0])
    xhat: float | None = None

    def step(self, x: float, u: float, dt: float) -> list[float]:
        if self.xhat is None:
            self.xhat = x
        r = sqrt(x if x > 0.0 else 0.0)
        err = self.xhat - x
        k0, k1 = self.k
        self.xhat += dt * (self.a * err + r * k0 + u * k1)  # (70), first row
        self.k = [k0 - dt * self.p * r * err, k1 - dt * self.p * u * err]  # (70), second row
        return self.k

    def run(self, x: np.ndarray, u: np.ndarray, dt: float) -> list[float]:
        for xi, ui in zip(x.tolist(), u.tolist()):
            self.step(xi, ui, dt)
        return self.k


def least_squares(x: np.ndarray, u: np.ndarray, dt: float) -> tuple[list[float], float]:
    """Fit x' = k_odd sqrt(x) + k_even u (66) by least squares, u held over each interval (ZOH):
    forward differences against the interval's midpoint level and its u.
    Returns ([k_odd, k_even], R^2 of the fitted derivative)."""
    xdot = np.diff(x) / dt
    A = np.column_stack([np.sqrt(np.clip(0.5 * (x[1:] + x[:-1]), 0.0, None)), u[:-1]])
    k, *_ = np.linalg.lstsq(A, xdot, rcond=None)
    resid = xdot - A @ k
    ss = float(np.sum((xdot - xdot.mean()) ** 2))
    r2 = 1.0 - float(resid @ resid) / ss if ss > 0 else float("nan")
    return [float(k[0]), float(k[1])], r2
