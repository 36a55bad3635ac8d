"""`rigd compare`: runs side by side over one common window, so their metrics say something.

Without --align the runs share rig time; with `--align MOMENT` (Run.time_of: `valve`,
`mark:TEXT`, `cmd:METHOD`, an event code) each run's time is shifted so that its moment is
t = 0. The window is the span every run holds (or --window within it); each run's metrics are
its own Run.summary over that window in its own rig time, so they are exactly what
`rigd replay LOG --window T0 T1` prints for it. What makes a comparison unfair (other
durations, loop rates, references, metric sampling, spans, a window cut short) is said as a
warning, never hidden.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .read import LogError
from .run import Run
from ..errors import EXIT_USAGE, RigdError

if TYPE_CHECKING:
    import numpy as np


class CompareError(RigdError, ValueError):
    """Runs that cannot be compared as asked; the message is ready for the user (exit 2)."""

    exit_code = EXIT_USAGE


# summary()["tanks"] keys -> (table label, number format); a key not listed (a log from
# another version) is shown by its name
METRICS: dict[str, tuple[str, str]] = {
    "ss_erms": ("ss_eRMS [cm]", ".4f"),
    "u_norm2": ("‖u‖2 [V]", ".4f"),
    "u_max": ("max abs(u) [V]", ".4f"),
    "u_tv": ("TV(u) [V]", ".2f"),
    "u_tv_rate": ("TV(u) @loop [V]", ".2f"),
    "u_energy": ("sqrt(∫u² dt) [V s^0.5]", ".3f"),
    "samples": ("‖u‖2 samples", "d"),
    "ss_bad_samples": ("ss_eRMS bad samples", "d"),
}
REF_TOL_CM = 1e-9  # references computed by the same code at the same time agree to the bit


@dataclass
class Side:
    """One run in a comparison: its shift, what it covers and its metrics."""

    run: Run
    label: str  # its name, or its path where two runs share a name
    offset_s: float  # rig time of the aligned t = 0 (0 without --align)
    span_s: tuple[float, float]  # first and last sample, aligned time
    window_s: tuple[float, float] = (0.0, 0.0)  # the compared window in this run's rig time
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def rate_hz(self) -> float:
        return float((self.run.config.get("loop") or {}).get("rate_hz", math.nan))

    @property
    def sample_s(self) -> float:
        return float((self.run.config.get("metrics") or {}).get("sample_s", math.nan))

    @property
    def duration_s(self) -> float:
        return self.span_s[1] - self.span_s[0]


@dataclass
class Comparison:
    sides: list[Side]
    window_s: tuple[float, float]  # on the common (aligned) time axis
    align: str | None
    warnings: list[str]


def compare(runs: Sequence[Run], window: Sequence[float] | None = None,
            align: str | None = None) -> Comparison:
    """The runs over one common window; CompareError for what cannot be compared."""
    if len(runs) < 2:
        raise CompareError(f"needs at least two runs, got {len(runs)}")
    if window is not None:
        w0, w1 = checked_window(window)
    names = [r.name for r in runs]
    sides = []
    for r in runs:
        if len(r) == 0:
            raise CompareError(f"{r.path}: no samples to compare")
        try:
            off = r.time_of(align) if align else 0.0
        except LogError as exc:
            raise CompareError(f"--align {align}: {exc}") from None
        sides.append(Side(r, r.name if names.count(r.name) == 1 else r.path, off,
                          (float(r.t[0]) - off, float(r.t[-1]) - off)))
    lo = max(s.span_s[0] for s in sides)
    hi = min(s.span_s[1] for s in sides)
    warnings = []
    if window is None:
        w0, w1 = (max(lo, 0.0), hi) if align else (lo, hi)
    elif w0 < lo or w1 > hi:
        cut = (max(w0, lo), min(w1, hi))
        warnings.append(f"the window {_span((w0, w1))} was cut to {_span(cut)}, "
                        f"what every run holds{_axis(align)}")
        w0, w1 = cut
    if not w0 < w1:
        spans = ", ".join(f"{s.label} {_span(s.span_s)}" for s in sides)
        raise CompareError(f"no common window{_axis(align)}: {spans}"
                           + (f"; asked {_s(window[0])}-{_s(window[1])} s" if window else ""))
    for s in sides:
        s.window_s = (w0 + s.offset_s, w1 + s.offset_s)
        s.summary = s.run.summary(window=s.window_s)  # LogError: its config does not load
    c = Comparison(sides, (w0, w1), align, warnings)
    c.warnings += [w for check in CHECKS for w in check(c)]
    return c


def checked_window(window: Sequence[float]) -> tuple[float, float]:
    """(T0, T1) as floats; CompareError unless both are finite and T0 < T1."""
    w0, w1 = float(window[0]), float(window[1])
    if not (math.isfinite(w0) and math.isfinite(w1) and w0 < w1):
        raise CompareError(f"--window T0 T1 needs finite T0 < T1, got {w0:g} {w1:g}")
    return w0, w1


def _s(x: float) -> str:
    """A time [s] for a message: at most 3 decimals, no trailing zeros."""
    return f"{x:.3f}".rstrip("0").rstrip(".") if math.isfinite(x) else str(x)


def _span(w: Sequence[float]) -> str:
    return f"{_s(w[0])} to {_s(w[1])} s"


def _axis(align: str | None) -> str:
    return f" (aligned on {align})" if align else " (rig time)"


# ---- what makes the comparison unfair: each check returns its warning lines ------------------
def _differ(c: Comparison, what: str, value: Callable[[Side], float], fmt: str,
            tol: float = 0.0) -> list[str]:
    vals = [value(s) for s in c.sides]
    if all(abs(v - vals[0]) <= tol or (math.isnan(v) and math.isnan(vals[0])) for v in vals):
        return []
    return [f"{what} differ: " + ", ".join(f"{s.label} {format(v, fmt)}"
                                           for s, v in zip(c.sides, vals))]


def _tick(c: Comparison) -> float:
    """Half the shortest loop period: what two time spans may differ by and be the same."""
    rates = [s.rate_hz for s in c.sides if s.rate_hz > 0]
    return 0.5 / max(rates) if rates else 0.0


def _durations(c: Comparison) -> list[str]:
    return _differ(c, "the runs' durations [s]", lambda s: s.duration_s, "g", _tick(c))


def _rates(c: Comparison) -> list[str]:
    return _differ(c, "the loop rates [Hz]", lambda s: s.rate_hz, "g")


def _sampling(c: Comparison) -> list[str]:
    return _differ(c, "the metrics' sample_s (‖u‖2 and TV sampling) [s]",
                   lambda s: s.sample_s, "g")


def _tanks(c: Comparison) -> list[str]:
    return _differ(c, "the tank counts", lambda s: s.run.tanks, "d")


def _spans(c: Comparison) -> list[str]:
    tol, a = _tick(c), c.sides[0].span_s
    if all(abs(s.span_s[0] - a[0]) <= tol and abs(s.span_s[1] - a[1]) <= tol for s in c.sides):
        return []
    w0, w1 = c.window_s
    return [f"the runs cover different spans{_axis(c.align)}: " + ", ".join(
        f"{s.label} {_span(s.span_s)}" for s in c.sides) + f"; compared over {_span((w0, w1))}"]


def _references(c: Comparison) -> list[str]:
    """Each run's yr against the first's over the window, at the sample times both hold (to
    1 us on the aligned axis): a reference is computed per tick, so equal ones agree exactly."""
    import numpy as np

    first, out = c.sides[0], []
    for side in c.sides[1:]:
        for i in range(1, min(first.run.tanks, side.run.tanks) + 1):
            (ta, ra), (tb, rb) = _yr(first, i), _yr(side, i)
            _, ia, ib = np.intersect1d(np.round(ta * 1e6), np.round(tb * 1e6),
                                       return_indices=True)
            if len(ia) == 0:
                out.append(f"the references could not be compared: {side.label} and "
                           f"{first.label} share no sample time in the window")
                break
            a, b = ra[ia], rb[ib]
            same = (np.abs(a - b) <= REF_TOL_CM) | (np.isnan(a) & np.isnan(b))
            if not same.all():
                bad = ~same
                k = int(np.argmax(bad))
                most = float(np.nanmax(np.where(bad, np.abs(a - b), np.nan), initial=0.0))
                out.append(f"the references differ: yr{i} of {side.label} is not "
                           f"{first.label}'s from t = {_s(float(ta[ia][k]))} s"
                           f"{_axis(c.align)}, by up to {most:.4g} cm")
    return out


def _yr(side: Side, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Aligned sample times and yr_i of a side over its window."""
    t = side.run.t
    keep = (t >= side.window_s[0]) & (t <= side.window_s[1])
    return t[keep] - side.offset_s, side.run[f"yr{i}"][keep]


