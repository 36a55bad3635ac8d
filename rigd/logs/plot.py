"""Plots of runs worth putting in a report (`rigd replay --plot`, `rigd compare --plot`).

The paper's layout: levels against references, pump voltages, dhat; one column per tank. A
title with each run's name, laws and start date; commands, marks, mode changes (`phase`
events) and trips (error events) as labelled vertical lines, their labels above the top row so
they never cover the data; the metrics window shaded; every axis labelled with its unit
(Run.units()). Several runs are overlaid on one (aligned) time axis, one legend entry each.
figure() returns the matplotlib Figure unsaved (what the tests inspect); plot() saves it, in
the format the file's suffix names.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING

from ..console import shown
from .run import Run, command_of
from ..errors import EXIT_USAGE, RigdError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}  # suffix -> matplotlib format
LABEL_CHARS = 24  # a marker's label is cut to this
MAX_MARKERS = 200  # per run; past it the figure says how many were left out
DPI = 120


class PlotError(RigdError, ValueError):
    """An output the plot cannot be written to; the message is ready for the user (exit 2)."""

    exit_code = EXIT_USAGE


def check_out(path: str) -> str:
    """The format of output `path` (png, svg, pdf, from its suffix), checked before any work:
    PlotError for another suffix, a path that exists as anything but a regular file (a FIFO
    would block the write, a directory cannot take it), a directory that is missing or not
    writable, or no matplotlib."""
    import importlib.util

    where = f"--plot {shown(path, 80)}"
    fmt = FORMATS.get(Path(path).suffix.lower())
    if fmt is None:
        raise PlotError(f"{where}: the format is taken from the file's suffix: "
                        f"{', '.join(FORMATS)}")
    if "\0" in path:
        raise PlotError(f"{where}: a NUL character in the path")
    try:
        p = Path(path)
        if (p.exists() or p.is_symlink()) and not p.is_file():
            raise PlotError(f"{where}: exists and is not a regular file")
        if not p.parent.is_dir():
            raise PlotError(f"{where}: no directory {shown(str(p.parent), 80)}")
        if not os.access(p.parent, os.W_OK):
            raise PlotError(f"{where}: cannot write into {shown(str(p.parent), 80)}")
    except OSError as exc:  # a name too long, a directory it may not look into
        raise PlotError(f"{where}: {exc.strerror or exc}") from None
    if importlib.util.find_spec("matplotlib") is None:
        raise PlotError(f"{where}: needs matplotlib, the tools extra "
                        f"(pip install 'rigd[tools]')")
    return fmt


# ---- what is marked: the kinds of moment and their style (colour for one run, line style) ---
@dataclass(frozen=True)
class Marker:
    t: float  # rig time [s]
    kind: str  # a key of KINDS
    label: str


KINDS = {"cmd": ("tab:blue", "--"), "mark": ("tab:green", ":"), "phase": ("tab:purple", "-."),
         "trip": ("tab:red", "-")}


def markers(run: Run) -> list[Marker]:
    """The moments worth a line: applied commands, marks, mode changes after the first sample,
    error events (trips, faults; not the `state_` change each brings), in order."""
    start = float(run.t[0]) if len(run) else 0.0
    out = []
    for e in run.events:
        c = command_of(e)
        if c is not None and c.method == "mark":
            out.append(Marker(e.t, "mark", f"mark: {c.params.get('note', '')}"))
        elif c is not None:
            brief = [b for b in map(_brief, c.params.values()) if b][:2]
            out.append(Marker(e.t, "cmd", " ".join([c.method, *brief])))
        elif e.code == "phase" and e.t > start:
            out.append(Marker(e.t, "phase", e.message))
        elif e.severity == "error" and not e.code.startswith("state_"):  # the state
            out.append(Marker(e.t, "trip", e.code))  # change repeats the fault's own event
    return out


def _brief(v: object) -> str:
    """A command parameter in a word for its label: a number or name as it is, a signal by
    its value (a constant) or kind; '' for what does not fit in a word (flags, tables)."""
    if isinstance(v, dict):
        v = v.get("value", v.get("kind")) if isinstance(v.get("kind"), str) else None
    if isinstance(v, bool) or not isinstance(v, (str, int, float)):
        return ""
    return f"{v:g}" if isinstance(v, float) else str(v)


def title_of(run: Run) -> str:
    """`name · laws · date`: the laws from the run's `phase` events (its configured law if it
    has none), the date from created_utc."""
    laws: list[str] = []
    for e in run.events:
        m = re.search(r"\blaw (\S+)", e.message) if e.code == "phase" else None
        if m and m.group(1) not in laws:
            laws.append(m.group(1))
    return f"{run.name} · {', '.join(laws) or run.controller} · {_date(run.created_utc)}"


def _date(iso: str) -> str:
    try:
        return datetime.fromisoformat(iso).strftime("%Y-%m-%d %H:%M UTC")
    except ValueError:
        return shown(iso, 32) or "date unknown"


def _plain(text: str, n: int | None = None) -> str:
    """A string from outside as matplotlib shows it literally: printable, `$` not math."""
    return shown(text, n).replace("$", r"\$")


def figure(runs: Sequence[Run], *, offsets: Sequence[float] | None = None,
           window: Sequence[float] | None = None, align: str | None = None,
           heading: str | None = None) -> Figure:
    """The runs overlaid, each shifted by its offset (time t - offset on the x axis); window
    (on that axis) shaded as the metrics window, by default the first run's [metrics]
    window_s. Returns the Figure unsaved."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    offsets = list(offsets) if offsets is not None else [0.0] * len(runs)
    n = max(r.tanks for r in runs)
    fig = Figure(figsize=(6.5 * n, 8.5), layout="constrained")
    ax = fig.subplots(3, n, sharex=True, squeeze=False)
    one = len(runs) == 1
    lo, hi = math.inf, -math.inf
    handles: list[tuple[object, str]] = []
    left_out = 0
    drawn: list[tuple[float, Marker, str]] = []  # (x, marker, its run's colour)
    for j, (run, off) in enumerate(zip(runs, offsets)):
        colour = "C0" if one else f"C{j % 10}"
        if len(run):
            lo, hi = min(lo, float(run.t[0]) - off), max(hi, float(run.t[-1]) - off)
        _panels(ax, run, off, colour, "k" if one else colour)
        handles.append((Line2D([], [], color=colour), _plain(title_of(run), 90)))
        marks = markers(run)
        left_out += max(0, len(marks) - MAX_MARKERS)
        drawn += [(m.t - off, m, colour) for m in marks[:MAX_MARKERS]]
    handles.append((Line2D([], [], color="k", ls="--", lw=0.8), "reference yr (dashed)"))
    if window is None:
        window = (runs[0].config.get("metrics") or {}).get("window_s")
    if window is not None and lo < hi:
        w0, w1 = max(float(window[0]), lo), min(float(window[1]), hi)
        if w0 < w1:
            for a in ax.flat:
                a.axvspan(w0, w1, color="0.5", alpha=0.12, lw=0, gid="window", zorder=0)
            handles.append((Patch(color="0.5", alpha=0.25),
                            f"metrics window {_num(w0)}-{_num(w1)} s"))
    if lo < hi:
        ax[0, 0].set_xlim(lo, hi)
        _markers(ax, [d for d in drawn if lo <= d[0] <= hi], one, 0.004 * (hi - lo))
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.tick_params(labelsize=7)
    for a in ax[-1]:
        a.set_xlabel(f"time from {_plain(align, 40)} [s]" if align else "rig time [s]",
                     fontsize=8)
    fig.legend([h for h, _ in handles], [lab for _, lab in handles], loc="outside lower center",
               ncols=min(len(handles), 2 if n == 1 else 3), fontsize=8, frameon=False)
    lines = [_plain(heading)] if heading else []
    lines += ([lab for _, lab in handles[:len(runs)]] if len(runs) <= 3
              else [f"{len(runs)} runs (legend below)"])
    if left_out:
        lines.append(f"({left_out} more commands and events not drawn)")
    fig.suptitle("\n".join(lines), fontsize=10)
    return fig


