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

from ..errors import EXIT_OK, EXIT_USAGE
from ..summary import to_json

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

    top = float(np.max(np.abs(x)) + np.max(u * u))  # max |phi|^2 = max x + max u^2 (69)
    if p * top * dt > 1.0:  # forward Euler of (70) is unstable beyond this
        p = 1.0 / (top * dt)
    xs, us = x.tolist(), u.tolist()
    for _ in range(MAX_RETRIES + 1):
        try:
            return _passes(xs, us, dt, a, p) | {"a": a, "p": p}
        except ArithmeticError:
            p /= 4.0
    raise ValueError(f"the estimator (70) diverged on this log even with p = {p * 4:g}; "
                     f"choose a smaller gain with --p")


def _passes(xs: list[float], us: list[float], dt: float, a: float, p: float) -> dict[str, Any]:
    """Repeated passes of (70) over the data, each from the last one's khat; ArithmeticError
    when a pass runs away."""
    from ..control.estimator import euler_pass

    k, passes, converged, sq = [0.0, 0.0], 0, False, 0.0
    for passes in range(1, MAX_PASSES + 1):
        prev = k
        k, sq = euler_pass(prev, xs, us, dt, a, p, DIVERGED_CM)
        change = max(abs(k[j] - prev[j]) / max(abs(k[j]), 1e-12) for j in range(2))
        if change < TOL:
            converged = True
            break
    return {"k": k, "passes": passes, "converged": converged,
            "xhat_rms": (sq / len(xs)) ** 0.5}


def segment(seq, x, u) -> slice:
    """The longest run of consecutive ticks (no seq gap: a lost chunk or a full queue would
    make one Euler step of (70) span it) with a finite level and pump voltage: a sensor fault
    logs NaN, and one would poison every later step."""
    import numpy as np

    idx = np.flatnonzero(np.isfinite(x) & np.isfinite(u))
    if not len(idx):
        return slice(0, 0)
    cont = (np.diff(idx) == 1) & (np.diff(seq[idx].astype(np.int64)) == 1)
    starts = np.flatnonzero(np.r_[True, ~cont])
    ends = np.r_[starts[1:], len(idx)]
    k = int(np.argmax(ends - starts))
    return slice(int(idx[starts[k]]), int(idx[ends[k] - 1]) + 1)


def _rel(a: float, b: float) -> float:
    """|a - b| / |b|, with 0 / 0 = 0 (both fits found nothing) and x / 0 = inf."""
    return abs(a - b) / abs(b) if b else (0.0 if a == b else float("inf"))


def identify(log, a: float = A_DEFAULT, p: float = P_DEFAULT) -> dict[str, Any]:
    """Per tank, over its longest clean segment: estimator k_odd, k_even; least-squares k and
    R^2; their disagreement. A k whose regressor (69) is zero throughout (a pump that stayed
    at 0 V, a level at 0 cm) is not identifiable from the log: it is None."""
    import numpy as np

    from ..control.estimator import least_squares

    s = log.samples
    tanks = [i for i in (1, 2) if f"y{i}" in log.layout.names and f"u{i}" in log.layout.names]
    if not tanks:
        raise ValueError("the samples hold no level and pump voltage (y1, u1)")
    out = []
    for i in tanks:
        part = segment(s["seq"], s[f"y{i}"], s[f"u{i}"])
        seg = s[part]
        if len(seg) < 10:
            raise ValueError(f"tank {i}: {len(seg)} consecutive samples with a "
                             f"finite level and pump voltage are too few to identify the model")
        dt = float(np.median(np.diff(seg["t"])))
        if not dt > 0:
            raise ValueError(f"tank {i}: rig time does not advance (dt = {dt:g})")
        x, u = seg[f"y{i}"].astype(np.float64), seg[f"u{i}"].astype(np.float64)
        est = estimate(x, u, dt, a, p)
        k_ls, r2 = least_squares(x, u, dt)
        excited = [bool(np.any(x[:-1] > 0)), bool(np.any(u[:-1]))]  # sqrt(x), u of (69)
        for j in (0, 1):
            if not excited[j]:
                est["k"][j] = k_ls[j] = None
        diff = max((_rel(e, b) for e, b in zip(est["k"], k_ls) if b is not None), default=0.0)
        out.append({"tank": i, "samples": len(seg), "first_seq": int(seg["seq"][0]),
                    "dt_s": dt, "estimator": est, "least_squares": {"k": k_ls, "r2": r2},
                    "disagreement": diff, "identifiable": excited})
    return {"log": log.path, "dt_s": out[0]["dt_s"] if out else None, "samples": len(s),
            "tanks": out, "log_losses": log.losses()}


