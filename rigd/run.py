"""Run a config end to end: build, open the driver, loop, close, summarise."""

from __future__ import annotations

import signal
import sys
from typing import Any, Callable, Sequence

from rigd.drivers.base import Driver, DriverError

from . import accel, build, sinks as sinks_mod
from .config import Config
from .errors import EXIT_DRIVER, EXIT_USAGE
from .loop import Event, Loop, RunResult, Sink
from .rt import Realtime, RtSettings


def _progress(t: float, total: float, res: RunResult) -> None:
    print(f"rigd: t = {t:8.1f} / {total:g} s ({100 * t / total:5.1f} %), {res.ticks} ticks, "
          f"{res.late_ticks} late", file=sys.stderr, flush=True)


def execute(cfg: Config, sinks: Sequence[Sink] = (),
            progress: bool | Callable[[float, float, RunResult], None] = True,
            handle_signals: bool = True,
            driver: Driver | None = None) -> tuple[Loop | None, RunResult]:
    """Run cfg. A driver that cannot open ends the run with exit code 3 before any tick.
    `progress`: True for the stderr progress line, or a callable(t, total, result).
    `driver`: one built elsewhere instead of cfg's (a counterfactual replay's plant)."""
    try:
        own = build.sinks(cfg)  # [log], [rerun]: a bad log path fails before the rig
    except sinks_mod.SinkError as exc:
        return None, RunResult(tanks=build.tank_stats(cfg), exit_code=EXIT_USAGE,
                               stop_reason=str(exc))
    driver = build.driver(cfg) if driver is None else driver
    try:
        driver.open()
        driver.activate()
    except DriverError as exc:
        driver.safe_state()
        driver.close()
        res = RunResult(tanks=build.tank_stats(cfg), exit_code=EXIT_DRIVER,
                        stop_reason=f"driver fault ({exc.code}) at start: {exc}")
        res.events.append(Event(0.0, "error", f"driver_{exc.code}", res.stop_reason))
        sinks_mod.log_only(own, "error", f"driver_{exc.code}", res.stop_reason)
        return None, res
    law = build.law(cfg)
    loop = Loop(driver, law, build.references(cfg), build.clock(cfg, driver),
                cfg.rig.duration_s, 1.0 / cfg.loop.rate_hz, build.tank_stats(cfg), [*sinks, *own],
                progress=progress if callable(progress) else (_progress if progress else None),
                progress_s=cfg.loop.progress_s,
                supervisor=build.supervisor(cfg, law))
    old: dict[int, Any] = {}
    if handle_signals:
        def stop(signum, frame):
            loop.stop_requested = signal.Signals(signum).name
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, stop)
    for s in own:
        s.start(loop.event)
    if loop.supervisor is not None:
        loop.supervisor.watch(own)  # [safety] on_log_failure: a dead MCAP log stops or not
    rt = Realtime(RtSettings.from_loop(cfg.loop), wall=cfg.loop.clock != "virtual")
    for code, message in rt.apply():  # after start-up, so gc.freeze covers it all
        loop.event(0.0, "warning", code, message)
    loop.clock.idle = rt.gc_policy.idle if rt.gc_policy is not None else None
    try:
        res = loop.run()
    finally:
        rt.restore()
        loop.result.rt = rt.report()
        loop.result.tick_modules = accel.status()
        sinks_mod.close_all(own)
        for sig, h in old.items():
            signal.signal(sig, h)
        try:
            driver.deactivate()
        finally:
            driver.close()
    return loop, res
