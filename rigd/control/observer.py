"""Disturbance observers of Section 4.

Output DO (3)-(4): **Decision** (docs/paper.md, "Disturbance observers"): implemented as the observer the proof (5)-(11)
describes, dhat' = alpha (d - dhat) with d = y - x, discretised exactly (ZOH). Taken literally,
(3)-(4) would estimate d' instead, contradicting (11), (A8), (C9) and Table 1.

State DO (13)-(14): p' = -alpha p - alpha^2 x - alpha (F(x) + G(x) u), dhat_x = p + alpha x,
implemented as printed (it gives dhat_x' = alpha (d_x - dhat_x) exactly).

The output DO's equations are per-channel functions, zoh_gain(), zoh_step() and dhat_rate(): the
control tick (rigd.control.law) calls them as C when compiled (observer.pxd declares them
cpdef, law.pxd cimports them), the tests call the same functions, and OutputDO's list forms are
built from them.
"""

from __future__ import annotations

from dataclasses import dataclass

import cython
from cython.cimports.libc.math import exp  # math's in Python, C's when compiled (accel.py)


def zoh_gain(alpha: float, dt: float) -> float:
    """1 - exp(-alpha dt): the exact ZOH gain over dt of the output DO (3)-(4) as decided
    (proof (11)), and of the state DO (13)."""
    return 1.0 - exp(-alpha * dt)


def zoh_step(g: float, y: float, x: float, dhat: float) -> float:
    """The output DO (3)-(4) as decided, dhat' = alpha (d - dhat) with d = y - x (proof (11)),
    one channel's exact ZOH update over a step of gain g (zoh_gain): dhat + g (y - x - dhat)."""
    return dhat + g * (y - x - dhat)


def dhat_rate(alpha: float, y: float, x: float, dhat: float) -> float:
    """dhat_dot = alpha (y - x - dhat) of one channel, the output DO's (3)-(4) as decided (proof
    (11)): the derivative the controllers use."""
    return alpha * (y - x - dhat)


@cython.dataclasses.dataclass
@cython.cclass  # compiled (rigd/accel.py): an extension type the law reads as C (observer.pxd)
class OutputDO:
    """First-order filter of y - x with bandwidth alpha [1/s] (decision on (3)-(4), proof (11))."""

    alpha: cython.double
    _dt: cython.double = cython.dataclasses.field(default=-1.0, init=False, repr=False)
    _gain: cython.double = cython.dataclasses.field(default=0.0, init=False, repr=False)

    def rate(self, y: list[float], x: list[float], dhat: list[float]) -> list[float]:
        """dhat_dot per channel (dhat_rate())."""
        a = self.alpha
        return [dhat_rate(a, yi, xi, di) for yi, xi, di in zip(y, x, dhat)]

    def gain(self, dt: float) -> float:
        """zoh_gain() over dt, cached (dt rarely changes): a C call from the law when compiled."""
        if dt != self._dt:
            self._dt, self._gain = dt, zoh_gain(self.alpha, dt)
        return self._gain

    def step(self, y: list[float], x: list[float], dhat: list[float], dt: float) -> list[float]:
        """Exact ZOH update per channel (zoh_step()) over dt."""
        g = self.gain(dt)
        return [zoh_step(g, yi, xi, di) for yi, xi, di in zip(y, x, dhat)]


@dataclass(slots=True)
class StateDO:
    """State-disturbance observer (13)-(14) for x' = F(x) + G u + d_x; one channel per entry."""

    alpha: float

    def estimate(self, p: list[float], x: list[float]) -> list[float]:
        """dhat_x = p + alpha x  (14)."""
        return [pi + self.alpha * xi for pi, xi in zip(p, x)]

    def p_rate(self, p: list[float], x: list[float], f_plus_gu: list[float]) -> list[float]:
        """p' = -alpha p - alpha^2 x - alpha (F(x) + G(x) u)  (13)."""
        a = self.alpha
        return [-a * pi - a * a * xi - a * fi for pi, xi, fi in zip(p, x, f_plus_gu)]

    def step(self, p: list[float], x: list[float], f_plus_gu: list[float], dt: float) -> list[float]:
        """Exact ZOH step of the linear p-dynamics (13) with x and F + G u held over dt."""
        a = self.alpha
        g = zoh_gain(a, dt)  # the same exact ZOH gain as the output DO's
        # fixed point of (13) for frozen inputs: p* = -alpha x - (F + G u)
        return [pi + g * (-a * xi - fi - pi) for pi, xi, fi in zip(p, x, f_plus_gu)]
