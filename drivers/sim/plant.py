"""Physics of the simulated 33-230 rig, shared by the sim driver and the device emulators.

Tanks: Torricelli outflow (64)-(65), h_i' = k_odd_i sqrt(h_i) + k_even_i p_i (+ inter-tank flow).
Coupling, one of:
  - "paths": the paper's first-order paths (75)-(76) as output disturbances (73),
    c1' = a12 c1 + b12 p2, c2' = a21 c2 + b21 p1, zero until the valve opens;
  - "orifice": a physical orifice between the tanks, q = k_o sign(h1 - h2) sqrt(|h1 - h2|);
  - "off".
Pumps: command clamped to [u_min, u_max], zero inside the deadband, first-order lag tau.
Sensors: y = h + c + d_ext(t) + offset + N(0, noise_std), quantised to `quant` cm.
Integration: RK4 in sub-steps of at most max_step_s, pump lag and levels in the same stages.
Deterministic for a seed (one random.Random per plant).
"""

from __future__ import annotations

import random
from typing import Callable, Sequence

import cython
from cython.cimports.libc.math import sqrt  # math's in Python, C's when compiled (accel.py)

Signal = Callable[[float], tuple[float, float]]



def _axpy(x: list[float], k: list[float], s: float) -> list[float]:
    """x + s k, elementwise: an RK4 stage state."""
    return [a + s * b for a, b in zip(x, k)]

@cython.cfunc
@cython.inline
def _orifice_deriv(h0: cython.double, h1: cython.double, ko0: cython.double,
                   ko1: cython.double, ke0: cython.double, ke1: cython.double,
                   p0: cython.double, p1: cython.double,
                   ok: cython.double) -> tuple[cython.double, cython.double]:
    """_deriv's dh for two tanks and the orifice: (64)-(65) plus the inter-tank flow
    q = k_o sign(h1 - h2) sqrt(|h1 - h2|), in _deriv's order of operations."""
    dh0: cython.double = ko0 * sqrt(h0 if h0 > 0.0 else 0.0) + ke0 * p0  # (64)-(65)
    dh1: cython.double = ko1 * sqrt(h1 if h1 > 0.0 else 0.0) + ke1 * p1
    dlt: cython.double = h0 - h1
    q: cython.double = ok * (sqrt(dlt) if dlt > 0.0 else -sqrt(-dlt))
    return dh0 - q, dh1 + q


@cython.dataclasses.dataclass(frozen=True)
@cython.cclass  # compiled: an extension type, its numbers C doubles the Plant reads as C (plant.pxd)
class PlantParams:
    k_odd: tuple[float, ...] = (-0.1795, -0.1795)
    k_even: tuple[float, ...] = (0.1944, 0.1944)
    h0: tuple[float, ...] = (0.0, 0.0)
    h_max: cython.double = 30.0
    coupling: str = "orifice"  # "paths" | "orifice" | "off" (config.py's SimCoupling)
    coupling_open_s: cython.double = 0.0
    path_a: tuple[float, float] = (-0.0255, -0.0202)  # (75), (76)
    path_b: tuple[float, float] = (0.0462, 0.0499)
    orifice_k: cython.double = 0.1269
    u_min: cython.double = 0.0
    u_max: cython.double = 12.0
    deadband: cython.double = 0.0
    lag_s: cython.double = 0.0
    noise_std: cython.double = 0.0
    quant: cython.double = 0.0
    offset: tuple[float, ...] = (0.0, 0.0)
    disturbance: tuple[Signal | None, ...] = (None, None)
    max_step_s: cython.double = 0.01
    seed: int = 0
    ideal_sensor: cython.bint = cython.dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        ideal = not (self.noise_std > 0.0 or any(self.offset) or self.quant > 0.0)  # no noise/offset/quant
        if cython.compiled:  # a frozen extension type's field is read-only to Python only
            self.ideal_sensor = ideal
        else:
            object.__setattr__(self, "ideal_sensor", ideal)

    @property
    def n(self) -> int:
        return len(self.k_odd)


