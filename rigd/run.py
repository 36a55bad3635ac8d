"""Run a config end to end: build, open the driver, loop, close, summarise."""

from __future__ import annotations

import signal
import sys
from typing import Any, Sequence

from drivers.base import DriverError

from . import build
from .config import Config
from .errors import EXIT_DRIVER
from .loop import Loop, RunResult, Sink


def _progress(t: float, total: float, res: RunResult) -> None:
    print(f"rigd: t = {t:8.1f} / {total:g} s ({100 * t / total:5.1f} %), {res.ticks} ticks, "
          f"{res.late_ticks} late", file=sys.stderr, flush=True)


def execute(cfg: Config, sinks: Sequence[Sink] = (), progress: bool = True,
            handle_signals: bool = True) -> tuple[Loop | None, RunResult]:
    """Run cfg. A driver that cannot open ends the run with exit code 3 before any tick."""
    driver = build.driver(cfg)
    try:
        driver.open()
        driver.activate()
    except DriverError as exc:
        driver.safe_state()
        driver.close()
        res = RunResult(tanks=build.tank_stats(cfg), exit_code=EXIT_DRIVER,
                        stop_reason=f"driver fault ({exc.code}) at start: {exc}")
        return None, res
    loop = Loop(driver, build.law(cfg), build.references(cfg), build.clock(cfg),
                cfg.rig.duration_s, 1.0 / cfg.loop.rate_hz, build.tank_stats(cfg), sinks,
                progress=_progress if progress else None, progress_s=cfg.loop.progress_s)
    old: dict[int, Any] = {}
    if handle_signals:
        def stop(signum, frame):
            loop.stop_requested = signal.Signals(signum).name
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, stop)
    try:
        res = loop.run()
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        try:
            driver.deactivate()
        finally:
            driver.close()
    return loop, res
