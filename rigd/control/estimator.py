"""Parameter estimation for the tank model: the Section 6.1 estimator (68)-(70) and a
least-squares cross-check. Used on logged data (`rigd identify`) to find k1..k4 for the model
(74). Compiled with the tick (rigd/accel.py): a pass over a long log is a C loop, with the same
arithmetic in the same order as the source, so the same bits."""

from __future__ import annotations

import cython
import numpy as np
from cython.cimports.libc.math import sqrt  # math's in Python, C's when compiled (accel.py)


def euler_pass(k: list[float], xs: list[float], us: list[float], dt: float, a: float = -2.0,
               p: float = 0.05, bound: float = float("inf")) -> tuple[list[float], float]:
    """One pass of (70) over one tank's samples by forward Euler, xhat starting on the first
    level: xhat' = a (xhat - x) + phi khat, khat' = -phi^T p (xhat - x), phi = [sqrt(x), u]
    (69), a < 0, p > 0. Returns the new khat and the sum of (xhat - x)^2 after each step;
    ArithmeticError when |xhat - x| reaches `bound` (or is NaN): the pass ran away."""
    k0: float = k[0]
    k1: float = k[1]
    i: cython.Py_ssize_t
    n: cython.Py_ssize_t = len(xs)
    xhat: float = xs[0] if n else 0.0
    sq: float = 0.0
    for i in range(n):
        x: float = xs[i]
        u: float = us[i]
        r: float = sqrt(x if x > 0.0 else 0.0)
        err: float = xhat - x
        xhat += dt * (a * err + r * k0 + u * k1)  # (70), first row
        k0, k1 = k0 - dt * p * r * err, k1 - dt * p * u * err  # (70), second row
        err = xhat - x
        if not -bound < err < bound:  # also catches NaN
            raise ArithmeticError("estimator ran away")
        sq += err * err
    return [k0, k1], sq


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
