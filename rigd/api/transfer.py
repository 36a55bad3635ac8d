"""The bumpless parts of live operation, outside the laws (docs/controllers.md: the sliding-mode
laws cannot start bumplessly; docs/operation.md states the bounds).

Blend: a law taking over gets the offset r0 = (u applied last tick) - (its own first u) added
to its output, fading linearly to 0 over blend_s. At the switch tick the command is the last
applied one exactly; on each tick of the fade the offset changes by |r0| dt / blend_s
<= (u_max - u_min) dt / blend_s: that is all the switch adds to the new law's own step.

Ramp: a reference moving from its value at the change towards the new signal at most rate_cm_s,
its derivative the ramp's slope (bounded by the rate), until it meets the signal; from then on
the signal's own value and derivative. yr_dot is never a difference quotient of a jump, so a
change of reference never spikes it: without a rate yr steps and yr_dot is the new signal's.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

from rigd.control.signals import Constant, Signal


class Blend:
    """A Controller that is `inner` plus the fading offset (module docstring)."""

    def __init__(self, inner, blend_s: float) -> None:
        self.inner, self.blend_s = inner, blend_s
        self.kind = inner.kind
        self.r0: list[float] | None = None  # set at the first update
        self._u0: list[float] = []
        self._r: list[float] = []

    @property
    def sigma(self) -> list[float]:
        return self.inner.sigma

    @property
    def gains(self):
        return self.inner.gains

    def start(self, e, F, dhat_dot, yr_dot, u) -> None:
        self.inner.start(e, F, dhat_dot, yr_dot, u)
        self._u0 = list(u)
        self._r = [0.0] * len(u)

    def update(self, e, F, dhat_dot, yr_dot, t_c: float) -> list[float]:
        v = self.inner.update(e, F, dhat_dot, yr_dot, t_c)
        if self.r0 is None:
            self.r0 = [a - b for a, b in zip(self._u0, v)]
        w = 1.0 - t_c / self.blend_s
        w = w if w > 0.0 else 0.0
        self._r = r = [w * x for x in self.r0]
        return [a + b for a, b in zip(v, r)]

    def adapt(self, dt: float, u, saturated) -> bool:
        """The inner law sees its own share of what was applied: the offset is not its doing
        (PI's back-calculation would otherwise absorb it)."""
        return self.inner.adapt(dt, [a - b for a, b in zip(u, self._r)], saturated)

    def record(self) -> tuple[float, ...]:
        return self.inner.record()

    def state(self) -> dict[str, list[float]]:
        return self.inner.state()

    def restore(self, state: Mapping[str, Sequence[float]]) -> None:
        self.inner.restore(state)

    def reset(self) -> None:
        self.inner.reset()

    def set_gains(self, gains) -> None:
        self.inner.set_gains(gains)

    def peak_gain(self) -> float:
        return self.inner.peak_gain()


class Shifted:
    """signal(t - t0): a signal whose time starts when it takes effect."""

    def __init__(self, signal: Signal, t0: float) -> None:
        self.signal, self.t0 = signal, t0

    def __call__(self, t: float) -> tuple[float, float]:
        return self.signal(t - self.t0)


def shifted(signal: Signal, t0: float) -> Signal:
    """`signal` on a time starting at t0 (a constant needs no shift)."""
    return signal if isinstance(signal, Constant) or t0 == 0.0 else Shifted(signal, t0)


class Ramp:
    """From y0 towards `target` at most `rate` per second (module docstring); `done` once met,
    from when it is the target's value and derivative."""

    def __init__(self, target: Signal, y0: float, rate: float, t0: float) -> None:
        self.target, self.y, self.rate, self.t = target, y0, rate, t0
        self.done = False

    def __call__(self, t: float) -> tuple[float, float]:
        v, d = self.target(t)
        if self.done:
            return v, d
        step = self.rate * (t - self.t)
        self.t = t
        gap = v - self.y
        if abs(gap) <= step:
            self.done = True
            self.y = v
            return v, d
        self.y += math.copysign(step, gap)
        return self.y, math.copysign(self.rate, gap)


class ManualPumps:
    """The operator's pump voltages, in the law's open-loop slot: update() as the open_loop
    law's, of the time since the command."""

    def __init__(self, signals: list[Signal]) -> None:
        self.signals = signals

    def update(self, e, F, dhat_dot, yr_dot, t: float) -> list[float]:
        return [s(t)[0] for s in self.signals]
