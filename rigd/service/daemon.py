"""The daemon's housekeeping: what a service needs besides the tick, run from the loop's spare
moments (Loop.service, every 0.1 s of rig time, after the tick's record) and from a helper
thread.

On the control thread, each call costs a clock read and a compare unless something is due:
- READY=1 at the first call (the driver is active and the loop ticks), WATCHDOG=1 every
  quarter of WatchdogSec: only a loop that ticks sends it, so systemd sees a stalled loop
  (a driver call that never returns) as dead; STATUS= every STATUS_S; STOPPING=1 once a stop
  is asked (a ramp-down may follow) or, at the latest, when the way out begins;
- a state snapshot every [state] every_s while the loop is closed (written by StateWriter).
The helper thread does what may take milliseconds: a SIGHUP reload (read, validated, its
changes queued as commands on the loop's command path, rigd.api.commands.Controls) and the
summary so far on stderr (SIGUSR2). Signal handlers only queue a job (a SimpleQueue: safe to
put from a handler that interrupted the same thread).
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from ..console import say
from ..files import shown
from ..summary import render
from .notify import Notifier
from .reload import reload
from .state import Snapshot, StateWriter

if TYPE_CHECKING:
    from ..api.commands import Controls
    from ..config import Config
    from ..runtime.parts import LoopParts
    from .dirlock import DirLock

STATUS_S = 2.0
CLOSE_S = 2.0  # the service's share of the way out: the helper thread, then the last state


class Service:
    EVERY_S = 0.02  # the loop calls it at most this often, in wall time (Loop.run's gate),
    # and keeps its t and ticks current in between

    def __init__(self, cfg: Config, loop: LoopParts, notifier: Notifier | None = None,
                 state: StateWriter | None = None, ref_offset_s: float = 0.0) -> None:
        self.cfg, self.loop = cfg, loop
        self.controls: Controls | None = None  # the command path (set by the run, if any)
        self.notifier = notifier or Notifier()
        self.state = state
        self.ref_offset_s = ref_offset_s
        self.t = 0.0
        self.ticks = 0
        self.ready = self.stopping_sent = False
        wd = self.notifier.watchdog_s
        self.wd_every = wd / 4 if wd else None
        self.state_every = cfg.state.every_s if state is not None else 0.0
        self._next_wd = self._next_status = 0.0
        self._next_state = time.monotonic() + self.state_every
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._helper = threading.Thread(target=self._work, name="rigd-service", daemon=True)
        self._helper.start()

    # ---- control thread ------------------------------------------------------------------
    def __call__(self, t: float, ticks: int) -> None:
        """Loop.service, at most every EVERY_S of wall time: due work only."""
        self.t, self.ticks = t, ticks
        now = time.monotonic()
        n = self.notifier
        if not self.ready:
            self.ready = True
            n.send(ready="1", status=self.status(t))
            self._next_status = now + STATUS_S
        if self.loop.stop_requested is not None:
            self.stopping(self.loop.stop_requested)
        if self.wd_every is not None and now >= self._next_wd and not self.stopping_sent:
            self._next_wd = now + self.wd_every
            n.send(watchdog="1")
        if now >= self._next_status and not self.stopping_sent:
            self._next_status = now + STATUS_S
            n.send(status=self.status(t))
        if self.state_every and now >= self._next_state and self.loop.law.closed_loop:
            self._next_state = now + self.state_every
            self.state.offer(self.snapshot(t), self.cfg)

    def snapshot(self, t: float) -> Snapshot:
        """The configured law's state (the one a resume restores into), even while the
        operator runs another (rigd ctl switch_controller: it waits with its state)."""
        c = self.controls
        ctrl = c.laws.get(self.cfg.controller.kind) if c is not None else None
        return Snapshot.of(self.loop.law, t, self.ref_offset_s, ctrl)

    def status(self, t: float) -> str:
        """One line for `systemctl status`."""
        loop, res = self.loop, self.loop.result
        law = loop.law
        phase = f"closed loop ({law.controller.kind})" if law.closed_loop else "open loop"
        sup = loop.supervisor
        if sup is not None and getattr(sup, "state", "running") != "running":
            phase += f", safety {sup.state}"
        line = f"t = {t:.1f} s, {phase}, {self.ticks} ticks, {res.late_ticks} late"
        if self.state is not None and self.state.written:
            line += f", state saved {(time.time_ns() - self.state.last_ns) * 1e-9:.0f} s ago"
        return line

    # ---- any thread ----------------------------------------------------------------------
    def later(self, job: Callable[[], None]) -> None:
        """Run job on the helper thread (a signal handler must not do the work itself)."""
        self._jobs.put(job)

    def reload(self, load: Callable[[], Config], sinks: list) -> None:
        """SIGHUP (rigd.service.reload), on the helper thread."""
        reload(self, load, sinks)

    def print_summary(self) -> None:
        """SIGUSR2: the summary so far (the API's `summary`), on stderr (the journal, under
        systemd)."""
        if self.controls is not None:
            say(render(self.controls.summary()))

    def stopping(self, why: str) -> None:
        """STOPPING=1, once: systemd stops expecting WATCHDOG=1 and times the stop instead."""
        if not self.stopping_sent:
            self.stopping_sent = True
            self.notifier.send(stopping="1", status=f"stopping: {why}")

    def close(self, final: bool) -> None:
        """The run is over: the last state (if the loop closed), the helper thread ended;
        within CLOSE_S (a job still running on the helper thread is left to the exit)."""
        self._jobs.put(None)
        self._helper.join(CLOSE_S / 2)
        if self.state is not None:
            t = self.loop.result.rig_time_s or self.t
            last = (self.snapshot(t), self.cfg) if final and self.loop.law.closed_loop else None
            self.state.close(last, CLOSE_S / 2)
        self.notifier.close()

    def _work(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            try:
                job()
            except Exception as exc:  # noqa: BLE001 - a failed job is an event, not a crash
                self.loop.event(self.t, "warning", "service_job_failed",
                                f"{type(exc).__name__}: {exc}")


class Resume:
    """What start-up decided about the state file, before any hardware is touched."""

    def __init__(self, body: dict | None, path: str,
                 note: tuple[str, str, str] | None = None) -> None:
        self.body, self.path, self.note = body, path, note  # note: (severity, code, message)


def prepare(cfg: Config) -> Resume:
    """[state] resume: load and check the state file against this config (a fresh law takes it
    on trial), so a refusal ends the run before the rig is touched. StateError when it is
    refused and [state] on_invalid = "refuse"; no file at all is a fresh start, said."""
    from .. import build
    from .state import NoState, StateError, load, restore

    path = cfg.state.file(cfg.log.dir)
    if not cfg.state.resume:
        return Resume(None, path)
    try:
        body = load(path, cfg)
        restore(build.law(cfg), body, cfg, path)
    except NoState as exc:  # the service's first start: --resume is in its unit
        return Resume(None, path, ("info", "state_none", f"{exc}; starting fresh"))
    except StateError as exc:
        if cfg.state.on_invalid == "refuse":
            raise
        return Resume(None, path, ("warning", "state_refused",
                                   f"{exc}; starting fresh ([state] on_invalid = \"fresh\")"))
    return Resume(body, path)


def log_dir(cfg: Config) -> Path:
    """The directory that holds the run's log (its file, or a split log's directory)."""
    return Path(cfg.log.path).parent if cfg.log.path else Path(cfg.log.dir)


def claim(cfg: Config) -> tuple[DirLock | None, list[dict]]:
    """The daemon's lock on its log directory (rigd.service.dirlock) and the live daemons
    already logging there; (None, []) without a log. DirLockError if one of them writes this
    run's log file or state file."""
    from .dirlock import claim as claim_dir

    if not cfg.log.enabled:
        return None, []
    state = cfg.state.file(cfg.log.dir) if cfg.state.every_s > 0 else ""
    return claim_dir(log_dir(cfg), cfg.log.path, state)


