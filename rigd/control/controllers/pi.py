"""PI(D) per tank: the lab's own baseline (the rig's MATLAB kit controls each tank with a PI).

u_i = kp_i r_i + I_i + D_i with r = yr - y = -e, I' = (kp/ti) r + (u - v) / tt (anti-windup by
back-calculation: v is the PI's own output, u what the pumps got after saturation and the
supervisor, so the integrator tracks the applied voltage while a pump is clamped or the
supervisor holds 0 V), and an optional filtered derivative D = kp td s / (1 + s td/N) r
(td_s > 0 makes it a PID; on the error, as MATLAB's pid()). Bumpless start: the integrator is
set so that the first u equals the voltage the pumps already had.

Default gains: SIMC (Skogestad 2003, "Simple analytic rules for model reduction and PID
controller tuning", J. Process Control 13:291-309) on the nominal model (74) linearised at the
operating levels x_op: x' = k_odd sqrt(x) + k_even u gives a first-order process with
tau = 2 sqrt(x_op) / |k_odd| and gain K = k_even tau; the sampling's zero-order hold adds an
effective delay theta = Ts / 2 (SIMC's half rule). SIMC's PI for it:
    kp = tau / (K (tau_c + theta)) = 1 / (k_even (tau_c + theta)),
    ti = min(tau, 4 (tau_c + theta)).
Why SIMC and not IMC: the tank is lag-dominant (tau = 35 s at 10 cm, theta = 5 ms), and IMC's
ti = tau would reject the coupling valve's load on tank 2 slowly; SIMC's ti = 4 (tau_c + theta)
is its fix for exactly that case. tau_c, the one knob, is 1 s by default: fast against the
job's references and the valve's load (the tank's 35 s, (80)'s sine at 1/0.035 = 29 s), with
kp = 5.1 V/cm, 0.15 V of u per 0.03 cm step of a 10-bit level sensor over 30 cm. The bumpless
start costs the default job its start transient (a 9 cm error at 40 s met by the integrator
alone); docs/controllers.md gives the trade-off against tau_c.
"""

from __future__ import annotations

import math
from typing import Annotated, Mapping, Sequence

import cython
from pydantic import Field

from ..bounds import CHANNELS, GAIN, GAIN_MIN, WAIT_S, YEAR_S
from ..model import TankModel
from ..params import At, Params
from .base import CompiledLaw, Law, LawField, checked_state

NAN = math.nan
Positive = Annotated[float, Field(ge=GAIN_MIN, le=GAIN)]
Seconds = Annotated[float, Field(ge=GAIN_MIN, le=YEAR_S)]


class PiGains(Params):
    """[controller.pi]: kp and ti_s default to SIMC on the nominal model (module docstring)."""

    tau_c_s: float = Field(1.0, ge=GAIN_MIN, le=WAIT_S, description="SIMC closed-loop time constant "
                           "[s]")
    x_op: list[Positive] = Field(default_factory=lambda: [10.0, 5.0], min_length=1,
                                 max_length=CHANNELS, description="operating levels of the "
                                 "linearisation [cm] (the paper's: tank 1 at 10, tank 2 at 5)")
    kp: list[Positive] | None = Field(None, max_length=CHANNELS, description="proportional "
                                      "gain per tank [V/cm]; none: SIMC")
    ti_s: list[Seconds] | None = Field(None, max_length=CHANNELS, description="integral time "
                                        "per tank [s]; none: SIMC")
    td_s: float = Field(0.0, ge=0.0, le=YEAR_S, description="derivative time [s]; > 0 makes it "
                        "a PID")
    n_filter: float = Field(10.0, ge=GAIN_MIN, le=GAIN, description="derivative filter: time "
                            "constant td_s / n_filter")
    tt_s: float | None = Field(None, ge=GAIN_MIN, le=YEAR_S, description="back-calculation tracking "
                               "time [s]; none: ti (PI), sqrt(ti td) (PID), Astrom & Hagglund's "
                               "choice")


def check_tanks(gains: PiGains, n: int) -> None:
    """A value per tank where one is given (config validation, and every gains update)."""
    for name in ("x_op", "kp", "ti_s"):
        vals = getattr(gains, name)
        if vals is not None and len(vals) < n:
            raise At(name, f"needs {n} value(s) (rig.tanks), has {len(vals)}")


def simc(model: TankModel, x_op: Sequence[float], tau_c: float,
         theta: float) -> tuple[list[float], list[float]]:
    """SIMC PI gains per tank (kp [V/cm], ti [s]) for (74) linearised at x_op (docstring)."""
    kp, ti = [], []
    for ko, ke, x in zip(model.k_odd, model.k_even, x_op):
        tau = 2.0 * math.sqrt(x) / abs(ko) if ko else math.inf
        kp.append(1.0 / (ke * (tau_c + theta)))
        ti.append(min(tau, 4.0 * (tau_c + theta)))
    return kp, ti


