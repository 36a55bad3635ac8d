"""Keeps the endpoint's heavy work out of the tick's way.

The tick is compiled: it holds the GIL from the moment its sleep ends (the wall clock's spin
window before a deadline) until it sleeps again. A thread that holds the GIL when the tick
wakes keeps it waiting until that thread blocks or sys.getswitchinterval() has passed. A
query's answer (`status`: build, encode, send, 50-230 us of Python) is often longer than the
spin window (200 us); so before it, and before a stream's samples, the endpoint's thread asks
the clock how long the tick sleeps yet, and with less than BUDGET_NS left it sleeps itself
(the GIL released) until just past the deadline, when it has the tick's whole slack. A command
is not held back: it is validated and queued in tens of us, which the spin window absorbs,
and waiting would make it miss its tick. The endpoint's thread waits at most a period and
AFTER_NS; the tick pays nothing.

Connections cost Python too (accept, a transport, a task, a close), and a churn of them, the
owner's or a stranger's, keeps the endpoint's event loop busy without a request: GatedSelector
puts the gate in the loop itself, before each round of callbacks, and takes at most
MAX_EVENTS ready sockets a round (epoll is level-triggered: the rest are there the next round),
so no round of a busy loop runs into the tick's spin window.
"""

from __future__ import annotations

import math
import select
import selectors
import time
from typing import Callable

BUDGET_NS = 400_000  # twice the longest request measured (status under load, python -m benchmarks api)
AFTER_NS = 50_000  # past the deadline: a 1 kHz tick's own work is 10-30 us


class TickGate:
    """gate(): return when there is room for BUDGET_NS of work before the tick next wakes."""

    def __init__(self, clock, sleep: Callable[[float], None] = time.sleep) -> None:
        self._sleep = sleep
        self._slack = getattr(clock, "slack_ns", None)  # a virtual clock has no deadlines
        self._spin = getattr(clock, "spin_ns", 0)
        self._cap = getattr(clock, "period_ns", 0) + AFTER_NS
        self.waits = 0  # how often the endpoint stepped aside (status says it)

    def __call__(self) -> None:
        if self._slack is None:
            return
        s = self._slack()
        if s >= BUDGET_NS:
            return
        self.waits += 1
        self._sleep(min(max(s + self._spin, 0) + AFTER_NS, self._cap) * 1e-9)


MAX_EVENTS = 4  # ready sockets per round of the endpoint's loop: each 10-100 us of callbacks


class GatedSelector(selectors.EpollSelector):
    """The endpoint's event loop selector: at most MAX_EVENTS a round, each round begun with
    room before the tick (module doc)."""

    def __init__(self, gate: Callable[[], None]) -> None:
        super().__init__()
        self._gate = gate

    def select(self, timeout: float | None = None) -> list:
        wait = -1 if timeout is None else (0 if timeout <= 0 else math.ceil(timeout * 1e3) * 1e-3)
        try:
            got = self._selector.poll(wait, MAX_EVENTS)
        except InterruptedError:
            got = []
        self._gate()
        ready = []
        for fd, ev in got:
            key = self.get_map().get(fd)
            if key is not None:
                mask = ((selectors.EVENT_WRITE if ev & ~select.EPOLLIN else 0)
                        | (selectors.EVENT_READ if ev & ~select.EPOLLOUT else 0))
                ready.append((key, mask & key.events))
        return ready