def attach(cfg: Config, loop: LoopParts, resume: Resume, log_path=None,
           controls: Controls | None = None, live: list | None = None) -> Service:
    """The service part of a run: the resumed state put in place, the predecessor's log looked
    at (and `live`, the other daemons logging beside this one, said), the notifier and the
    state writer: the Loop's service, built from its parts before the Loop. `controls`: the
    loop's command path (the daemon's reload and summary take it)."""
    from ..api.transfer import shifted
    from . import predecessor
    from .dirlock import who
    from .state import restore

    offset = 0.0
    if resume.note:
        loop.event(0.0, *resume.note)
    if resume.body is not None:
        b = resume.body
        restore(loop.law, b, cfg, resume.path)
        offset = float(b["ref_time_s"])
        loop.refs[:] = [shifted(r, -offset) for r in loop.refs]  # r(t + offset)
        loop.event(0.0, "info", "resumed",
                   f"resumed from {resume.path} (written {_ago(b['written_ns'])} ago at rig "
                   f"time {b['rig_time_s']:.3f} s of run {b['run']}): {b['controller']['kind']} "
                   f"state {b['controller']['state']}, references from t = {offset:.3f} s; "
                   f"closed loop from the first reading that passes the checks")
    for h in live or ():
        loop.event(0.0, "warning", "log_dir_shared", f"another daemon, {who(h)}, is logging "
                   f"in {shown(log_dir(cfg))} too (to {shown(h.get('log') or '?')}): a live "
                   f"run, not a crashed one")
    if cfg.log.enabled:
        crash = predecessor.check(log_dir(cfg), log_path)
        if crash:
            loop.event(0.0, "warning", "predecessor_crashed", crash)
    writer = None
    if cfg.state.every_s > 0:
        writer = StateWriter(resume.path, str(log_path or ""), loop.event)
        writer.start()
    svc = Service(cfg, loop, Notifier(), writer, offset)
    svc.controls = controls
    if controls is not None:
        controls.ref_offset_s = offset
    if svc.notifier.error:
        loop.event(0.0, "warning", "notify_failed", svc.notifier.error)
    return svc


def _ago(ns: int) -> str:
    s = max(0.0, (time.time_ns() - ns) * 1e-9)
    return f"{s:.1f} s" if s < 120 else f"{s / 60:.1f} min" if s < 7200 else f"{s / 3600:.1f} h"
