"""`rigd identify LOG.mcap`: k1..k4 of the model (74) from logged levels and pump voltages.

The Section 6.1 estimator (68)-(70) is the method; a least-squares fit of (66) is the
cross-check. One pass of (70) over a run converges slowly along directions the run barely
excites (at a steady level u and sqrt(x) are proportional), so the estimator is run over the
log repeatedly, each pass starting from the last pass's khat, until khat stops moving.
Levels are the measured y: identify on a log with the coupling valve closed, or the coupling
flow is folded into k.
"""

from __future__ import annotations

import sys
from typing import Any

from .errors import EXIT_OK, EXIT_USAGE
from .summary import to_json

A_DEFAULT, P_DEFAULT = -2.0, 0.5
MAX_PASSES, TOL = 40, 1e-5
MAX_RETRIES, DIVERGED_CM = 6, 1e3


def estimate(x, u, dt: float, a: float = A_DEFAULT, p: float = P_DEFAULT) -> dict[str, Any]:
    """Run (68)-(70) over (x, u) until khat settles; returns k, passes, xhat error RMS.

    Forward Euler of (70) is unstable for p |phi|^2 dt beyond |a|-ish, and a regressor that
    switches every sample (a chattering pump) can excite it even below that bound: a pass that
    runs away (xhat off the data by more than DIVERGED_CM) restarts with p / 4, at most
    MAX_RETRIES times; the gain used is reported."""
    import numpy as np

    from .control.estimator import ParamEstimator

    top = float(np.max(np.abs(x)) + np.max(u * u))  # max |phi|^2 = max x + max u^2 (69)
    if p * top * dt > 1.0:  # forward Euler of (70) is unstable beyond this
        p = 1.0 / (top * dt)
    xs, us = x.tolist(), u.tolist()
    for _ in range(MAX_RETRIES + 1):
        try:
            return _passes(ParamEstimator(a=a, p=p), xs, us, dt) | {"a": a, "p": p}
        except ArithmeticError:
            p /= 4.0
    raise ValueError(f"the estimator (70) diverged on this log even with p = {p * 4:g}; "
                     f"choose a smaller gain with --p")


def _passes(est, xs: list[float], us: list[float], dt: float) -> dict[str, Any]:
    """Repeated passes of (70) over the data; ArithmeticError when a pass runs away."""
    prev, passes, converged, sq = list(est.k), 0, False, 0.0
    for passes in range(1, MAX_PASSES + 1):
        est.xhat = None  # each pass starts on the data; khat carries over
        sq = 0.0
        for xi, ui in zip(xs, us):
            est.step(xi, ui, dt)
            err = est.xhat - xi
            if not -DIVERGED_CM < err < DIVERGED_CM:  # also catches NaN
                raise ArithmeticError("estimator ran away")
            sq += err * err
        k = est.k
        change = max(abs(k[j] - prev[j]) / max(abs(k[j]), 1e-12) for j in range(2))
        prev = list(k)
        if change < TOL:
            converged = True
            break
    return {"k": list(est.k), "passes": passes, "converged": converged,
            "xhat_rms": (sq / len(xs)) ** 0.5}


def identify(log, a: float = A_DEFAULT, p: float = P_DEFAULT) -> dict[str, Any]:
    """Per tank: estimator k_odd, k_even; least-squares k and R^2; their disagreement."""
    import numpy as np

    from .control.estimator import least_squares
    from .replay import config_of

    cfg = config_of(log)
    s = log.samples
    if len(s) < 10:
        raise ValueError(f"{log.path}: {len(s)} samples are too few to identify the model")
    dt = float(np.median(np.diff(s["t"])))
    out = []
    for i in range(1, cfg.rig.tanks + 1):
        x, u = s[f"y{i}"].astype(np.float64), s[f"u{i}"].astype(np.float64)
        est = estimate(x, u, dt, a, p)
        k_ls, r2 = least_squares(x, u, dt)
        diff = max(abs(a - b) / abs(b) for a, b in zip(est["k"], k_ls))
        out.append({"tank": i, "estimator": est, "least_squares": {"k": k_ls, "r2": r2},
                    "disagreement": diff})
    return {"log": log.path, "dt_s": dt, "samples": len(s), "tanks": out}


def toml_snippet(r: dict[str, Any]) -> str:
    names = (("k1", "k2"), ("k3", "k4"))
    lines = [f"[model]  # rigd identify {r['log']}: Section 6.1 estimator (68)-(70)"]
    for t in r["tanks"]:
        odd, even = names[t["tank"] - 1]
        k = t["estimator"]["k"]
        lines.append(f"{odd} = {k[0]:.6g}")
        lines.append(f"{even} = {k[1]:.6g}")
    return "\n".join(lines)


def render(r: dict[str, Any]) -> str:
    lines = [f"rigd identify: {r['log']}: {r['samples']} samples at dt = {r['dt_s']:g} s", "",
             "| tank | k_odd (70) | k_even (70) | passes | xhat RMS [cm] | k_odd LS | k_even LS "
             "| R^2 LS | disagreement |", "|---|---|---|---|---|---|---|---|---|"]
    for t in r["tanks"]:
        e, ls = t["estimator"], t["least_squares"]
        gain = "" if e["p"] == P_DEFAULT else f", p = {e['p']:.3g}"  # lowered for stability
        lines.append(f"| {t['tank']} | {e['k'][0]:.5f} | {e['k'][1]:.5f} | {e['passes']}"
                     f"{'' if e['converged'] else ' (not converged)'}{gain} | "
                     f"{e['xhat_rms']:.4f} | "
                     f"{ls['k'][0]:.5f} | {ls['k'][1]:.5f} | {ls['r2']:.6f} | "
                     f"{100 * t['disagreement']:.2f} % |")
    bad = [t["tank"] for t in r["tanks"] if t["disagreement"] > 0.05]
    if bad:
        lines.append(f"\nwarning: estimator and least squares differ by > 5 % on tank(s) {bad}: "
                     "the log may lack excitation, or the coupling valve was open")
    return "\n".join(lines + ["", toml_snippet(r)])


def main(args) -> int:
    from .sinks.parts import read_logs
    from .sinks.read import LogError

    try:
        (log, *more) = read_logs([args.log])  # a file, or a split log's directory
        if more:
            raise LogError(f"{args.log}: holds {1 + len(more)} runs; identify takes one")
        r = identify(log, A_DEFAULT if args.a is None else args.a,
                     P_DEFAULT if args.p is None else args.p)
    except (LogError, ValueError) as exc:
        print(f"rigd identify: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(to_json(r) if args.json else render(r))
    return EXIT_OK
