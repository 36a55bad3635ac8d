"""Run a config end to end: build, open the driver, loop, close, summarise.

Every way out is bounded (the wall-time bounds, with the defaults watchdog_s = 1 s and
shutdown_s = 10 s, are in docs/safety.md, "Exit paths"):
- start-up: a stop signal (rigd.runtime.stop) or a driver that cannot open (or raises anything) ends
  the run before the first tick: whatever was opened is closed (each driver call bounded by
  watchdog_s) and the log, if any, holds the config and the event that says why;
- the loop's own ending (rigd.runtime.loop): the last sample is the pumps at 0 V where they can be
  reached, then the ending event;
- then driver.deactivate() and close(), each bounded by watchdog_s, and the sinks, all within
  safety.shutdown_s; what has not finished is abandoned (an error event with the samples lost,
  and `abandoned` in the result: the CLI then ends the process without waiting for it);
- in the daemon (handle_signals), a timer ends the process if the way out ever overruns its
  bound, and the watchdog's last resort (a control thread that cannot be interrupted) closes
  the sinks and exits 3 itself.
The service part (rigd.service: systemd notify, the state file, --resume, the predecessor's
log, SIGHUP's reload and SIGUSR2's summary through the command path) is attached before the
loop runs; on the way out it sends STOPPING=1 first and writes the last state within CLOSE_S.
"""

from __future__ import annotations

import os
import signal
import threading
from typing import Callable, Sequence

from rigd.drivers.base import Driver, DriverError

from . import accel, build, sinks as sinks_mod
from .runtime import boundary
from .config import Config
from .console import say
from .errors import EXIT_DRIVER, EXIT_OK, EXIT_SAFETY, EXIT_USAGE
from .runtime.loop import Event, Loop, RunResult, Sink
from .runtime.parts import LoopParts
from .runtime.rt import Realtime, RtSettings
from .runtime.stop import StartupStop, Stopper
# imported with the module, not on the way in: a Ctrl-C during an import there was a traceback
from .api.paths import EndpointError
from .service import daemon
from .service.dirlock import DirLockError
from .service.state import StateError


def _progress(t: float, total: float, res: RunResult) -> None:
    where = f"/ {total:g} s ({100 * t / total:5.1f} %)" if total < float("inf") else \
        "s (until stopped)"
    say(f"rigd: t = {t:8.1f} {where}, {res.ticks} ticks, {res.late_ticks} late")


def way_out_s(cfg: Config) -> float:
    """The bound on the way out after the loop has ended [s]: safe_state, deactivate and close
    (watchdog_s each), the service's last state (CLOSE_S) and the sinks (shutdown_s)."""
    from .service.daemon import CLOSE_S

    return 3 * (cfg.safety.watchdog_s or 1.0) + CLOSE_S + cfg.safety.shutdown_s


def execute(cfg: Config, sinks: Sequence[Sink] = (),
            progress: bool | Callable[[float, float, RunResult], None] = True,
            handle_signals: bool = True,
            driver: Driver | None = None,
            reload: Callable[[], Config] | None = None) -> tuple[Loop | None, RunResult]:
    """Run cfg. A driver that cannot open ends the run with exit code 3 before any tick.
    `progress`: True for the stderr progress line, or a callable(t, total, result).
    handle_signals: the daemon's signals (rigd.runtime.stop) and its last-resort exits.
    `driver`: one built elsewhere instead of cfg's (a counterfactual replay's plant).
    `reload`: the config read again (ConfigError if it cannot be), for SIGHUP."""
    stopper = Stopper().install() if handle_signals else None
    run = _Run(cfg, stopper, driver, reload)
    try:
        return run.execute(sinks, progress)
    finally:
        run.close_endpoint(None, 0.0)  # every way out: a start-up that ended early too
        if run.dirlock is not None:  # after the log is sealed: the directory is free again
            run.dirlock.release()
        if run.timer is not None:
            run.timer.cancel()
        if stopper is not None:
            stopper.restore()


