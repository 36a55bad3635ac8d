"""Real-time settings of the daemon's process, applied for a run and undone after it.

- timer slack (prctl PR_SET_TIMERSLACK): the kernel may fire a sleep up to 50 us late by
  default, which eats the spin window; 1 ns makes sleeps as punctual as the kernel can;
- SCHED_FIFO priority (every thread of the process; the endpoint's then steps one below,
  rigd.api.server.below_the_tick), CPU affinity and mlockall: optional,
  each applied where the process is permitted and otherwise reported as a warning event (the
  run goes on without it);
- the interpreter's switch interval: a sink thread holding the GIL keeps the tick waiting up
  to this long (Python's default is 5 ms);
- the garbage collector kept off the tick: after start-up's full collection automatic
  collection is off and the run collects only the young generation, so what was alive at
  start-up is never scanned in the run. It does so at chosen moments: in a tick's slack (the
  clock's idle hook), at most every `every_s` and only when the slack is at least
  `budget_us`. A full collection runs after the run.

Everything is applied only for wall and device clocks except the gc policy (the virtual clock
gains from it too). Nothing here runs on the tick except GcPolicy.idle, which costs a compare
when there is nothing to do.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from .timing import Histogram

PR_SET_TIMERSLACK, PR_GET_TIMERSLACK = 29, 30
MCL_CURRENT, MCL_FUTURE = 1, 2


@dataclass(frozen=True)
class RtSettings:
    timer_slack_ns: int = 1  # 0 = leave the kernel's default
    priority: int = 0  # SCHED_FIFO priority 1..99, 0 = normal scheduling
    cpus: tuple[int, ...] = ()  # CPU affinity, () = any
    mlock: bool = False
    gc: str = "freeze"  # "freeze" | "normal"
    gc_every_s: float = 1.0
    gc_budget_us: float = 300.0
    switch_interval_us: float = 0.0  # sys.setswitchinterval, 0 = leave Python's (5 ms)

    @classmethod
    def from_loop(cls, lp: Any) -> "RtSettings":
        """From the [loop] section of the config."""
        return cls(lp.timer_slack_ns, lp.priority, tuple(lp.cpus), lp.mlock, lp.gc,
                   lp.gc_every_s, lp.gc_budget_us, lp.switch_interval_us)


class GcPolicy:
    """Collections of the young generation at chosen moments: idle(now_ns, budget_ns) is the
    clocks' slack hook. gc.collect(0), the young generation alone on every Python: on 3.14's
    incremental collector gc.collect(1) also scans an increment of the old generation, which
    holds everything alive at start-up."""

    def __init__(self, every_s: float, budget_us: float,
                 collect: Callable[[int], int] = gc.collect,
                 time_ns: Callable[[], int] = time.perf_counter_ns) -> None:
        self.every_ns, self.budget_ns = int(every_s * 1e9), int(budget_us * 1e3)
        self._collect, self._time_ns = collect, time_ns
        self._next = 0  # now_ns after which the next collection is due
        self.durations = Histogram()  # what each collection cost [us]

    def idle(self, now_ns: int, budget_ns: int) -> None:
        if now_ns < self._next or budget_ns < self.budget_ns:
            return
        self._next = now_ns + self.every_ns
        c0 = self._time_ns()
        self._collect(0)  # the young generation; its survivors are not scanned again
        self.durations.add((self._time_ns() - c0) * 1e-3)

    def report(self) -> dict[str, float]:
        d = self.durations
        return {"collections": d.n, "p50_us": d.percentile(50), "max_us": d.max_us}


def _locked_kb() -> int:
    """The process's locked memory [kB] (VmLck in /proc/self/status; 0 where it is not said)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmLck:"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return 0


def _libc():
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