def toml_snippet(r: dict[str, Any]) -> str:
    names = (("k1", "k2"), ("k3", "k4"))
    lines = [f"[model]  # rigd identify {r['log']}: Section 6.1 estimator (68)-(70)"]
    for t in r["tanks"]:
        for name, k in zip(names[t["tank"] - 1], t["estimator"]["k"]):
            lines.append(f"{name} = {k:.6g}" if k is not None else
                         f"# {name}: not identifiable from this log (its regressor is 0 "
                         f"throughout); keep your value")
    return "\n".join(lines)


def _k(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.5f}"


def render(r: dict[str, Any]) -> str:
    lines = [f"rigd identify: {r['log']}: {r['samples']} samples at dt = {r['dt_s']:g} s", "",
             "| tank | samples | k_odd (70) | k_even (70) | passes | xhat RMS [cm] | k_odd LS "
             "| k_even LS | R^2 LS | disagreement |", "|---|---|---|---|---|---|---|---|---|---|"]
    for t in r["tanks"]:
        e, ls = t["estimator"], t["least_squares"]
        gain = "" if e["p"] == P_DEFAULT else f", p = {e['p']:.3g}"  # lowered for stability
        lines.append(f"| {t['tank']} | {t['samples']} | {_k(e['k'][0])} | {_k(e['k'][1])} | "
                     f"{e['passes']}{'' if e['converged'] else ' (not converged)'}{gain} | "
                     f"{e['xhat_rms']:.4f} | {_k(ls['k'][0])} | {_k(ls['k'][1])} | "
                     f"{ls['r2']:.6f} | {100 * t['disagreement']:.2f} % |")
    bad = [t["tank"] for t in r["tanks"] if t["disagreement"] > 0.05]
    if bad:
        lines.append(f"\nwarning: estimator and least squares differ by > 5 % on tank(s) {bad}: "
                     "the log may lack excitation, or the coupling valve was open")
    for t in r["tanks"]:
        for name, ok in zip(("k_odd (level at 0 cm", "k_even (pump at 0 V"), t["identifiable"]):
            if not ok:
                lines.append(f"\nwarning: tank {t['tank']}: {name} throughout) is not "
                             "identifiable from this log")
        if t["samples"] < r["samples"]:
            lines.append(f"\nnote: tank {t['tank']}: identified over {t['samples']} of "
                         f"{r['samples']} samples from seq {t['first_seq']}: the longest run "
                         "without a gap or a non-finite level or voltage")
    return "\n".join(lines + ["", toml_snippet(r)])


def main(args) -> int:
    from .parts import read_logs
    from .read import LogError

    try:
        (log, *more) = read_logs([args.log])  # a file, or a split log's directory
        if more:
            raise LogError(f"{args.log}: holds {1 + len(more)} runs; identify takes one")
        r = identify(log, A_DEFAULT if args.a is None else args.a,
                     P_DEFAULT if args.p is None else args.p)
    except LogError as exc:  # names the file
        print(f"rigd identify: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as exc:
        print(f"rigd identify: {args.log}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    for loss in r["log_losses"]:
        print(f"rigd identify: {args.log}: {loss}", file=sys.stderr)
    print(to_json(r) if args.json else render(r))
    return EXIT_OK