@cython.cclass  # compiled (rigd/accel.py): an extension type, its attributes C struct fields
class Plant:
    """The rig's true state. advance_to(t) integrates with the held command; measure(t) senses."""

    # its fields, the same in pure Python and compiled (plant.pxd types them)
    __slots__ = ("params", "t", "h", "c", "p", "cmd", "rng")

    def __init__(self, params: PlantParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        n = self.params.n
        self.t = 0.0
        self.h = [float(v) for v in self.params.h0[:n]]
        self.c = [0.0] * n
        self.p = [0.0] * n
        self.cmd = [0.0] * n
        self.rng = random.Random(self.params.seed)

    def command(self, u: Sequence[float]) -> None:
        """Pump command [V], after the pump's own range and deadband."""
        pr: PlantParams = self.params
        lo, hi, db = pr.u_min, pr.u_max, pr.deadband
        out = []
        for v in u:
            v = float(v)
            v = lo if lo > v else v  # min(max(v, lo), hi), NaN passing through alike
            v = hi if hi < v else v
            out.append(0.0 if abs(v) < db else v)
        self.cmd = out

    def _deriv(self, h, c, p, coupled):
        pr: PlantParams = self.params
        n = len(h)
        lag = pr.lag_s
        dh = [0.0] * n
        for i in range(n):
            hi = h[i]
            dh[i] = pr.k_odd[i] * sqrt(hi if hi > 0.0 else 0.0) + pr.k_even[i] * p[i]  # (64)-(65)
        dc = None
        if coupled and n == 2:
            if pr.coupling == "paths":
                dc = [pr.path_a[0] * c[0] + pr.path_b[0] * p[1],  # (75)
                      pr.path_a[1] * c[1] + pr.path_b[1] * p[0]]  # (76)
            elif pr.coupling == "orifice":
                dlt = h[0] - h[1]
                q = pr.orifice_k * (sqrt(dlt) if dlt > 0.0 else -sqrt(-dlt))
                dh[0] -= q
                dh[1] += q
        dp = [(u - pi) / lag for u, pi in zip(self.cmd, p)] if lag > 0.0 else None
        return dh, dc, dp

    def _rk4(self, dt: float, coupled: bool) -> None:
        pr: PlantParams = self.params
        lag = pr.lag_s > 0.0
        h, c = self.h, self.c
        p = self.p if lag else self.cmd
        paths = coupled and pr.coupling == "paths" and len(h) == 2

        h1, c1, p1 = self._deriv(h, c, p, coupled)
        hs, cs, ps = (_axpy(h, h1, dt / 2), _axpy(c, c1, dt / 2) if paths else c,
                      _axpy(p, p1, dt / 2) if lag else p)
        h2, c2, p2 = self._deriv(hs, cs, ps, coupled)
        hs, cs, ps = (_axpy(h, h2, dt / 2), _axpy(c, c2, dt / 2) if paths else c,
                      _axpy(p, p2, dt / 2) if lag else p)
        h3, c3, p3 = self._deriv(hs, cs, ps, coupled)
        hs, cs, ps = (_axpy(h, h3, dt), _axpy(c, c3, dt) if paths else c,
                      _axpy(p, p3, dt) if lag else p)
        h4, c4, p4 = self._deriv(hs, cs, ps, coupled)
        w = dt / 6.0
        hmax = pr.h_max
        self.h = [min(max(x + w * (a + 2 * (b + cc) + d), 0.0), hmax)  # dry at 0, spills at h_max
                  for x, a, b, cc, d in zip(h, h1, h2, h3, h4)]
        if paths:
            self.c = [x + w * (a + 2 * (b + cc) + d) for x, a, b, cc, d in zip(c, c1, c2, c3, c4)]
        if lag:
            self.p = [x + w * (a + 2 * (b + cc) + d) for x, a, b, cc, d in zip(self.p, p1, p2, p3, p4)]

    def advance_to(self, t: float) -> None:
        """Integrate from self.t to t with the held command, in sub-steps <= max_step_s."""
        dt: float
        span = t - self.t
        if span <= 0.0:
            return
        pr: PlantParams = self.params
        steps = int(span / pr.max_step_s + 0.999999)
        if steps < 1:
            steps = 1
        dt = span / steps
        coupled = pr.coupling != "off" and self.t >= pr.coupling_open_s
        if coupled and pr.coupling == "orifice" and len(self.h) == 2 and not pr.lag_s > 0.0:
            self._orifice_steps(steps, dt)
            self.t = t
            return
        if pr.lag_s > 0.0 or (coupled and len(self.h) == 2):
            for _ in range(steps):
                self._rk4(dt, coupled)
            if not pr.lag_s > 0.0:
                self.p = self.cmd  # no lag: the pumps deliver the command (never mutated)
            self.t = t
            return
        # Uncoupled tanks without pump lag: _rk4 per tank in scalars, the same arithmetic in
        # the same order (so the same bits), without the per-stage lists of the general path.
        x: float; ko: float; ke: float; pi: float; half: float; w: float; hmax: float
        a: float; b: float; c: float; d: float; s: float  # all C doubles when compiled
        i: cython.Py_ssize_t; j: cython.Py_ssize_t; n: cython.Py_ssize_t  # C indices
        half, w, hmax = dt / 2, dt / 6.0, pr.h_max
        h0, k_odd, k_even, cmd = self.h, pr.k_odd, pr.k_even, self.cmd
        n = len(h0)
        out = [0.0] * n
        for i in range(n):
            x, ko, ke, pi = h0[i], k_odd[i], k_even[i], cmd[i]
            for j in range(steps):
                a = ko * sqrt(x if x > 0.0 else 0.0) + ke * pi  # (64)-(65)
                s = x + half * a
                b = ko * sqrt(s if s > 0.0 else 0.0) + ke * pi
                s = x + half * b
                c = ko * sqrt(s if s > 0.0 else 0.0) + ke * pi
                s = x + dt * c
                d = ko * sqrt(s if s > 0.0 else 0.0) + ke * pi
                x = x + w * (a + 2 * (b + c) + d)
                x = 0.0 if 0.0 > x else x  # min(max(x, 0), h_max): dry at 0, spills at h_max
                x = hmax if hmax < x else x
            out[i] = x
        self.h = out
        self.p = self.cmd
        self.t = t

    def _orifice_steps(self, steps: cython.Py_ssize_t, dt: float) -> None:
        """Two tanks joined by the orifice, without pump lag: `steps` RK4 steps of _rk4 in
        scalars, the same arithmetic in the same order (so the same bits: the compiled and pure
        tests hold both paths to the general one), without its per-stage lists. This is the
        default job after the valve opens."""
        x0: float; x1: float; ko0: float; ko1: float; ke0: float; ke1: float; p0: float
        p1: float; ok: float; half: float; w: float; hmax: float; s0: float; s1: float
        a0: float; a1: float; b0: float; b1: float; c0: float; c1: float; d0: float; d1: float
        j: cython.Py_ssize_t  # all C doubles and a C index when compiled
        pr: PlantParams = self.params
        half, w, hmax, ok = dt / 2, dt / 6.0, pr.h_max, pr.orifice_k
        ko0, ko1, ke0, ke1 = pr.k_odd[0], pr.k_odd[1], pr.k_even[0], pr.k_even[1]
        x0, x1 = self.h[0], self.h[1]
        p0, p1 = self.cmd[0], self.cmd[1]
        for j in range(steps):
            a0, a1 = _orifice_deriv(x0, x1, ko0, ko1, ke0, ke1, p0, p1, ok)
            s0, s1 = x0 + half * a0, x1 + half * a1
            b0, b1 = _orifice_deriv(s0, s1, ko0, ko1, ke0, ke1, p0, p1, ok)
            s0, s1 = x0 + half * b0, x1 + half * b1
            c0, c1 = _orifice_deriv(s0, s1, ko0, ko1, ke0, ke1, p0, p1, ok)
            s0, s1 = x0 + dt * c0, x1 + dt * c1
            d0, d1 = _orifice_deriv(s0, s1, ko0, ko1, ke0, ke1, p0, p1, ok)
            x0 = x0 + w * (a0 + 2 * (b0 + c0) + d0)
            x0 = 0.0 if 0.0 > x0 else x0  # min(max(x, 0), h_max): dry at 0, spills at h_max
            x0 = hmax if hmax < x0 else x0
            x1 = x1 + w * (a1 + 2 * (b1 + c1) + d1)
            x1 = 0.0 if 0.0 > x1 else x1
            x1 = hmax if hmax < x1 else x1
        self.h = [x0, x1]
        self.p = self.cmd  # no lag: the pumps deliver the command (never mutated)

    def true_output(self, t: float) -> list[float]:
        """y = x + d (73) without sensor effects: levels plus coupling and external disturbance."""
        i: cython.Py_ssize_t; n: cython.Py_ssize_t; nd: cython.Py_ssize_t  # C indices
        pr: PlantParams = self.params
        dist, c, h = pr.disturbance, self.c, self.h
        n, nd = len(h), len(dist)
        out = [0.0] * n
        for i in range(n):
            d = dist[i] if i < nd else None
            out[i] = h[i] + c[i] + (d(t)[0] if d is not None else 0.0)
        return out

    def measure(self, t: float) -> list[float]:
        """What the level sensors read: true output + offset + noise, quantised."""
        pr: PlantParams = self.params
        y = self.true_output(t)
        if pr.ideal_sensor:
            return y
        if pr.noise_std > 0.0:
            g = self.rng.gauss
            y = [v + g(0.0, pr.noise_std) for v in y]
        if any(pr.offset):
            y = [v + o for v, o in zip(y, pr.offset)]
        if pr.quant > 0.0:
            q = pr.quant
            y = [round(v / q) * q for v in y]
        return y