ROWS = (("y", "tank {i} level y{i}, reference yr{i}"), ("u", "pump {i} voltage u{i}"),
        ("dhat", "disturbance estimate dhat{i}"))  # the paper's rows: field, axis label


def _panels(ax, run: Run, off: float, colour: str, ref_colour: str) -> None:
    """One run's levels and references, pump voltages and dhat, a column per tank, each axis
    labelled with its unit."""
    t, units = run.t - off, run.units()
    for i in range(1, run.tanks + 1):
        for a, (field, what) in zip(ax[:, i - 1], ROWS):
            name = f"{field}{i}"
            if name in run.fields:  # a field an older log lacks is left out
                a.plot(t, run[name], color=colour, lw=0.8 if field == "y" else 0.6)
            a.set_ylabel(f"{what.format(i=i)} [{units.get(name) or '-'}]", fontsize=8)
        if f"yr{i}" in run.fields:
            ax[0, i - 1].plot(t, run[f"yr{i}"], color=ref_colour, ls="--", lw=0.8,
                              alpha=1.0 if ref_colour == "k" else 0.7)


def _markers(ax, drawn: list[tuple[float, Marker, str]], one: bool, near: float) -> None:
    """A vertical line on every axes per marker; the labels above the top row of each column
    (rotated, each cut to LABEL_CHARS, so nothing covers the data), those of markers closer
    than `near` on the x axis joined into one text, a line each, so they never overprint."""
    group: list[tuple[float, Marker, str]] = []
    for x, m, colour in sorted(drawn, key=lambda d: d[0]):
        c, ls = KINDS[m.kind]
        for a in ax.flat:
            a.axvline(x, color=c if one else colour, ls=ls, lw=0.7, alpha=0.8, gid=m.kind,
                      zorder=1)
        if group and x - group[0][0] > near:
            _label(ax, group, one)
            group = []
        group.append((x, m, colour))
    if group:
        _label(ax, group, one)


