"""The Table 3 closed loop (77)-(79) with ABLSMC, written for python-control as a researcher
would: the plant and the controller as discrete-time `nlsys` blocks at the loop's 1 kHz,
interconnected, simulated by `input_output_response`. It is the same sampled-data loop rigd
runs (plant RK4 over each tick with u held; DO, nominal model (74) and ABLSMC (43)-(48) each
tick; adaptation frozen while saturated), so its ||u||2 must match rigd's: the benchmark checks
that before it compares speed.

Helper of the realtime case (benchmarks/cases/realtime.py), its `offline` section.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np


def closed_loop(cfg: Any):
    """(interconnected system, x0) for the Table 3 config `cfg` (ABLSMC, one tank)."""
    import control as ct

    m, c, dp = cfg.model, cfg.controller, cfg.driver
    k1, k2 = m.k1, m.k2  # nominal model (74) = plant (77)
    ko, ke = dp.tanks[0].k_odd, dp.tanks[0].k_even
    alpha, dt = cfg.observer.alpha, 1.0 / cfg.loop.rate_hz
    lo, hi = cfg.pumps.u_min, cfg.pumps.u_max
    plo, phi_ = dp.pump.u_min, dp.pump.u_max
    hmax = dp.h_max
    g_do = 1.0 - math.exp(-alpha * dt)

    def rk4(x, b, kodd):
        f = lambda v: kodd * math.sqrt(max(v, 0.0)) + b  # noqa: E731
        a1 = f(x)
        a2 = f(x + 0.5 * dt * a1)
        a3 = f(x + 0.5 * dt * a2)
        a4 = f(x + dt * a3)
        return x + dt * (a1 + 2 * (a2 + a3) + a4) / 6.0

    def plant_update(t, x, u, params):  # (64) with the pump command held over the tick
        p = min(max(u[0], plo), phi_)
        return [min(max(rk4(x[0], ke * p, ko), 0.0), hmax)]

    def plant_output(t, x, u, params):  # y = h + d (73), d from (79)
        return [x[0] + u[1]]

    def law(x, y, yr, yrd):
        xhat, dhat, beta, kappa = x[0], x[1], x[2], x[3]
        dd = alpha * (y - xhat - dhat)
        s = c.C * (y - yr)  # (25), (27)
        phi = math.tanh(0.5 * kappa * s)  # (47)
        u_raw = (-(k1 * math.sqrt(max(xhat, 0.0)) + dd - yrd) / k2
                 - (c.w * s + beta * abs(c.C) * phi) / (c.C * k2))  # (43)
        return min(max(u_raw, lo), hi), u_raw, s, phi

    def ctrl_update(t, x, u, params):
        y, yr, yrd = u
        xhat, dhat, beta, kappa = x[0], x[1], x[2], x[3]
        uk, u_raw, s, phi = law(x, y, yr, yrd)
        dhat_n = dhat + g_do * (y - xhat - dhat)  # DO, exact ZOH
        xhat_n = max(rk4(xhat, k2 * uk, k1), 0.0)  # (74) with the applied u
        if uk == u_raw:  # anti-windup: frozen while the pump saturates
            psi = 0.25 * s * (1.0 - phi * phi)  # (48)
            beta, kappa = (min(beta + dt * c.rho1 * s * phi, c.beta_max),  # (44)
                           min(kappa + dt * c.rho2 * beta * s * psi, c.kappa_max))  # (45)
        return [xhat_n, dhat_n, beta, kappa]

    def ctrl_output(t, x, u, params):
        return [law(x, u[0], u[1], u[2])[0]]

    plant = ct.nlsys(plant_update, plant_output, dt=dt, inputs=["u", "d"], outputs=["y"],
                     states=["h"], name="plant")
    ctrl = ct.nlsys(ctrl_update, ctrl_output, dt=dt, inputs=["y", "yr", "yr_dot"],
                    outputs=["u"], states=["xhat", "dhat", "beta", "kappa"], name="ctrl")
    sys = ct.interconnect([plant, ctrl], connections=[["plant.u", "ctrl.u"],
                                                      ["ctrl.y", "plant.y"]],
                          inplist=["ctrl.yr", "ctrl.yr_dot", "plant.d"],
                          outlist=["plant.y", "ctrl.u"], dt=dt)
    x0 = [dp.tanks[0].h0, m.x0[0], 0.0, c.beta0, c.kappa0]
    return sys, x0


def run(cfg: Any, duration_s: float) -> dict[str, float]:
    """Simulate duration_s of the loop; wall time, points per second, ||u||2 at 0.1 s."""
    import control as ct

    sys, x0 = closed_loop(cfg)
    dt = 1.0 / cfg.loop.rate_hz
    n = int(round(duration_s / dt)) + 1
    T = np.arange(n) * dt
    ref, dist = cfg.reference.tank1.build(), cfg.driver.tanks[0].disturbance.build()
    U = np.array([[ref(t)[0] for t in T], [ref(t)[1] for t in T], [dist(t)[0] for t in T]])
    t0 = time.perf_counter()
    resp = ct.input_output_response(sys, T, U, x0)
    wall = time.perf_counter() - t0
    u = resp.outputs[1]
    step = int(round(cfg.metrics.sample_s / dt))
    return {"points": n, "wall_s": wall, "points_per_s": n / wall,
            "u_norm2": float(np.sqrt(np.sum(u[::step] ** 2)))}