class Realtime:
    """Applies RtSettings; restore() undoes each change that was made. Warnings (a setting the
    process may not apply) are returned by apply() as (code, message) for the run's events."""

    def __init__(self, settings: RtSettings, wall: bool) -> None:
        self.s, self.wall = settings, wall
        self.gc_policy: GcPolicy | None = None
        self._undo: list[Callable[[], None]] = []
        self.applied: dict[str, Any] = {}

    def apply(self) -> list[tuple[str, str]]:
        warnings: list[tuple[str, str]] = []
        s = self.s
        if self.wall:
            if s.timer_slack_ns > 0:
                self._step(warnings, "timer_slack_ns", s.timer_slack_ns, self._timer_slack)
            if s.switch_interval_us > 0:  # how long the tick can wait for the GIL
                self._step(warnings, "switch_interval_us", s.switch_interval_us,
                           self._switch_interval)
            if s.cpus:
                self._step(warnings, "cpus", list(s.cpus), self._affinity)
            if s.priority > 0:
                self._step(warnings, "priority", s.priority, self._fifo)
            if s.mlock and (own := _locked_kb()) > 0:  # see _mlock
                warnings.append(("rt_mlock", f"loop.mlock = True not applied: the process has "
                                 f"{own} kB of memory locked of its own (VmLck); its locking "
                                 f"is left to it"))
            elif s.mlock:
                self._step(warnings, "mlock", True, self._mlock)
        if s.gc == "freeze":
            self._gc_freeze()
        return warnings

    def _step(self, warnings: list, key: str, value: Any, fn: Callable[[Any], None]) -> None:
        try:
            fn(value)
            self.applied[key] = value
        except OSError as exc:
            warnings.append((f"rt_{key}", f"loop.{key} = {value!r} not applied: "
                             f"{os.strerror(exc.errno) if exc.errno else exc} (needs root or "
                             f"CAP_SYS_NICE / CAP_IPC_LOCK); running without it"))

    def _timer_slack(self, ns: int) -> None:
        libc = _libc()
        old = libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)
        if libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_TIMERSLACK)")
        if old > 0:
            self._undo.append(lambda: libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(old), 0, 0, 0))

    def _affinity(self, cpus: Sequence[int]) -> None:
        old = os.sched_getaffinity(0)
        os.sched_setaffinity(0, cpus)
        self._undo.append(lambda: os.sched_setaffinity(0, old))

    def _fifo(self, priority: int) -> None:
        """Every thread of the process, not only this one: a sink thread left at normal
        priority can be starved while it holds the GIL, and the control thread then waits on
        it (priority inversion). Threads started later inherit the policy."""
        tids = [int(t) for t in os.listdir("/proc/self/task")]
        old = [(tid, os.sched_getscheduler(tid), os.sched_getparam(tid)) for tid in tids]
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # this one first
        self._undo.append(lambda: [self._sched(t, p, q) for t, p, q in old])
        for tid in tids:
            self._sched(tid, os.SCHED_FIFO, os.sched_param(priority))

    @staticmethod
    def _sched(tid: int, policy: int, param) -> None:
        try:
            os.sched_setscheduler(tid, policy, param)
        except ProcessLookupError:  # the thread has ended
            pass

    def _switch_interval(self, us: float) -> None:
        old = sys.getswitchinterval()
        sys.setswitchinterval(us * 1e-6)
        self._undo.append(lambda: sys.setswitchinterval(old))

    def _mlock(self, _: bool) -> None:
        """Never where the process has locked memory of its own (a program running rigd's
        loop; apply() warns instead): munlockall after the run would unlock that too, and
        leaving mlockall's MCL_FUTURE on would lock all it maps later."""
        libc = _libc()
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
            raise OSError(ctypes.get_errno(), "mlockall")
        self._undo.append(libc.munlockall)

    def _gc_freeze(self) -> None:
        """Start-up's garbage collected, then no automatic collection: what is alive is old,
        and no collection of the run scans it (GcPolicy collects the young generation alone),
        as good as frozen. Not gc.freeze(): its undo, gc.unfreeze(), cannot tell
        the run's objects from what the process froze before the run (the config's models:
        rigd.config.frozen_import), and each later run in the process would then scan those
        as it starts, holding the GIL (22 ms a run, 59 ms on a loaded machine: benchmarks
        runs; more in a bigger process), long enough for an in-process device's frames to go
        stale."""
        was_enabled = gc.isenabled()
        gc.collect()
        gc.disable()
        self.gc_policy = GcPolicy(self.s.gc_every_s, self.s.gc_budget_us)
        self.applied["gc"] = "freeze"

        def undo() -> None:
            if was_enabled:
                gc.enable()
            gc.collect()
        self._undo.append(undo)

    def restore(self) -> None:
        """Undo in reverse order; never raises (it runs after the pumps are safe)."""
        while self._undo:
            try:
                self._undo.pop()()
            except OSError:
                pass

    def report(self) -> dict[str, Any]:
        """What the summary says about the run's real-time settings."""
        out: dict[str, Any] = {"applied": dict(self.applied)}
        if self.gc_policy is not None:
            out["gc"] = self.gc_policy.report()
        return out