def _label(ax, group: list[tuple[float, Marker, str]], one: bool) -> None:
    colours = {KINDS[m.kind][0] if one else colour for _, m, colour in group}
    text = "\n".join(shown(m.label, LABEL_CHARS) for _, m, _ in group)
    kinds = sorted({m.kind for _, m, _ in group})
    colour = colours.pop() if len(colours) == 1 else "0.2"
    for a in ax[0]:
        a.text(group[0][0], 1.01, text, transform=a.get_xaxis_transform(), rotation=90,
               ha="center", va="bottom", fontsize=7, linespacing=1.1,
               color=colour, gid="+".join(kinds),
               parse_math=False, clip_on=False)


def _num(x: float) -> str:
    return f"{x:.3f}".rstrip("0").rstrip(".")


def plot(runs: Sequence[Run], path: str, *, offsets: Sequence[float] | None = None,
         window: Sequence[float] | None = None, align: str | None = None,
         heading: str | None = None, dpi: int = DPI) -> None:
    """figure() saved to path in the format its suffix names (check_out); written to a
    temporary file beside it and moved into place, so a failed write leaves no half a file."""
    fmt = check_out(path)
    fig = figure(runs, offsets=offsets, window=window, align=align, heading=heading)
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, format=fmt, dpi=dpi,
                        metadata={"Title": "rigd: " + ", ".join(r.name for r in runs)})
        os.chmod(tmp, 0o666 & ~_umask())  # as open() would have made it
        os.replace(tmp, p)
    except BaseException:
        os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
