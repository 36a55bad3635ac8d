"""The daemon's signals, by phase of a run. SIGINT, SIGTERM and SIGQUIT are the same safe stop;
SIGHUP and SIGUSR2 are requests that never stop a run (a config reload, the summary so far).

Stops:
- start-up (config, log, driver open, before the first tick): the first signal raises
  StartupStop at once, even out of a slow driver open, so whatever was opened is closed and the
  log says why; inside `deferred()` (creating and starting the log) it waits for the block's
  end, so no half-made log is left behind;
- running: the first signal asks the loop to stop (`stop_requested`: a ramp-down, then the safe
  tick); a second forces it: during the ramp the next tick is the safe tick, and while the loop
  has not yet taken the first (blocked in a driver call) ForcedStop is raised in it;
- shutdown (the loop is over, the log is closing): a signal that is not the run's first
  (`forced`) cuts every remaining wait short: what has not finished is abandoned.

Requests (`on()`): while running, the handler only hands the job to the service's helper
thread; one that comes during start-up waits for the loop to run, one during shutdown is
dropped (the run's own summary follows). SIGHUP was a stop before it was a reload: a closed
terminal sends it, and a daemon that stopped on it stopped the rig with its window. Now the
daemon keeps control of the rig, and its writes to the dead terminal (EIO) are muted
(rigd.console) instead of ending it. SIGUSR1 is not one of them: the loop's watchdog uses it
to interrupt a blocked driver call (rigd.safety.watchdog).
"""

from __future__ import annotations

import signal
from contextlib import contextmanager
from typing import Any, Callable, Iterator

from .loop import ForcedStop, Loop
from .way_out import CONTROL
from ..errors import RigdInterrupt

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGQUIT)  # stops
REQUESTS = (signal.SIGHUP, signal.SIGUSR2)  # reload, summary so far: never a stop
STARTUP, RUNNING, SHUTDOWN = "start-up", "running", "shutdown"


class StartupStop(RigdInterrupt):
    """A stop signal during start-up (a BaseException: a driver's `except Exception` around
    its open cannot swallow it)."""


class Stopper:
    """Installs the handlers for a run and knows its phase; see the module doc."""

    def __init__(self) -> None:
        self.phase = STARTUP
        self.loop: Loop | None = None
        self.signals: list[str] = []  # every stop signal of the run, by name
        self.forced: str | None = None  # the second signal
        self.stage = "start-up"  # what start-up was doing (for the stop message)
        self._defer = 0
        self._pending: str | None = None
        self._old: dict[int, Any] = {}
        self._requests: dict[int, Callable[[], None]] = {}
        self._waiting: list[int] = []  # requests that came before the loop ran

    def install(self) -> "Stopper":
        for sig in SIGNALS:
            self._old[sig] = signal.signal(sig, self._handle)
        for sig in REQUESTS:
            self._old[sig] = signal.signal(sig, self._request)
        return self

    def on(self, sig: int, job: Callable[[], None]) -> None:
        """What a request signal does while the loop runs (job must only queue work)."""
        self._requests[sig] = job

    def restore(self) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old.clear()

    def running(self, loop: Loop) -> None:
        """Start-up is over: signals go to the loop."""
        self.loop, self.phase = loop, RUNNING
        if self.signals:  # one came while the last start-up step was deferred
            loop.request_stop(self.signals[0])
        waiting, self._waiting = self._waiting, []
        for sig in waiting:
            self._request(sig, None)

    def shutting_down(self) -> None:
        self.phase = SHUTDOWN

    def abort(self) -> bool:
        """True once waiting on the way out should stop: a signal during shutdown that is not
        the run's first (a second one during a ramp ended the ramp; the log still closes)."""
        return self.forced is not None

    @contextmanager
    def deferred(self) -> Iterator[None]:
        """A start-up step a signal must not cut in half: it raises at the step's end."""
        self._defer += 1
        try:
            yield
        finally:
            self._defer -= 1
        if not self._defer and self._pending is not None and self.phase == STARTUP:
            name, self._pending = self._pending, None
            raise StartupStop(name)

    def _request(self, signum: int, frame: Any) -> None:
        if self.phase == STARTUP:
            if signum not in self._waiting:
                self._waiting.append(signum)
            return
        job = self._requests.get(signum)
        if self.phase == RUNNING and job is not None:
            job()

    def _handle(self, signum: int, frame: Any) -> None:
        name = signal.Signals(signum).name
        self.signals.append(name)
        loop = self.loop
        if self.phase == STARTUP:
            if self._defer:
                self._pending = name
                return
            raise StartupStop(name)
        if self.phase == RUNNING and loop is not None:
            if loop.stop_requested is None:
                loop.request_stop(name)
                return
            if loop.forced is None:
                loop.force(name)
                if loop.mode == CONTROL:  # the first went unheard: the loop is stuck
                    raise ForcedStop(name)
            return
        if len(self.signals) > 1 and self.forced is None:
            self.forced = name