@cython.cclass  # compiled (rigd/accel.py): an extension type, its fields C (pi.pxd)
class PI(CompiledLaw):
    """One PI(D) per tank on r = yr - y (module docstring); no sliding variable (sigma NaN).
    Its output u is a buffer of n values, refilled by every update()."""

    # its fields, the same in pure Python and compiled (pi.pxd types them)
    __slots__ = ("model", "period_s", "sigma", "integral", "kp", "ti", "ki", "kd", "tf",
                 "gains", "_aw", "_r", "_v", "_d", "_dt", "_u")

    kind = "pi"

    def __init__(self, model: TankModel, gains: PiGains, period_s: float) -> None:
        n = model.n
        self.model, self.period_s = model, period_s
        self.sigma = [NAN] * n
        self.integral = [0.0] * n
        self.kp = []
        self._u = [0.0] * n
        self._r = [0.0] * n  # the last r = yr - y
        self._v = [0.0] * n  # the last output, before saturation
        self._d = [0.0] * n  # the filtered derivative
        self._dt = period_s  # the last interval (adapt), for the derivative filter
        self.set_gains(gains)

    def set_gains(self, gains: PiGains) -> None:
        """New gains, bumpless: the integrator absorbs the change of the proportional term."""
        n = self.model.n
        check_tanks(gains, n)
        kp, ti = simc(self.model, gains.x_op, gains.tau_c_s, 0.5 * self.period_s)
        kp = list(gains.kp[:n]) if gains.kp is not None else kp[:n]
        ti = list(gains.ti_s[:n]) if gains.ti_s is not None else ti[:n]
        if self.kp:
            self.integral = [i + (a - b) * r for i, a, b, r in
                             zip(self.integral, self.kp, kp, self._r)]
        td = gains.td_s
        self.gains, self.kp, self.ti = gains, kp, ti
        self.ki = [k / t for k, t in zip(kp, ti)]
        self.kd = [k * td for k in kp]
        self.tf = td / gains.n_filter
        tt = [gains.tt_s or (t if td == 0.0 else math.sqrt(t * td)) for t in ti]
        self._aw = [1.0 / t for t in tt]

    def start(self, e: list[float], F: list[float], dhat_dot: list[float],
              yr_dot: list[float], u: list[float]) -> None:
        """Bumpless: I = u - kp r, so the first output is the applied u."""
        for i in range(len(e)):
            r = -e[i]
            self.integral[i] = u[i] - self.kp[i] * r
            self._r[i], self._d[i], self._v[i] = r, 0.0, u[i]

    def update_c(self, e: cython.double[::1], F: cython.double[::1],
                 dhat_dot: cython.double[::1], yr_dot: Sequence[float],
                 t_c: float) -> list[float]:
        r: float; d: float; kd: float; tf: float; dt: float  # C doubles when compiled
        i: cython.Py_ssize_t  # a C index when compiled (rigd/accel.py)
        tf, dt = self.tf, self._dt
        kp, kds, integral, rp, ds = self.kp, self.kd, self.integral, self._r, self._d
        out, v = self._u, self._v
        for i in range(len(out)):
            r = -e[i]
            kd = kds[i]
            d = 0.0
            if kd != 0.0:  # backward Euler of the filtered derivative
                d = (tf * ds[i] + kd * (r - rp[i])) / (tf + dt)
                ds[i] = d
            rp[i] = r
            out[i] = v[i] = kp[i] * r + integral[i] + d
        return out

    def adapt(self, dt: float, u: Sequence[float], saturated: Sequence[bool]) -> bool:
        """I over the interval just ended (forward Euler), with back-calculation from what the
        pumps got; True while a pump is clamped (the integrator tracks it). A tracking time
        shorter than the interval (dt / tt > 1: Euler would overshoot, and past 2 diverge)
        tracks in one step instead: I then meets the applied u at once, which is where the
        continuous back-calculation tends that fast, so any accepted tt_s (ti_s) runs."""
        a: float  # a C double when compiled
        i: cython.Py_ssize_t  # a C index when compiled
        self._dt = dt
        ki, aw, rp, v, integral = self.ki, self._aw, self._r, self._v, self.integral
        held = False
        for i in range(len(integral)):
            a = aw[i]
            if dt * a <= 1.0:
                integral[i] += dt * (ki[i] * rp[i] + a * (u[i] - v[i]))
            else:
                integral[i] += dt * ki[i] * rp[i] + (u[i] - v[i])
            if saturated[i]:
                held = True
        return held

    def record(self) -> tuple[float, ...]:
        return tuple(self.integral)

    def state(self) -> dict[str, list[float]]:
        return {"integral": list(self.integral)}

    def restore(self, state: Mapping[str, Sequence[float]]) -> None:
        """The integrators (a bumpless start() sets them afresh when the law starts)."""
        self.integral = checked_state(self.kind, self.state(), state, {})["integral"]

    def reset(self) -> None:
        self.integral = [0.0] * len(self.integral)

    def peak_gain(self) -> float:
        return NAN


INTEGRAL = LawField("integral", "V", "PI integrator: its share of u", per_tank=True)

LAW = Law("pi", "PI per tank, SIMC-tuned on the nominal model (74)", PiGains,
          lambda gains, model, period_s: PI(model, gains, period_s), (INTEGRAL,),
          check=check_tanks, defaults="SIMC defaults")
