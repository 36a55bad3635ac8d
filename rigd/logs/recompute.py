"""The run summary recomputed from a log with the run's own code (TankStats, Histogram,
summarise), so a log and its live run agree: what `rigd replay`, rigd.logs.Run.summary,
compare and the run index print (rigd.logs.replay says what is recomputed exactly)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import CLEAN, EXIT_ERROR, EXIT_OK, FAULTS, fault_ending
from .read import Log, LogError

if TYPE_CHECKING:
    from ..config import Config


def config_of(log: Log) -> Config:
    """The run's resolved config, validated by today's model (older logs migrated); LogError
    naming the log and the field if it does not load."""
    from ..config import ConfigError, from_log

    try:
        return from_log(log.meta["config"], f"{log.path}: the run's config")
    except ConfigError as exc:
        raise LogError(str(exc)) from None


def _ending(events: list[tuple[float, str, str, str]]) -> tuple[str, int]:
    """stop_reason and exit_code as the loop set them: its ending is the last event that is a
    clean ending (`completed`, `stopped`) or an error of a FAULTS kind. The last, not the
    first: under policy "hold" a trip's safety_<code> is followed by a resume and the end."""
    for _, sev, code, msg in reversed(events):
        kind, _, sub = code.partition("_")
        if sev == "error" and kind in FAULTS:
            return fault_ending(kind, sub, msg)
        if code in CLEAN:
            return (msg if code == "stopped" else "completed"), EXIT_OK
    return "completed", EXIT_OK


def _ns(us):
    """Durations [us] back to the loop's integer ns (exact for what the loop logged; a corrupt,
    non-finite value becomes 0 instead of a numpy warning)."""
    import numpy as np

    with np.errstate(invalid="ignore", over="ignore"):
        ns = np.rint(np.nan_to_num(us * 1e3, nan=0.0, posinf=0.0, neginf=0.0))
    return np.clip(ns, -2.0**62, 2.0**62).astype(np.int64)


_TOTALS = re.compile(r"\((\d+) samples and (\d+) events in all")  # an mcap_dropped event's


def dropped_of(log: Log) -> dict[str, int]:
    """What the log's queue dropped, as the live run counted it: the log-end record's totals,
    or for a log that was never closed, the last `mcap_dropped` event's (the totals so far)."""
    if log.end is not None and "dropped" in log.end:
        return {"samples": _int(log.end.get("dropped")),
                "events": _int(log.end.get("dropped_events"))}
    for _, _, code, msg in reversed(log.events):
        m = _TOTALS.search(msg) if code == "mcap_dropped" else None
        if m:
            return {"samples": int(m[1]), "events": int(m[2])}
    return {"samples": 0, "events": 0}


def _int(v) -> int:
    try:
        return max(0, int(v or 0))
    except (TypeError, ValueError):
        return 0


def result_of(log: Log, cfg, window: tuple[float, float] | None = None) -> Any:
    """A RunResult rebuilt from the samples, as the loop would have accumulated it; with a
    window (t0, t1), from the samples of rig time t0..t1 alone, the tank metrics as if the run
    began at t0 (rigd.logs.Run.summary)."""
    import numpy as np

    from .. import build
    from ..control.metrics import TankStats
    from ..runtime.events import EventLog
    from ..runtime.loop import Event, RunResult, default_late_ns
    from ..runtime.timing import BLOCK

    s, t0 = log.samples, 0.0
    if window is None:
        res = RunResult(tanks=build.tank_stats(cfg))
    else:
        t0, t1 = window
        s = s[(s["t"] >= t0) & (s["t"] <= t1)]
        res = RunResult(tanks=[TankStats((0.0, t1 - t0), cfg.metrics.sample_s)
                               for _ in range(cfg.rig.tanks)])
    n = res.ticks = len(s)
    names = log.layout.names
    if n:
        late_ns = default_late_ns(1.0 / cfg.loop.rate_hz)
        lat_ns = _ns(s["lateness_us"])
        res.late_ticks = int(np.count_nonzero(lat_ns > late_ns))
        res.skipped_ticks = int((s["k"][-1] - s["k"][0]) - (s["seq"][-1] - s["seq"][0]))
        cols = {"lateness": lat_ns, "compute": s["compute_us"]}
        hists = res.histograms()
        for p in res.phases:
            if f"{p}_us" in names:
                cols[p] = s[f"{p}_us"][1:] if p == "sink" else s[f"{p}_us"]
        for name, col in cols.items():
            ns = col if col.dtype == np.int64 else _ns(col)
            for a in range(0, len(ns), BLOCK):  # the loop's fold blocks: identical sums
                hists[name].add_ns(ns[a:a + BLOCK])
        t = (s["t"] - t0).tolist() if t0 else s["t"].tolist()
        for i, st in enumerate(res.tanks, 1):
            add = st.add
            for ti, yi, ri, ui in zip(t, s[f"y{i}"].tolist(), s[f"yr{i}"].tolist(),
                                      s[f"u{i}"].tolist()):
                add(ti, yi, ri, ui)
        res.rig_time_s = float(s["t"][-1])
        res.wall_time_s = float(s["wall_ns"][-1] - s["wall_ns"][0]) * 1e-9
    res.events = EventLog(Event(*e) for e in log.events)  # bounded as the live run's
    res.log_dropped = dropped_of(log)
    res.log = log.path + ("/" if Path(log.path).is_dir() else "")
    res.stop_reason, res.exit_code = _ending(log.events)
    if log.end is None or log.end.get("closed") == "false":
        why = "still being written" if log.writing else "daemon killed?"
        res.stop_reason = f"log cut short at t = {res.rig_time_s:.3f} s ({why})"
        res.exit_code = EXIT_ERROR
    return res


def summary_of(log: Log, window: tuple[float, float] | None = None) -> dict[str, Any]:
    """The run's summary, plus what the log lost or could not vouch for: `log_losses` (one
    line each, empty for a whole log) and `log_skipped` (counts of what failed a check). With
    a window, the metrics over it (result_of); `ss_window_s` is then the window."""
    from ..summary import summarise

    cfg = config_of(log)
    out = summarise(cfg, result_of(log, cfg, window)) | {"log_losses": log.losses(),
                                                         "log_skipped": log.damage.counts()}
    if window is not None:
        out["ss_window_s"] = list(window)
        out["window_s"] = list(window)
    return out
