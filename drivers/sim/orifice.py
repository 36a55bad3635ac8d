"""The simulated rig's inter-tank orifice, calibrated against the paper's coupling paths.

    .venv/bin/python -m rigd.drivers.sim.orifice     # prints the calibration (docs/coupling.md)

The paper identifies the coupling as two first-order paths (75)-(76), u2 -> y1 and u1 -> y2,
added to the levels as output disturbances (73). A physical orifice between the tanks,
q = k_o sign(h1 - h2) sqrt|h1 - h2| (plant.py), has no such paths of its own: linearised about
an operating point it couples the tanks' states, and u1 reaches y2 through tank 1. Calibration:
1. linearise the two-tank plant with the orifice about the paper's operating point (tank 1 at
   10 cm, tank 2 at 5 cm): x' = A x + B u, A = [[a1 - b, b], [b, a2 - b]], B = diag(k2, k4),
   a_i = k_odd_i / (2 sqrt(h_i)), b = k_o / (2 sqrt(h1 - h2));
2. fit k_o so that its u1 -> y2 and u2 -> y1 transfer functions come closest to (76) and (75):
   the least sum of squared relative H2 distances (the impulse responses' L2 error, each
   over the paper's path's own norm; horizon-free);
3. bound it by what the rig must do: hold tank 2 at its 5 cm reference with pump 2 >= 0 while
   tank 1 follows (80) up to 15 cm (the paper's real rig did: Table 4, tank 2 ss_eRMS
   0.156 cm). At a head of 10 cm the orifice may pass at most tank 2's own outflow at 5 cm:
   k_o sqrt(15 - 5) <= |k3| sqrt(5). The shipped coefficient is the smaller of the two.
"""

from __future__ import annotations

import math

import numpy as np

PATHS = {  # (output, input): (a, b) of c' = a c + b u, the paper's (75)-(76)
    (0, 1): (-0.0255, 0.0462),  # (75): pump 2 into tank 1's reading
    (1, 0): (-0.0202, 0.0499),  # (76): pump 1 into tank 2's reading
}
OPERATING_CM = (10.0, 5.0)  # the paper's operating point: tank 1 at 10 cm, tank 2 at 5 cm
TOP_CM = 15.0  # the highest tank-1 level of (80): 10 + 5 sin(0.035 t)
K_ODD, K_EVEN = (-0.1795, -0.1795), (0.1944, 0.1944)  # the sim tank (77) for both


def linearised(k_o: float, k_odd=K_ODD, k_even=K_EVEN,
               h=OPERATING_CM) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the plant with the orifice linearised about levels h (h1 > h2), step 1."""
    a1, a2 = (k / (2.0 * math.sqrt(x)) for k, x in zip(k_odd, h))
    b = k_o / (2.0 * math.sqrt(h[0] - h[1]))
    return np.array([[a1 - b, b], [b, a2 - b]]), np.diag(k_even)


def _modes(A: np.ndarray, B: np.ndarray, out: int, inp: int) -> list[tuple[float, float]]:
    """The impulse response from input inp to output out as (residue, pole) pairs (A is
    symmetric: real poles, orthogonal modes)."""
    w, V = np.linalg.eigh(A)
    return list(zip(V[out, :] * (V.T @ B[:, inp]), w))


def _h2sq(modes: list[tuple[float, float]]) -> float:
    """integral_0^inf (sum r e^{p t})^2 dt for stable real poles p."""
    return float(sum(r * s / -(p + q) for r, p in modes for s, q in modes))


def path_errors(k_o: float, **plant) -> dict[tuple[int, int], float]:
    """Relative H2 distance of each physical coupling path from the paper's, step 2."""
    A, B = linearised(k_o, **plant)
    out = {}
    for (o, i), (a, b) in PATHS.items():
        out[(o, i)] = math.sqrt(_h2sq(_modes(A, B, o, i) + [(-b, a)]) / (b * b / (-2.0 * a)))
    return out


def dc_gains(k_o: float, **plant) -> dict[tuple[int, int], float]:
    """Steady-state gain [cm/V] of each physical coupling path."""
    A, B = linearised(k_o, **plant)
    G = -np.linalg.solve(A, B)
    return {key: float(G[key]) for key in PATHS}


def best_fit(lo: float = 1e-4, hi: float = 2.0, tol: float = 1e-7) -> float:
    """k_o minimising the sum of the squared relative path errors (golden-section search;
    the cost is unimodal on this bracket)."""
    def cost(k: float) -> float:
        return sum(e * e for e in path_errors(k).values())

    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    while b - a > tol:
        if cost(c) < cost(d):
            b, d = d, c
            c = b - g * (b - a)
        else:
            a, c = c, d
            d = a + g * (b - a)
    return 0.5 * (a + b)


def reachable_max(k_odd2: float = K_ODD[1], h2: float = OPERATING_CM[1],
                  h1_top: float = TOP_CM) -> float:
    """The largest k_o that lets pump 2 >= 0 hold tank 2 at h2 with tank 1 at h1_top, step 3."""
    return abs(k_odd2) * math.sqrt(h2) / math.sqrt(h1_top - h2)


def calibrate() -> dict[str, float]:
    fit, top = best_fit(), reachable_max()
    return {"fit": fit, "bound": top, "k_o": min(fit, top)}


def report() -> str:
    c = calibrate()
    lines = [f"orifice calibration about h = {OPERATING_CM} cm (docs/coupling.md):",
             f"  best fit to (75)-(76), unbounded: k_o = {c['fit']:.4f} cm^0.5/s",
             f"  tank 2 holdable at 5 cm with tank 1 at {TOP_CM:g} cm: k_o <= {c['bound']:.4f}",
             f"  chosen: k_o = {c['k_o']:.4f}", "",
             "| path | paper DC gain [cm/V] | orifice DC gain | ratio | relative H2 distance |",
             "|---|---|---|---|---|"]
    names = {(0, 1): "u2 -> y1 (75)", (1, 0): "u1 -> y2 (76)"}
    for k_o, label in ((c["k_o"], "chosen"), (c["fit"], "best fit")):
        errs, dc = path_errors(k_o), dc_gains(k_o)
        for key, (a, b) in PATHS.items():
            paper = b / -a
            lines.append(f"| {names[key]}, {label} | {paper:.3f} | {dc[key]:.3f} | "
                         f"{dc[key] / paper:.3f} | {errs[key]:.3f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(report())