class _Run:
    """One run's parts and its way out."""

    def __init__(self, cfg: Config, stopper: Stopper | None, driver: Driver | None = None,
                 reload: Callable[[], Config] | None = None) -> None:
        self.cfg, self.stopper, self.reload = cfg, stopper, reload
        self.given = driver  # a driver built elsewhere, used instead of cfg's
        self.res = RunResult(tanks=build.tank_stats(cfg))
        self.own: list = []  # the sinks this run built ([log], [rerun])
        self.started: list = []
        self.driver = None
        self.loop: Loop | None = None
        self.endpoint = None  # rigd.api.server.Endpoint: the control socket ([api])
        self.controls = None  # rigd.api.commands.Controls: the command path it feeds
        self.service = None  # rigd.service.daemon.Service: notify, state, reload
        self.dirlock = None  # rigd.service.dirlock.DirLock: the daemon's claim on its log dir
        self.call_s = cfg.safety.watchdog_s or 1.0
        self.timer: threading.Timer | None = None  # the way out's hard deadline (daemon)
        self._exiting = threading.Lock()

    def abort(self) -> bool:
        return self.stopper is not None and self.stopper.abort()

    def _deferred(self):
        from contextlib import nullcontext

        return self.stopper.deferred() if self.stopper is not None else nullcontext()

    def execute(self, sinks: Sequence[Sink], progress) -> tuple[Loop | None, RunResult]:
        cfg, res, stage = self.cfg, self.res, "start-up (log)"
        live: list = []
        try:
            try:
                resume = daemon.prepare(cfg)  # a state file refused: before the rig is touched
                if self.stopper is not None:  # the daemon: its log directory is claimed
                    self.dirlock, live = daemon.claim(cfg)
                self.endpoint = build.endpoint(cfg)  # [api]: bound before the rig is touched
            except (StateError, EndpointError, DirLockError) as exc:
                res.exit_code, res.stop_reason = EXIT_USAGE, str(exc)
                return None, res
            try:
                with self._deferred():
                    self.own = build.sinks(cfg)  # [log], [rerun]: a bad log path fails first
            except sinks_mod.SinkError as exc:
                res.exit_code, res.stop_reason = EXIT_USAGE, str(exc)
                return None, res
            stage = "driver build"
            self.driver = build.driver(cfg) if self.given is None else self.given
            stage = "driver open"
            self.driver.open()
            stage = "driver activate"
            self.driver.activate()
            stage = "start-up"
            law = build.law(cfg)
            parts = LoopParts(self.driver, law, build.references(cfg),
                              build.clock(cfg, self.driver), cfg.rig.end_s,
                              1.0 / cfg.loop.rate_hz, res.tanks, [*sinks, *self.own],
                              progress=progress if callable(progress) else (
                                  _progress if progress else None),
                              progress_s=cfg.loop.progress_s,
                              supervisor=build.supervisor(cfg, law),
                              ramp_down_s=cfg.safety.ramp_down_s,
                              watchdog_s=cfg.safety.watchdog_s, result=res)
            # [api], [[commands]], and the daemon's own requests (SIGHUP, SIGUSR2)
            self.controls = build.controls(cfg, parts, self.own, service=self.stopper is not None)
            with self._deferred():
                for s in self.own:
                    s.start(parts.event)
                    self.started.append(s)
            log = next((s for s in self.own if s.name == "mcap"), None)
            if log is not None:
                res.log = log.location
                if self.stopper is not None:  # the daemon: say where its log goes, at once
                    say(f"rigd: logging to {log.location}")
            if self.dirlock is not None and log is not None:
                self.dirlock.write(log.location)
            self.service = daemon.attach(cfg, parts, resume, log and log.path, self.controls,
                                         live)
            if parts.supervisor is not None:
                parts.supervisor.watch(self.own)  # on_log_failure: a dead MCAP log stops or not
            rt = Realtime(RtSettings.from_loop(cfg.loop), wall=cfg.loop.clock != "virtual")
            for code, message in rt.apply():  # after start-up, so its collection covers it all
                parts.event(0.0, "warning", code, message)
            parts.clock.idle = rt.gc_policy.idle if rt.gc_policy is not None else None
            loop = Loop(parts, self.controls, self.service,
                        self._hard_exit if self.stopper is not None else None)
        except StartupStop as exc:
            return None, self._startup_end("stopped", "", f"stopped by {exc} during {stage}")
        except sinks_mod.SinkError as exc:  # a sink that cannot start: the driver is open
            res.error = exc
            return None, self._startup_end("safety", "log_failed", f"at start: {exc}")
        except DriverError as exc:
            res.error = exc
            return None, self._startup_end("driver", exc.code, f"at start: {exc}")
        except Exception as exc:  # noqa: BLE001 - a driver's constructor, open or activate
            res.error = exc
            if not stage.startswith("driver"):
                return None, self._startup_end("internal", type(exc).__name__,
                                               f"{exc} (during {stage})")
            call = stage.split()[1]
            if self.driver is None:
                err = boundary.DriverCrashError(f"driver {cfg.driver.kind!r} could not be "
                                                f"built: {type(exc).__name__}: {exc}")
            else:
                err = boundary.crash(self.driver, call, exc)
            return None, self._startup_end("driver", err.code, f"at start: {err}")
        return self._run(loop, rt)

    def _run(self, loop: Loop, rt: Realtime) -> tuple[Loop, RunResult]:
        self.loop = loop
        svc = self.service
        if self.stopper is not None:
            self.stopper.on(signal.SIGUSR2, lambda: svc.later(svc.print_summary))
            if self.reload is not None:
                load, own = self.reload, self.own
                self.stopper.on(signal.SIGHUP, lambda: svc.later(lambda: svc.reload(load, own)))
            self.stopper.running(loop)
        try:
            if self.endpoint is not None:
                self.endpoint.start(self.controls)
                loop.event(0.0, "info", "api_listening", self.endpoint.describe())
            res = loop.run()
        finally:
            svc.stopping(loop.result.stop_reason)
            self._shutting_down()
            svc.close(final=loop.result.exit_code != EXIT_SAFETY)  # a trip keeps the last state
            self.close_endpoint(loop.event, loop.result.rig_time_s)
            rt.restore()
            loop.result.rt = rt.report()
            loop.result.tick_modules = accel.status()
            self._close_driver(loop.event, loop.result.rig_time_s)
            self._close_sinks()
        return loop, res

    # ---- the way out ---------------------------------------------------------------------

    def _shutting_down(self) -> None:
        if self.stopper is None:
            return
        self.stopper.shutting_down()
        if self.timer is None:
            self.timer = threading.Timer(way_out_s(self.cfg) + 2.0, self._overrun)
            self.timer.daemon = True
            self.timer.start()

    def _startup_end(self, kind: str, code: str, message: str) -> RunResult:
        """A run that ends before its first tick: the driver closed, the log says why."""
        self._shutting_down()
        res = self.res
        severity, ev_code, ev_message = res.end(kind, code, message)
        if self.driver is not None:
            self._close_driver(None, 0.0, safe=True)
        res.events.append(Event(0.0, severity, ev_code, ev_message))
        for s in list(self.own):
            if s not in self.started:
                try:
                    s.start(None)
                except Exception:  # noqa: BLE001 - the one whose start ended the run
                    self.own.remove(s)
                    continue
            s.event(0.0, severity, ev_code, ev_message)
        self._close_sinks()
        return res

    def close_endpoint(self, emit, t: float) -> None:
        """No more commands: clients disconnected, the socket removed (bounded)."""
        ep, self.endpoint = self.endpoint, None
        if ep is None:
            return
        ep.close()
        if emit is not None:
            emit(t, "info", "api_closed", ep.counts())

    def _close_driver(self, emit, t: float, safe: bool = False) -> None:
        """safe_state (start-up only: the loop does its own), deactivate, close: each bounded
        by watchdog_s; a call that fails or hangs is a warning (the pumps are already at
        0 V where they can be), and a hung one is abandoned."""
        drv, res = self.driver, self.res
        calls = (("safe_state", drv.safe_state),) if safe else ()
        for name, fn in (*calls, ("deactivate", drv.deactivate), ("close", drv.close)):
            # the pumps' safe state is waited for even after a second signal
            abort = None if name == "safe_state" else self.abort
            done, exc = boundary.bounded(fn, self.call_s, f"driver-{name}", abort)
            if done and exc is None:
                continue
            if not done:
                res.abandoned.append(f"driver.{name}")
            why = (f"did not return within {self.call_s:g} s (abandoned)" if not done else
                   f"raised {type(exc).__name__}: {exc}")
            message = f"{boundary.describe(drv)} {name}() {why}"
            if emit is not None:
                emit(t, "warning", f"driver_{name}_failed", message)
            else:
                res.events.append(Event(t, "warning", f"driver_{name}_failed", message))
                for s in self.own:
                    s.event(t, "warning", f"driver_{name}_failed", message)
            if not done:
                return  # the link is wedged: no further calls into it

    def _close_sinks(self) -> None:
        """The sinks within shutdown_s; a log lost on the way out is a log failure
        ([safety] on_log_failure) unless the run already ended on a fault."""
        res = self.res
        lost = sinks_mod.close_all(self.own, self.cfg.safety.shutdown_s, self.abort)
        res.abandoned += lost
        log = next((s for s in self.own if s.name == "mcap"), None)
        if log is not None:
            res.log_dropped = {"samples": log.dropped, "events": log.dropped_events}
        if (log is None or res.exit_code != EXIT_OK or not res.started or self.abort()
                or not (log.name in lost or log.failed is not None)
                or any(e.code == "log_lost" for e in res.events)):
            return
        why = (f"MCAP log {log.path} failed: {log.failed}" if log.failed else
               f"MCAP log {log.path} abandoned on the way out")
        if self.cfg.safety.on_log_failure == "stop":
            severity, code, message = res.end("safety", "log_failed", why)
        else:
            severity, code, message = "warning", "log_lost", f"{why}; on_log_failure = continue"
        res.events.append(Event(res.rig_time_s, severity, code, message))

    def _hard_exit(self, why: str) -> None:
        """The watchdog's last resort (the control thread cannot be interrupted): the event,
        the sinks closed against their deadline, exit 3 with no summary."""
        if not self._exiting.acquire(blocking=False):
            return
        if self.loop is not None:
            self.loop.last_gasp(why)
        sinks_mod.close_all(self.own, self.cfg.safety.shutdown_s, self.abort)
        if self.service is not None:
            self.service.stopping(why)
        say(f"rigd: driver fault (timeout): {why}; exiting without a summary")
        os._exit(EXIT_DRIVER)

    def _overrun(self) -> None:
        """The way out took longer than its bound: end the process (a defect if ever seen)."""
        if not self._exiting.acquire(blocking=False):
            return
        say(f"rigd: the way out overran its bound of {way_out_s(self.cfg):g} s "
            f"({self.res.stop_reason}); exiting")
        os._exit(self.res.exit_code or 1)