CHECKS: tuple[Callable[[Comparison], list[str]], ...] = (
    _durations, _rates, _sampling, _tanks, _spans, _references)


# ---- the results -----------------------------------------------------------------------------
def differences(c: Comparison) -> list[list[dict[str, Any]]]:
    """Per run after the first, per tank: {key: {"abs": run - first, "pct": of |first|}} for
    every metric both have (pct None where the first run's value is 0 or not finite)."""
    base = c.sides[0].summary["tanks"]
    out = []
    for s in c.sides[1:]:
        tanks = []
        for a, b in zip(base, s.summary["tanks"]):
            d: dict[str, Any] = {"tank": a["tank"]}
            for k in a:
                if k != "tank" and k in b:
                    diff = b[k] - a[k]
                    pct = 100.0 * diff / abs(a[k]) if a[k] and math.isfinite(a[k]) else None
                    d[k] = {"abs": diff, "pct": pct}
            tanks.append(d)
        out.append(tanks)
    return out


def laws(s: Side) -> list[str]:
    """What acted over the side's window, in order (["open loop", "ablsmc"])."""
    w0, w1 = s.window_s
    names = []
    for p in s.summary.get("laws") or []:
        if p["from_s"] < w1 and p["to_s"] > w0:
            name = p["law"] if p["phase"] == "closed_loop" else p["phase"].replace("_", " ")
            if not names or names[-1] != name:
                names.append(name)
    return names or [s.run.controller]


