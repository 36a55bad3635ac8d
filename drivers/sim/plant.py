"""Physics of the simulated 33-230 rig, shared by the sim driver and the device emulators.

Tanks: Torricelli outflow (64)-(65), h_i' = k_odd_i sqrt(h_i) + k_even_i p_i (+ inter-tank flow).
Coupling, one of:
  - "paths": the paper's first-order paths (75)-(76) as output disturbances (73),
    c1' = a12 c1 + b12 p2, c2' = a21 c2 + b21 p1, zero until the valve opens;
  - "orifice": a physical orifice between the tanks, q = k_o sign(h1 - h2) sqrt(|h1 - h2|);
  - "off".
Pumps: command clamped to [u_min, u_max], zero inside the deadband, first-order lag tau.
Sensors: y = h + c + d_ext(t) + offset + N(0, noise_std), quantised to `quant` cm.
Integration: RK4 in sub-steps of at most max_step_s, pump lag, coupling paths and levels in
the same stages, written once (RK4). Deterministic for a seed (one random.Random per plant).
"""

from __future__ import annotations

import random
from typing import Callable, Sequence

import cython
from cython.cimports.libc.math import sqrt  # math's in Python, C's when compiled (accel.py)

Signal = Callable[[float], tuple[float, float]]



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


@cython.final
@cython.cclass  # compiled: an extension type, its state and constants C doubles (plant.pxd)
class RK4:
    """The plant's integrator: one sub-step of RK4 over the rig's state (levels h, coupling
    paths c, pump outputs p of at most two tanks) with the command u held. Plant.advance_to
    loads the state into it once per call (load), steps it, and reads it back, so the sub-steps
    run on C doubles; the one place the plant's equations are written (rates)."""

    __slots__ = ("h0", "h1", "c0", "c1", "p0", "p1", "u0", "u1", "ko0", "ko1", "ke0", "ke1",
                 "ok", "a0", "a1", "b0", "b1", "lag", "hmax", "open_s", "two", "orifice",
                 "paths", "lagged", "by_orifice", "by_paths", "pr")

    def __init__(self) -> None:
        self.h0 = self.h1 = self.c0 = self.c1 = self.p0 = self.p1 = self.u0 = self.u1 = 0.0
        self.ko0 = self.ko1 = self.ke0 = self.ke1 = self.ok = self.lag = self.hmax = 0.0
        self.a0 = self.a1 = self.b0 = self.b1 = self.open_s = 0.0
        self.two = self.orifice = self.paths = self.lagged = False
        self.by_orifice = self.by_paths = False
        self.pr = None

    def constants(self, pr: PlantParams) -> None:
        """The constants of pr as C doubles and flags, read again only when the plant's params
        are replaced (a fault's leak, a counterfactual's disturbance): they are frozen."""
        n: cython.Py_ssize_t = len(pr.k_odd)
        self.pr = pr
        self.lagged, self.lag, self.hmax = pr.lag_s > 0.0, pr.lag_s, pr.h_max
        self.open_s = pr.coupling_open_s
        self.by_orifice, self.by_paths = pr.coupling == "orifice", pr.coupling == "paths"
        self.ko0, self.ke0 = pr.k_odd[0], pr.k_even[0]
        if n > 1:
            self.ko1, self.ke1 = pr.k_odd[1], pr.k_even[1]
            self.ok = pr.orifice_k
            self.a0, self.a1 = pr.path_a[0], pr.path_a[1]
            self.b0, self.b1 = pr.path_b[0], pr.path_b[1]

    def prepare(self, pr: PlantParams, t: float, two: cython.bint) -> None:
        """Ready to step from rig time t with pr's constants: the coupling acts from
        coupling_open_s (as of t, for the whole call), on two tanks only; without a lag the
        pumps deliver the command (the state itself stays here, in C doubles, between calls)."""
        if pr is not self.pr:
            self.constants(pr)
        coupled: cython.bint = two and t >= self.open_s
        self.two = two
        self.orifice = coupled and self.by_orifice
        self.paths = coupled and self.by_paths
        if not self.lagged:
            self.p0, self.p1 = self.u0, self.u1

    def rates(self, h0: float, h1: float, c0: float, c1: float, p0: float,
              p1: float) -> tuple[cython.double, cython.double, cython.double, cython.double,
                                  cython.double, cython.double]:
        """(dh0, dh1, dc0, dc1, dp0, dp1) at a stage's state: Torricelli outflow and the pump
        (64)-(65), the orifice q = k_o sign(h1 - h2) sqrt(|h1 - h2|), the paths (75)-(76), the
        pump lag p' = (u - p) / tau."""
        dh0: float; dh1: float; dc0: float; dc1: float; dp0: float; dp1: float; dlt: float
        q: float  # C doubles when compiled
        dh0 = self.ko0 * sqrt(h0 if h0 > 0.0 else 0.0) + self.ke0 * p0  # (64)-(65)
        dh1 = self.ko1 * sqrt(h1 if h1 > 0.0 else 0.0) + self.ke1 * p1
        if self.orifice:
            dlt = h0 - h1
            q = self.ok * (sqrt(dlt) if dlt > 0.0 else -sqrt(-dlt))
            dh0, dh1 = dh0 - q, dh1 + q
        dc0 = dc1 = dp0 = dp1 = 0.0
        if self.paths:
            dc0 = self.a0 * c0 + self.b0 * p1  # (75)
            dc1 = self.a1 * c1 + self.b1 * p0  # (76)
        if self.lagged:
            dp0, dp1 = (self.u0 - p0) / self.lag, (self.u1 - p1) / self.lag
        return dh0, dh1, dc0, dc1, dp0, dp1

    def step(self, dt: float) -> None:
        """One RK4 step of dt; the levels dry at 0 and spill at h_max."""
        half: float; w: float; x0: float; x1: float; y0: float; y1: float; q0: float
        q1: float; ah0: float; ah1: float; ac0: float; ac1: float; ap0: float; ap1: float
        bh0: float; bh1: float; bc0: float; bc1: float; bp0: float; bp1: float; ch0: float
        ch1: float; cc0: float; cc1: float; cp0: float; cp1: float; dh0: float; dh1: float
        dc0: float; dc1: float; dp0: float; dp1: float; hmax: float  # C doubles when compiled
        paths: cython.bint = self.paths
        lagged: cython.bint = self.lagged
        half, w, hmax = dt / 2, dt / 6.0, self.hmax
        x0, x1, y0, y1, q0, q1 = self.h0, self.h1, self.c0, self.c1, self.p0, self.p1
        ah0, ah1, ac0, ac1, ap0, ap1 = self.rates(x0, x1, y0, y1, q0, q1)
        bh0, bh1, bc0, bc1, bp0, bp1 = self.rates(
            x0 + half * ah0, x1 + half * ah1, y0 + half * ac0 if paths else y0,
            y1 + half * ac1 if paths else y1, q0 + half * ap0 if lagged else q0,
            q1 + half * ap1 if lagged else q1)
        ch0, ch1, cc0, cc1, cp0, cp1 = self.rates(
            x0 + half * bh0, x1 + half * bh1, y0 + half * bc0 if paths else y0,
            y1 + half * bc1 if paths else y1, q0 + half * bp0 if lagged else q0,
            q1 + half * bp1 if lagged else q1)
        dh0, dh1, dc0, dc1, dp0, dp1 = self.rates(
            x0 + dt * ch0, x1 + dt * ch1, y0 + dt * cc0 if paths else y0,
            y1 + dt * cc1 if paths else y1, q0 + dt * cp0 if lagged else q0,
            q1 + dt * cp1 if lagged else q1)
        x0 = x0 + w * (ah0 + 2 * (bh0 + ch0) + dh0)
        x1 = x1 + w * (ah1 + 2 * (bh1 + ch1) + dh1)
        x0 = 0.0 if 0.0 > x0 else x0  # min(max(x, 0), h_max): dry at 0, spills at h_max
        x1 = 0.0 if 0.0 > x1 else x1
        self.h0 = hmax if hmax < x0 else x0
        self.h1 = hmax if hmax < x1 else x1
        if paths:
            self.c0 = y0 + w * (ac0 + 2 * (bc0 + cc0) + dc0)
            self.c1 = y1 + w * (ac1 + 2 * (bc1 + cc1) + dc1)
        if lagged:
            self.p0 = q0 + w * (ap0 + 2 * (bp0 + cp0) + dp0)
            self.p1 = q1 + w * (ap1 + 2 * (bp1 + cp1) + dp1)


