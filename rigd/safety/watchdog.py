"""The loop's watchdog: a driver call that does not return within watchdog_s is a link fault,
on every clock.

A blocked call cannot be cancelled from Python in general, so the watchdog does three things
from its own thread, in this order:
1. zeroes the pumps: driver.safe_state() on a helper thread, given watchdog_s (it may block on
   the same wedged link; then the pumps cannot be confirmed at 0 V, and the event says so);
2. interrupts the control thread: SIGUSR1 to the main thread (signal.pthread_kill) wakes a
   blocking system call with EINTR, and the loop's handler raises LinkHung there, which the
   loop ends as `driver_timeout` (exit 3) and logs with a final 0 V sample;
3. if the control thread has not taken the interrupt within watchdog_s (a C call that masks
   the signal or retries on EINTR), calls `hard_exit` (the daemon's last resort: the event,
   the sinks closed against their deadline, exit 3).
Why not driver calls on a worker thread with a timeout: a thread hand-off costs a few
microseconds per call, about the whole compiled tick; this costs the tick two C stores.

The loop marks its ticks in `beat`, a two-slot int64 array: beat[0] = perf_counter_ns at the
start of the tick's driver stretch (driver.read), beat[1] = at its end (after driver.write). A
stretch is open while beat[0] > beat[1]; the thread sleeps until the open stretch's deadline, so it
wakes about once per watchdog_s and fires within a few ms of it (the bound measured by
tests/support/chaos.py: the time from a blocked call to 0 V is watchdog_s plus scheduling latency).
"""

from __future__ import annotations

import os
import signal
from array import array
import sys
import threading
import time
from typing import Callable

from rigd.drivers.base import Driver

from ..runtime.boundary import bounded, describe
from ..errors import RigdInterrupt

INTERRUPT = signal.SIGUSR1  # the watchdog -> control thread interrupt (its handler: the loop)
LATE_NS = 50_000_000  # woken this much later than asked: the process was stopped or starved,
CONFIRM_S = 0.01  # so a stale stretch is looked at once more after this (after a SIGCONT
# both threads wake at once, and the loop may just be finishing its stretch)


class LinkHung(RigdInterrupt):
    """Raised in the control thread by the watchdog's interrupt (a BaseException, so a driver's
    `except Exception` around its I/O cannot swallow it)."""


def new_beat() -> array:
    """[stretch start ns, stretch end ns] (perf_counter_ns), written by the loop each tick: a C
    array, so the compiled loop stores its two ints as C (no int object a store)."""
    return array("q", [0, 0])


class Watchdog(threading.Thread):
    """Watches the loop's beat; on a stretch older than timeout_s, zeroes the pumps, then
    interrupts the control thread (see the module doc)."""

    def __init__(self, beat: array, driver: Driver, timeout_s: float,
                 interrupt: Callable[[], None] | None = None,
                 hard_exit: Callable[[str], None] | None = None,
                 loop_thread: threading.Thread | None = None) -> None:
        super().__init__(name="rigd-watchdog", daemon=True)
        self.beat, self.driver, self.timeout_s = beat, driver, timeout_s
        self._interrupt, self._hard_exit = interrupt, hard_exit
        self._halt = threading.Event()
        self.message: str | None = None  # why it fired (read by the loop's handler)
        self.zeroed: bool | None = None  # safe_state returned (None: not fired)
        self.acked = threading.Event()  # the loop took the interrupt
        self._loop = (loop_thread or threading.main_thread()).ident

    def run(self) -> None:
        limit = int(self.timeout_s * 1e9)
        beat, wait, now_f = self.beat, self._halt.wait, time.perf_counter_ns
        late = False
        while True:
            start, end = beat[0], beat[1]
            now = now_f()
            if start > end and now - start >= limit:  # an open stretch past its deadline
                if not late:
                    self._fire(now - start)
                    return
                late = False
                if wait(CONFIRM_S):
                    return
                continue
            # an open stretch: sleep to its deadline; none: no deadline can fall earlier than
            # one timeout_s from now
            due = start + limit if start > end else now + limit
            if wait(max(due - now, 1_000_000) * 1e-9):
                return
            late = now_f() - due > LATE_NS

    def _fire(self, age_ns: int) -> None:
        where = self._where()
        head = (f"{describe(self.driver)} did not return within {self.timeout_s:g} s "
                f"({age_ns * 1e-9:.2f} s{where}); a link fault")
        done, exc = bounded(self.driver.safe_state, self.timeout_s, "safe-state")
        self.zeroed = done and exc is None
        if self.zeroed:
            tail = "pumps zeroed by the watchdog"
        elif done:
            tail = f"safe_state() raised {type(exc).__name__}: {exc}"
        else:
            tail = (f"safe_state() did not return within {self.timeout_s:g} s either: the "
                    f"pumps could not be confirmed at 0 V")
        self.message = f"{head}; {tail}"
        if self._interrupt is not None:
            self._interrupt()
            if self.acked.wait(self.timeout_s) or self._halt.is_set():
                return
        if self._hard_exit is not None:
            self._hard_exit(f"{self.message}; the control thread did not come back within "
                            f"{self.timeout_s:g} s of the interrupt")

    def _where(self) -> str:
        """Where the control thread is: its innermost frame, and the outermost frame of one of
        the driver's own methods (the call the loop made), where those are Python frames."""
        frame = sys._current_frames().get(self._loop)
        if frame is None:
            return ""
        methods = {getattr(fn, "__code__", None): name for klass in type(self.driver).__mro__
                   for name, fn in vars(klass).items()}
        call, f = None, frame
        while f is not None:
            if f.f_code in methods:
                call = methods[f.f_code]
            f = f.f_back
        at = (f", blocked at {os.path.basename(frame.f_code.co_filename)}:{frame.f_lineno} "
              f"in {frame.f_code.co_name}()")
        return f" in {call}(){at}" if call is not None else at

    def halt(self) -> None:
        self._halt.set()
        if self is not threading.current_thread():
            self.join(timeout=1.0)


def interrupter(thread: threading.Thread) -> Callable[[], None]:
    """How to interrupt the loop's thread: the main thread gets INTERRUPT (it wakes a blocked
    system call; the loop's handler raises LinkHung); any other thread gets LinkHung as an
    asynchronous exception, raised when it next runs Python code (a blocked call first
    returns)."""
    if thread is threading.main_thread():
        def interrupt() -> None:
            signal.pthread_kill(thread.ident, INTERRUPT)
    else:
        import ctypes

        def interrupt() -> None:
            ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread.ident),
                                                       ctypes.py_object(LinkHung))
    return interrupt