def to_dict(c: Comparison) -> dict[str, Any]:
    """The --json object."""
    diffs = [None, *differences(c)]
    return {
        "align": c.align,
        "window_s": list(c.window_s),
        "warnings": list(c.warnings),
        "runs": [{
            "name": s.run.name, "path": s.run.path, "controller": s.run.controller,
            "laws": laws(s), "created_utc": s.run.created_utc, "offset_s": s.offset_s,
            "window_s": list(s.window_s), "span_s": list(s.span_s),
            "duration_s": s.duration_s, "rate_hz": s.rate_hz, "norm_sample_s": s.sample_s,
            "tanks": s.summary["tanks"],
            **({"differences": d} if d is not None else {}),
        } for s, d in zip(c.sides, diffs)],
    }


def heading(c: Comparison) -> str:
    """The comparison in one line (the plot's first title line)."""
    w0, w1 = c.window_s
    how = f"aligned on {c.align}" if c.align else "on rig time"
    return f"rigd compare: {len(c.sides)} runs {how}, metrics over {_s(w0)}-{_s(w1)} s"


def render(c: Comparison) -> str:
    """The comparison as Markdown tables: the runs and their windows, then per tank every
    metric per run with its difference against the first run."""
    w0, w1 = c.window_s
    how = (f"aligned on {c.align} (t = 0 at each run's {c.align})" if c.align
           else "on rig time")
    lines = [f"rigd compare: {len(c.sides)} runs {how}, over t = {_s(w0)}-{_s(w1)} s", "",
             "| run | law | started (UTC) | metrics over (its rig time) | duration | rate |",
             "|---|---|---|---|---|---|"]
    for s in c.sides:
        lines.append(f"| {_cell(s.label)} | {_cell(', '.join(laws(s)))} | {_cell(s.run.created_utc[:19])}"
                     f" | {_s(s.window_s[0])}-{_s(s.window_s[1])} s | {_s(s.duration_s)} s "
                     f"| {s.rate_hz:g} Hz |")
    diffs = differences(c)
    first = c.sides[0]
    lines += ["", (f"Each run's metrics over its window; Δ against {_cell(first.label)}, "
                   f"the first (run - first, and % of the first).")]
    for ti, tank in enumerate(first.summary["tanks"]):
        head = f"| tank {tank['tank']} | {_cell(first.label)} |"
        for s in c.sides[1:]:
            head += f" {_cell(s.label)} | Δ | Δ % |"
        lines += ["", head, "|---|" + "---|" * (1 + 3 * (len(c.sides) - 1))]
        for key in (k for k in tank if k != "tank"):
            label, fmt = METRICS.get(key, (key, "g"))
            row = f"| {label} | {_num(tank[key], fmt)} |"
            for s, d in zip(c.sides[1:], diffs):
                tk = s.summary["tanks"][ti] if ti < len(s.summary["tanks"]) else {}
                dd = d[ti].get(key) if ti < len(d) else None
                row += (f" {_num(tk.get(key), fmt)} | {_num(dd and dd['abs'], fmt, '+')} | "
                        f"{_num(dd and dd['pct'], '.1f', '+')} |")
            lines.append(row)
    return "\n".join(lines)


def _num(v: Any, fmt: str, sign: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-" if v is None else str(v)
    if fmt == "d":
        return format(int(v), sign + "d")
    return format(float(v), sign + fmt)


def _cell(text: str) -> str:
    """A string from outside as one Markdown cell (say() escapes control characters)."""
    return str(text).replace("|", "\\|")


def main(args) -> int:
    """`rigd compare LOG LOG ... [--window T0 T1] [--align MOMENT] [--json] [--plot OUT]`."""
    from ..console import say
    from ..errors import EXIT_DRIVER, EXIT_OK, EXIT_USAGE
    from .plot import PlotError, check_out

    try:  # what is refused without reading a log first, then the runs
        if len(args.logs) < 2:
            raise CompareError(f"needs at least two runs, got {len(args.logs)}")
        if args.plot:
            check_out(args.plot)
        if args.window is not None:
            checked_window(args.window)
        from . import load_all

        runs = load_all(args.logs)
        for r in runs:
            for loss in r.losses():
                say(f"rigd compare: {r.path}: {loss}")
        c = compare(runs, args.window, args.align)
    except (CompareError, LogError, PlotError) as exc:
        say(f"rigd compare: {exc}")
        return EXIT_USAGE
    from ..summary import to_json

    for w in c.warnings:
        say(f"rigd compare: warning: {w}")
    say(to_json(to_dict(c)) if args.json else render(c), out=True)
    if args.plot:
        from .plot import plot

        try:
            plot([s.run for s in c.sides], args.plot, offsets=[s.offset_s for s in c.sides],
                 window=c.window_s, align=c.align, heading=heading(c))
        except OSError as exc:
            say(f"rigd compare: --plot {args.plot}: {exc.strerror or exc}")
            return EXIT_DRIVER
    return EXIT_OK