@cython.cclass  # compiled (rigd/accel.py): an extension type, its attributes C struct fields
class Plant:
    """The rig's true state. advance_to(t) integrates with the held command; measure(t) senses.
    The state (levels, coupling paths, pump outputs, command) lives in its integrator's C
    doubles; h, c, p and cmd are lists of it, made when read."""

    # its fields, the same in pure Python and compiled (plant.pxd types them)
    __slots__ = ("params", "t", "rng", "_n", "_rk4")

    def __init__(self, params: PlantParams) -> None:
        self.params = params
        self._rk4 = RK4()
        self.reset()

    def reset(self) -> None:
        n = self.params.n
        if not 1 <= n <= 2:  # RK4 holds two tanks' state (config: rig.tanks is 1 or 2)
            raise ValueError(f"the simulated rig has 1 or 2 tanks, not {n}")
        self._n = n
        self.t = 0.0
        rk: RK4 = self._rk4
        h0 = self.params.h0
        rk.h0 = float(h0[0])
        rk.h1 = float(h0[1]) if n > 1 else 0.0
        rk.c0 = rk.c1 = rk.p0 = rk.p1 = rk.u0 = rk.u1 = 0.0
        self.rng = random.Random(self.params.seed)

    def _pair(self, a: float, b: float) -> list:
        return [a, b] if self._n > 1 else [a]

    @property
    def h(self) -> list[float]:
        """The levels [cm]."""
        rk: RK4 = self._rk4
        return self._pair(rk.h0, rk.h1)

    @property
    def c(self) -> list[float]:
        """The coupling paths' outputs (75)-(76) [cm]."""
        rk: RK4 = self._rk4
        return self._pair(rk.c0, rk.c1)

    @property
    def p(self) -> list[float]:
        """The pumps' outputs [V] (without a lag, the command of the last advance_to)."""
        rk: RK4 = self._rk4
        return self._pair(rk.p0, rk.p1)

    @property
    def cmd(self) -> list[float]:
        """The held command [V], after the pump's range and deadband."""
        rk: RK4 = self._rk4
        return self._pair(rk.u0, rk.u1)

    def command(self, u: Sequence[float]) -> None:
        """Pump command [V], after the pump's own range and deadband: the first value per
        tank (a device may map more pump channels than tanks)."""
        v: float; lo: float; hi: float; db: float  # C doubles when compiled
        i: cython.Py_ssize_t; n: cython.Py_ssize_t  # C indices
        pr: PlantParams = self.params
        rk: RK4 = self._rk4
        lo, hi, db = pr.u_min, pr.u_max, pr.deadband
        n = self._n
        if len(u) < n:
            raise ValueError(f"plant command: {len(u)} value(s) for {n} tank(s)")
        for i in range(n):
            v = float(u[i])
            v = lo if lo > v else v  # min(max(v, lo), hi), NaN passing through alike
            v = hi if hi < v else v
            v = 0.0 if abs(v) < db else v
            if i == 0:
                rk.u0 = v
            else:
                rk.u1 = v

    def advance_to(self, t: float) -> None:
        """Integrate from self.t to t with the held command, in equal RK4 sub-steps of at most
        max_step_s, on the integrator's own state."""
        dt: float; span: float  # C doubles when compiled
        j: cython.Py_ssize_t; steps: cython.Py_ssize_t  # C indices
        span = t - self.t
        if span <= 0.0:
            return
        pr: PlantParams = self.params
        steps = int(span / pr.max_step_s + 0.999999)
        if steps < 1:
            steps = 1
        dt = span / steps
        rk: RK4 = self._rk4
        rk.prepare(pr, self.t, self._n > 1)
        for j in range(steps):
            rk.step(dt)
        self.t = t

    def true_output(self, t: float) -> list[float]:
        """y = x + d (73) without sensor effects: levels plus coupling and external disturbance."""
        d0: float; d1: float  # C doubles when compiled: no float object per term
        nd: cython.Py_ssize_t  # a C index
        pr: PlantParams = self.params
        rk: RK4 = self._rk4
        dist = pr.disturbance
        nd = len(dist)
        d = dist[0] if nd > 0 else None
        d0 = d(t)[0] if d is not None else 0.0
        if self._n == 1:
            return [rk.h0 + rk.c0 + d0]
        d = dist[1] if nd > 1 else None
        d1 = d(t)[0] if d is not None else 0.0
        return [rk.h0 + rk.c0 + d0, rk.h1 + rk.c1 + d1]

    def measure(self, t: float) -> list[float]:
        """What the level sensors read: true output + offset + noise, quantised. The list is
        true_output's, this call's own, refilled in place: noise draws per tank in order, from
        the plant's random.Random (the same draws and bits as ever)."""
        v: float; s: float; d: float  # C doubles when compiled
        i: cython.Py_ssize_t; n: cython.Py_ssize_t  # C indices
        pr: PlantParams = self.params
        y: list = self.true_output(t)
        if pr.ideal_sensor:
            return y
        n = len(y)
        if pr.noise_std > 0.0:
            g = self.rng.gauss
            s = pr.noise_std
            for i in range(n):
                v = y[i]
                d = g(0.0, s)  # one bound-method call per tank, its float read as C
                y[i] = v + d
        if any(pr.offset):
            y = [x + o for x, o in zip(y, pr.offset)]
        if pr.quant > 0.0:
            q = pr.quant
            y = [round(x / q) * q for x in y]
        return y
