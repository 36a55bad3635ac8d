"""One study row in a worker process (a local pool's or a Dask worker's): the daemon's own run
on the virtual clock, reduced to one flat record of the summary. A pure function of its
arguments (the base config's text and the row's overrides), so any process on any machine
gives the same record, timing fields aside. The worker keeps its imports between rows.

The collector: a worker freezes what is alive after its first row (its imports, a Dask
worker's own state: long-lived, never scanned again) once; unfrozen, every full collection
scans it (20 ms in a pool worker, 80 ms in a Dask worker). It runs every row with loop.gc =
"normal": the young generations take each run's garbage, where the daemon's default makes two
full collections a row (as the run starts and after it). The collector's schedule changes no
figure of a run (the rerun command, which runs with the default, gives the row's figures
exactly).
"""

from __future__ import annotations

import gc
import time
from typing import Any

from ..config import ConfigError, loads
from ..config.loader import OFFLINE_SETS
from ..errors import EXIT_ERROR
from ..run import execute
from ..summary import summarise
from .spec import METRICS

TIMING = ("wall_s", "ticks_per_s", "cpu_s")  # differ from run to run; every other field is exact
ROW_SETS = ("loop.gc=normal", *OFFLINE_SETS)  # what a worker puts over every row (see above)
_frozen = False  # this process's long-lived heap is frozen (after its first row)


def init() -> None:
    """Pool initializer: the parent owns Ctrl-C (it stops the pool), so workers ignore it."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_row(text: str, source: str, sets: tuple[str, ...], log_path: str | None = None
            ) -> dict[str, Any]:
    """Run the base config (text, named source) with sets; a record, never an exception."""
    t0 = time.perf_counter()
    log = (f'log.path={_quoted(log_path)}', "log.enabled=true") if log_path else (
        "log.enabled=false",)
    try:
        return _run(text, source, [*sets, *ROW_SETS, *log], t0)
    finally:
        _freeze_once()


def _run(text: str, source: str, sets: list[str], t0: float) -> dict[str, Any]:
    try:
        cfg = loads(text, sets, source)
        _, res = execute(cfg, progress=False, handle_signals=False)
        s = summarise(cfg, res)
    except ConfigError as exc:
        return failed(f"config error: {exc}", t0)
    except Exception as exc:  # a run that raises is one failed row, not a failed study
        return failed(f"{type(exc).__name__}: {exc}", t0)
    if res.exit_code == EXIT_ERROR:  # the loop caught a defect (a law that raised): no result
        return failed(res.stop_reason, t0)
    return record(s, time.perf_counter() - t0)


def _freeze_once() -> None:
    """After the process's first row: its garbage collected, everything alive frozen."""
    global _frozen
    if not _frozen:
        gc.collect()
        gc.freeze()
        _frozen = True


def _quoted(path: str) -> str:
    import json

    return json.dumps(path)


def failed(error: str, t0: float | None = None) -> dict[str, Any]:
    return {"status": "failed", "error": error,
            "wall_s": time.perf_counter() - t0 if t0 is not None else float("nan")}


def record(s: dict[str, Any], wall_s: float) -> dict[str, Any]:
    """The flat record of a run summary: what a study table keeps of each run."""
    out: dict[str, Any] = {
        "status": "ok", "error": "", "controller": s["controller"],
        "exit_code": s["exit_code"], "stop_reason": s["stop_reason"], "ticks": s["ticks"],
        "trips": sum(1 for e in s["events"]
                     if e["severity"] == "error" and e["code"].startswith("safety_")),
        "warnings": sum(1 for e in s["events"] if e["severity"] != "info"),
        "wall_s": wall_s, "ticks_per_s": s["ticks_per_s"], "cpu_s": s["cpu_s"],
    }
    for t in s["tanks"]:
        for m in (*METRICS, "ss_bad_samples"):
            out[f"tank{t['tank']}.{m}"] = t[m]
    return out
