"""Run a config end to end: build, open the driver, loop, close, summarise."""

from __future__ import annotations

import signal
import sys
from typing import Any, Callable, Sequence

from rigd.drivers.base import DriverError

from . import accel, build, sinks as sinks_mod
from .config import Config
from .errors import EXIT_DRIVER, EXIT_SAFETY, EXIT_USAGE
from .loop import Event, Loop, RunResult, Sink
from .rt import Realtime, RtSettings


def _progress(t: float, total: float, res: RunResult) -> None:
    where = f"/ {total:g} s ({100 * t / total:5.1f} %)" if total < float("inf") else \
        "s (until stopped)"
    print(f"rigd: t = {t:8.1f} {where}, {res.ticks} ticks, {res.late_ticks} late",
          file=sys.stderr, flush=True)


def execute(cfg: Config, sinks: Sequence[Sink] = (),
            progress: bool | Callable[[float, float, RunResult], None] = True,
            handle_signals: bool = True,
            reload: Callable[[], Config] | None = None) -> tuple[Loop | None, RunResult]:
    """Run cfg. A driver that cannot open ends the run with exit code 3 before any tick.
    `progress`: True for the stderr progress line, or a callable(t, total, result).
    `reload`: the config read again (ConfigError if it cannot be), for SIGHUP."""
    from .service import daemon
    from .service.state import StateError

    try:
        resume = daemon.prepare(cfg)  # a state file refused: before the rig is touched
        own = build.sinks(cfg)  # [log], [rerun]: a bad log path fails before the rig
    except (StateError, sinks_mod.SinkError) as exc:
        return None, RunResult(tanks=build.tank_stats(cfg), exit_code=EXIT_USAGE,
                               stop_reason=str(exc))
    driver = build.driver(cfg)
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
                cfg.rig.end_s, 1.0 / cfg.loop.rate_hz, build.tank_stats(cfg), [*sinks, *own],
                progress=progress if callable(progress) else (_progress if progress else None),
                progress_s=cfg.loop.progress_s,
                supervisor=build.supervisor(cfg, law))
    for s in own:
        s.start(loop.event)
    svc = daemon.attach(cfg, loop, resume, next((s.path for s in own if s.name == "mcap"), None))
    old: dict[int, Any] = {}
    if handle_signals:
        def stop(signum, frame):
            loop.stop_requested = signal.Signals(signum).name
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, stop)
        old[signal.SIGUSR1] = signal.signal(  # the summary so far, on stderr
            signal.SIGUSR1, lambda signum, frame: svc.later(svc.print_summary))
        if reload is not None:  # the config read again, its live keys applied
            old[signal.SIGHUP] = signal.signal(
                signal.SIGHUP, lambda signum, frame: svc.later(lambda: svc.reload(reload, own)))
    if loop.supervisor is not None:
        loop.supervisor.watch(own)  # [safety] on_log_failure: a dead MCAP log stops or not
    rt = Realtime(RtSettings.from_loop(cfg.loop), wall=cfg.loop.clock != "virtual")
    for code, message in rt.apply():  # after start-up, so gc.freeze covers it all
        loop.event(0.0, "warning", code, message)
    loop.clock.idle = rt.gc_policy.idle if rt.gc_policy is not None else None
    try:
        res = loop.run()
    finally:
        svc.stopping(loop.result.stop_reason)
        svc.close(final=loop.result.exit_code != EXIT_SAFETY)  # a trip keeps the last state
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
