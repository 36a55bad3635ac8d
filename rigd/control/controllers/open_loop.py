"""Open loop: the pump voltages follow signals of time (step, staircase, PRBS, chirp, ...), so a
step test or an identification run is one config, and the start-up phase before the loop
closes ([open_loop]) is this law too."""

from __future__ import annotations

import math
from typing import Annotated, Sequence

import cython
from pydantic import Field

from ..bounds import VOLTS
from ..params import At, Params
from ..signal_spec import SignalSpec, build
from ..signals import value_at
from .base import NoAdaptation, Law

NAN = math.nan

# a bare number is a constant voltage
PumpSignal = Annotated[float, Field(ge=-VOLTS, le=VOLTS)] | SignalSpec


class OpenLoopGains(Params):
    """[controller.open_loop]: one pump-voltage signal per tank [V], of the time since the law
    started (rig time when it runs from t = 0)."""

    u: list[PumpSignal] = Field(default_factory=lambda: [0.0, 0.0], min_length=1,
                                max_length=2, description="pump voltages [V], one signal or "
                                "number per tank; pumps off by default")


def check_tanks(gains: OpenLoopGains, n: int) -> None:
    """A signal per tank (config validation, and every gains update)."""
    if len(gains.u) < n:
        raise At("u", f"needs {n} signal(s) (rig.tanks), has {len(gains.u)}")


@cython.cclass  # compiled (rigd/accel.py): an extension type, its fields C (open_loop.pxd)
class OpenLoop(NoAdaptation):
    """u_i = signal_i(t_c): no feedback, no sliding variable (sigma is NaN), nothing adapted.
    Not bumpless: the signals say what the pumps get from the first tick on. u is a buffer of
    n values, refilled by every update()."""

    # its fields, the same in pure Python and compiled (open_loop.pxd types them)
    __slots__ = ("n", "sigma", "gains", "signals", "_u")

    kind = "open_loop"

    def __init__(self, n: int, gains: OpenLoopGains) -> None:
        self.n = n
        self.sigma = [NAN] * n
        self._u = [0.0] * n
        self.set_gains(gains)

    def set_gains(self, gains: OpenLoopGains) -> None:
        check_tanks(gains, self.n)
        self.gains = gains
        self.signals = [build(s) for s in gains.u[:self.n]]

    def update_c(self, e: cython.double[::1], F: cython.double[::1],
                 dhat_dot: cython.double[::1], yr_dot: Sequence[float],
                 t_c: float) -> list[float]:
        v: float; d: float  # C doubles when compiled
        i: cython.Py_ssize_t
        signals, u = self.signals, self._u
        for i in range(len(u)):
            v, d = value_at(signals[i], t_c)  # rigd's own signals: a C call
            u[i] = v
        return u


LAW = Law("open_loop", "open loop: pump voltages from signals", OpenLoopGains,
          lambda gains, model, period_s: OpenLoop(model.n, gains), feedback=False,
          check=check_tanks, defaults="open-loop defaults")
