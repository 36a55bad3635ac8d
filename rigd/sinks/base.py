"""The queue machinery every sink shares, and the one place that builds sinks from config.

Control thread: `submit(record)` appends the record to a list, `event()` appends the event to
the same batch, marked with its place among the samples; every `batch` records, or once
`batch_s` of wall time has passed since the last hand-over, or once the batch holds a quarter
of the queue's bytes, the batch goes onto the queue as one item (a queue operation per tick,
or per event, would cost more than the record itself). The queue is bounded by **bytes**, not
items: a burst of 10,000 events is a batch or a few of their size. A worker thread drains it,
writing each batch's samples and events in the order they came. Policy when the queue is full:
- wall clock: samples are dropped first: a batch that does not fit goes as its events alone,
  which may use half the reserve below; what is dropped is counted (samples and events), and
  the next batch that gets through carries a `<name>_dropped` warning event saying how many
  since when (at most one a second, and a last one at close), so the log itself says what it
  lost; the tick never waits;
- virtual clock: there is no deadline and dropping would corrupt an offline result, so the
  control thread waits for the worker (back-pressure), but never for a stalled one: a worker
  stuck on one item for `stall_s` (a stopped or hung log writer) fails the sink, which then
  drops and counts like a full queue.
A stop (`stopping()`: the stop's events, the ramp to 0 V) has room reserved beyond the bound;
the loop's way out (`way_out()`: its thread's last sample, the pumps at 0 V, and every event
after it) has the reserve too and, where even that is full, waits for the worker until a
deadline (`way_out_s`, [safety] shutdown_s, which close() keeps too) or a second
signal, so the log's last sample is the safe one and its ending events follow it; the newest
record, if a full queue dropped it, is queued again there.
Events from other threads are queued at once as their own item; the worker's own events are
written at once. A worker that fails reports one error event and keeps draining, so a dead sink
never stops control. close() has a deadline: a worker that has not finished by then is
abandoned, with an error event that counts the samples it never wrote.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Callable

from ..runtime.record import fields
from ..errors import RigdError

Report = Callable[[float, str, str, str], None]  # (t, severity, code, message): Loop.event
QUEUE_BYTES = 8 << 20  # a sink's queue, unless it is given another bound
RESERVE_BYTES = 1 << 20  # beyond it, for the way out: the safe sample and the ending events
# On the virtual clock the loop waits for the worker anyway (back-pressure), so a long queue
# gains nothing and only lengthens the drain at the way out: on a CPU-starved machine the
# writer could not empty 16 MB within safety.shutdown_s and the log was abandoned
VIRTUAL_QUEUE_BYTES = 1 << 20
EVENT_BYTES = 64  # an event's bytes besides its strings (times, lengths, framing)
REPORT_S = 1.0  # at most one <name>_dropped event a second while batches are dropped


class SinkError(RigdError):
    """A sink that cannot start (e.g. an unwritable log path); the message is for the user."""


def event_bytes(severity: str, code: str, message: str) -> int:
    """What an event costs in a queue: its strings and framing (a bound, not an exact size)."""
    return EVENT_BYTES + len(severity) + len(code) + 4 * len(message)


def _events_only(kind: str, item: object) -> bool:
    return kind == "b" and not item[0]  # type: ignore[index]


class QueueSink:
    """Base of the MCAP and Rerun sinks: batches records off the control tick."""

    name = "sink"

    def __init__(self, n_tanks: int, virtual: bool, batch: int | None = None,
                 batch_s: float = 0.1, queue_bytes: int = QUEUE_BYTES, stall_s: float = 2.0,
                 reserve_bytes: int = RESERVE_BYTES, rec_bytes: int = 0,
                 way_out_s: float = 10.0) -> None:
        """queue_bytes bounds the queue; rec_bytes is a record's size in it (0: 8 per
        field); way_out_s bounds the way out's waits and close ([safety] shutdown_s)."""
        if batch is None:  # wall clock: a batch every batch_s; virtual: every 1024 ticks
            batch = 1024 if virtual else 4096
        self.fields = fields(n_tanks)
        self._wall = self.fields.index("wall_ns")
        self._t = self.fields.index("t")
        self.virtual = virtual
        self._rec_bytes = rec_bytes or 8 * len(self.fields)
        if virtual:
            queue_bytes = min(queue_bytes, VIRTUAL_QUEUE_BYTES)
        self._limit, self._reserve = max(1, queue_bytes), reserve_bytes
        self._push_bytes = max(1, self._limit // 4)  # a batch is handed over at this size
        self._batch = max(1, min(batch, self._push_bytes // self._rec_bytes))
        self._batch_ns = int(batch_s * 1e9)
        self._buf: list = []
        self._evs: list[tuple[int, tuple]] = []  # (samples before it in _buf, event)
        self._ev_bytes = 0
        self._due = 0
        self._q: deque = deque()  # (kind, item, bytes)
        self._bytes = 0  # queued, not yet taken by the worker
        self._cv = threading.Condition()
        self._report: Report | None = None
        self._thread: threading.Thread | None = None
        self.records = 0  # handed to the worker
        self.dropped = 0  # records lost to a full queue (wall clock) or a stalled worker
        self.dropped_events = 0
        self._unsaid = [0, 0, 0.0]  # dropped samples, events not yet reported; since t
        self._next_report = 0.0  # monotonic s: the next <name>_dropped event may go
        self._lost_last = None  # the newest record, when a dropped batch held it
        self._out_tid = -1  # the thread on the way out: its items take the reserve
        self._waits = False  # and wait for room (way_out(): the pumps are at 0 V)
        self.failed: str | None = None
        self.last_t = 0.0
        self.sent = 0  # records the worker has written
        self._stall_ns = int(stall_s * 1e9)
        self._busy_ns = 0  # monotonic ns at which the worker took its current item (0: idle)
        self._stalled = False
        self._sign: object = None  # consumer_progress() when last seen changing
        self._sign_ns = 0
        self._owner: int | None = None  # the control thread (the one that started the sink)
        self._closing = False
        self._ending = False  # the worker is in close_worker: its own events are not written
        self._way_out_s = way_out_s
        self._deadline = float("inf")  # the way out: monotonic s by which all must be done
        self._sealed = False  # the worker's last item is queued
        self._abort: Callable[[], bool] | None = None
        self._abandoned = False
        self._saying = False  # a loss report is being made (it queues an event itself)

    # ---- control thread ------------------------------------------------------------------
    def submit(self, record: tuple) -> None:
        buf = self._buf
        buf.append(record)
        if len(buf) >= self._batch or record[self._wall] >= self._due:
            self._push(record)

    def _push(self, last: tuple | None = None) -> None:
        """Queue the buffered batch; `last` is its newest record (None when closing)."""
        if last is not None:
            self._due = last[self._wall] + self._batch_ns
            self.last_t = last[self._t]
        if self._unsaid[0] or self._unsaid[1]:
            self._say_losses(False)  # its event joins this batch, after its samples
        batch, evs, n_ev = self._buf, self._evs, self._ev_bytes
        if not (batch or evs):
            return
        self._buf, self._evs, self._ev_bytes = [], [], 0
        if self._put("b", (batch, evs), len(batch) * self._rec_bytes + n_ev):
            self.records += len(batch)
            if batch:
                self._lost_last = None
            return
        if batch:
            self._lost_last = batch[-1]
        if batch and evs and self._put("b", ([], [(0, ev) for _, ev in evs]), n_ev):
            self._lost(len(batch), 0)  # samples go first: the batch's events still fit
            return
        self._lost(len(batch), len(evs))

    def _lost(self, samples: int, events: int) -> None:
        """Count what a full queue (or a stalled worker) did not take (from any thread)."""
        with self._cv:
            self.dropped += samples
            self.dropped_events += events
            u = self._unsaid
            if not (u[0] or u[1]):
                u[2] = self.last_t
            u[0] += samples
            u[1] += events

    def _say_losses(self, final: bool) -> None:
        """The `<name>_dropped` warning: what was lost since the last one said so, into the
        run's events and, through this sink's next batch, into its own output."""
        now = time.monotonic()
        if self._saying or not (final or now >= self._next_report):
            return
        with self._cv:
            (n_s, n_e, since), self._unsaid = self._unsaid, [0, 0, 0.0]
        self._next_report = now + REPORT_S
        self._saying = True
        try:
            self.say("warning", f"{self.name}_dropped",
                     f"{self.name} sink queue full: {n_s} samples and {n_e} events dropped "
                     f"since t = {since:.3f} s ({self.dropped} samples and "
                     f"{self.dropped_events} events in all, counted)")
        finally:
            self._saying = False

    def _room(self, n: int, extra: int) -> bool:
        """The queue takes n more bytes, `extra` beyond its bound (an empty one takes any
        item, so none waits forever)."""
        return self._bytes + n <= self._limit + extra or not self._q

    def _put(self, kind: str, item: object, n: int) -> bool:
        """Queue an item of n bytes: on the wall clock at once or not at all; on the virtual
        clock or when closing, waiting for the worker, but not for a stalled one, nor past the
        deadline. The thread on its way out (way_out()) has the reserve besides, and waits;
        a batch of events alone has half the reserve (samples are dropped first)."""
        if self._sealed:  # after the end was queued: nothing more reaches the output
            return False
        reserved = threading.get_ident() == self._out_tid
        extra = self._reserve if reserved else self._reserve // 2 if _events_only(kind, item) \
            else 0
        if self._offer(kind, item, n, extra, 0.0):
            return True
        bounded = self._closing or (reserved and self._waits)  # against the deadline
        if not (self.virtual or bounded):
            return False
        while not self._stalled:
            if self._offer(kind, item, n, extra, 0.05):
                return True
            if self.check_stall() or (bounded and (
                    time.monotonic() >= self._deadline
                    or (self._abort is not None and self._abort()))):
                break
        return False

    def _offer(self, kind: str, item: object, n: int, extra: int, wait_s: float) -> bool:
        """Append the item if there is room, waiting up to wait_s for the worker to make
        some."""
        cv = self._cv
        with cv:
            if not self._room(n, extra) and wait_s > 0:
                cv.wait(wait_s)
            if not self._room(n, extra):
                return False
            self._q.append((kind, item, n))
            self._bytes += n
            cv.notify()
            return True

    def _take(self) -> tuple:
        """The worker's next item (waits for one)."""
        cv = self._cv
        with cv:
            while not self._q:
                cv.wait()
            kind, item, n = self._q.popleft()
            self._bytes -= n
            cv.notify_all()
        return kind, item

    def stopping(self) -> None:
        """A stop began on the calling thread (the loop's ramp to 0 V, or its safe tick at
        once): from now on its items (the stop's events, the ramp's samples) may use the
        reserve, without waiting: the pumps are not at 0 V yet."""
        self._out_tid = threading.get_ident()

    def way_out(self, abort: Callable[[], bool] | None = None) -> None:
        """The run's way out begins on the calling thread, the pumps at 0 V: from now on its
        items (the safe sample, the ending events, the sinks' last reports) use the reserve
        and, where even that is full, wait for the worker (no tick is left to delay), but not
        for a stalled one, not once abort() is true, and not past way_out_s from now, the
        deadline close() keeps too. The newest record, if a full queue dropped it, is queued
        again so the output ends with the run's last tick."""
        self.stopping()
        self._waits = True
        self._deadline = time.monotonic() + self._way_out_s
        self._abort = abort
        last = self._lost_last
        if last is not None and not self._buf:
            self._lost_last = None
            self._buf.append(last)
            self._evs = [(at + 1, ev) for at, ev in self._evs]
            self.dropped -= 1
            if self._unsaid[0]:
                self._unsaid[0] -= 1

    def check_stall(self) -> bool:
        """A worker on one item for stall_s while its consumer shows no sign of progress
        fails the sink (from any thread; a compare, until a write has waited stall_s)."""
        busy = self._busy_ns
        if not busy or self._stalled:
            return self._stalled
        now = time.monotonic_ns()
        if now - max(busy, self._sign_ns) <= self._stall_ns:
            return False
        sign = self.consumer_progress()  # only now: it may cost a system call
        if sign is not None and sign != self._sign:  # slow, not stuck: the window restarts
            self._sign, self._sign_ns = sign, now
            return False
        self._stalled = True
        self._fail(SinkError(f"{self.name} worker stalled: one write has waited over "
                             f"{self._stall_ns * 1e-9:g} s (stall_s) on a consumer that made "
                             f"no progress: stopped or hung"))
        return True

    def consumer_progress(self) -> object:
        """Something that changes while the worker's consumer makes progress (a slow consumer
        on a loaded machine is not a stalled one); None: nothing to tell, time alone
        decides."""
        return None

    def hand_over(self) -> None:
        """Queue the buffered samples now (the control thread, or one acting for it)."""
        self._push()

    def event(self, t: float, severity: str, code: str, message: str) -> None:
        """Thread-safe: the loop and the workers both report events. From the control thread
        (or the one on the way out) it joins the batch, after the samples buffered before it;
        from any other thread it is queued at once, as its own item."""
        if threading.current_thread() is self._thread:
            # the worker's own event (its sink's trouble, the disk guard): written at once, in
            # order with what it is writing, never queued behind itself (waiting on its own
            # full queue would deadlock, dropping it would lose the one event that says why)
            if self._ending:
                return  # after the output's end (its counts written): the run's events say it
            if self.failed is None:
                try:
                    self.write_event(t, severity, code, message)
                except Exception as exc:  # noqa: BLE001
                    self._fail(exc)
            else:
                self.dropped_events += 1  # a failed sink: its mcap_failed event says why
            return
        ev = (t, severity, code, message)
        n = event_bytes(severity, code, message)
        me = threading.get_ident()
        if me == self._owner or me == self._out_tid:
            self._evs.append((len(self._buf), ev))
            self._ev_bytes += n
            if self._ev_bytes >= self._push_bytes:
                self._push()
            return
        if not self._put("b", ([], [(0, ev)]), n):
            self._lost(0, 1)

    def call(self, fn: Callable[[], None]) -> bool:
        """Run fn on the worker thread, in order with the records before it (a live retune,
        from the control thread: queued as a batch is, so on the wall clock it never waits);
        False when the queue would not take it."""
        if threading.get_ident() == self._owner:
            self._push()
        return self._put("c", fn, EVENT_BYTES)

    # ---- lifecycle -----------------------------------------------------------------------
    def start(self, report: Report | None) -> None:
        """Start the worker; `report` routes the sink's own events into the run's events."""
        self._report = report
        self._owner = threading.get_ident()
        self._thread = threading.Thread(target=self._work, name=f"rigd-{self.name}",
                                        daemon=True)
        self._thread.start()

    def close(self, timeout_s: float = 30.0, abort: Callable[[], bool] | None = None) -> bool:
        """Hand over what is buffered, report losses, stop the worker and wait for it, for at
        most timeout_s (less once abort() is true). False: the worker did not finish and is
        abandoned (an error event `<name>_abandoned` counts what it never wrote)."""
        # one deadline for the way out's waits and this one (way_out() may have set it)
        self._deadline = min(self._deadline, time.monotonic() + timeout_s)
        self._abort = abort
        self._closing = True  # the run is over: no deadline left to protect, so wait
        if self._out_tid == -1:
            self._out_tid = threading.get_ident()  # closing is a way out too
        self._push()
        if self._unsaid[0] or self._unsaid[1]:
            self._say_losses(True)
            self._push()
        if self.failed is not None and self.records > self.sent:
            self.say("error", f"{self.name}_lost", f"{self.name} sink failed ({self.failed}): "
                     f"{self.records - self.sent} of {self.records} samples never written")
            self._push()
        if self._thread is None:
            return True
        self._put("x", None, 0)
        self._sealed = True
        while (self._thread.is_alive() and time.monotonic() < self._deadline
               and not (abort is not None and abort()) and not self.check_stall()):
            self._thread.join(0.05)
        if not self._thread.is_alive():
            return True
        self._abandoned = True
        why = ("stalled" if self._stalled else f"still busy after {timeout_s:g} s"
               if time.monotonic() >= self._deadline else "cut short by a second signal")
        self.say("error", f"{self.name}_abandoned", f"{self.name} sink worker {why}: "
                 f"abandoned with {self.records - self.sent} of {self.records} samples not "
                 f"written")
        return False

    def _work(self) -> None:
        self._busy_ns = time.monotonic_ns()
        try:
            self.open_worker()
        except Exception as exc:  # noqa: BLE001 - reported, and the run goes on
            self._fail(exc)
        self._busy_ns = 0
        while not self._abandoned:
            kind, item = self._take()
            if kind == "x":
                break
            if self.failed is not None:
                continue  # keep draining so the control thread never blocks on a dead sink
            self._sign = self.consumer_progress()  # where a stall window would start
            self._busy_ns = self._sign_ns = time.monotonic_ns()
            try:
                if kind == "b":
                    self.write_batch(*item)
                    self.sent += len(item[0])
                else:
                    item()
            except Exception as exc:  # noqa: BLE001
                self._fail(exc)
            self._busy_ns = 0
        self._ending = True
        if self._abandoned:
            return
        self._busy_ns = time.monotonic_ns()
        try:
            self.close_worker()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)
        self._busy_ns = 0

    def say(self, severity: str, code: str, message: str) -> None:
        """Report one of the sink's own events into the run (from any thread)."""
        if self._report is not None:
            self._report(self.last_t, severity, code, message)

    def _fail(self, exc: BaseException) -> None:
        if self.failed is not None or self._abandoned:
            return
        self.failed = f"{type(exc).__name__}: {exc}"
        self.say("error", f"{self.name}_failed",
                 f"{self.name} sink stopped: {self.failed}; control goes on")

    # ---- worker thread (subclasses) ------------------------------------------------------
    def open_worker(self) -> None:
        """Connect / open, on the worker thread (may block: never on the control tick)."""

    def write_batch(self, samples: list, events: list[tuple[int, tuple]]) -> None:
        """A batch in order: each event after the samples that came before it."""
        i = 0
        for at, ev in events:
            if at > i:
                self.write_samples(samples[i:at])
                i = at
            self.write_event(*ev)
        if i < len(samples):
            self.write_samples(samples[i:] if i else samples)

    def write_samples(self, batch: list[tuple]) -> None:
        raise NotImplementedError

    def write_event(self, t: float, severity: str, code: str, message: str) -> None:
        """Events are optional for a sink."""

    def close_worker(self) -> None:
        """Flush and release, on the worker thread."""


def close_all(sinks: list[QueueSink], timeout_s: float = 30.0,
              abort: Callable[[], bool] | None = None) -> list[str]:
    """Close in reverse order, so the MCAP log (first) still records the others' last events,
    all within timeout_s: each sink but the log gets at most half of what is left. Returns the
    names of the sinks abandoned."""
    end = time.monotonic() + timeout_s
    out = []
    for i, s in enumerate(reversed(sinks)):
        left = max(0.0, end - time.monotonic())
        if not s.close(left if i == len(sinks) - 1 else left / 2, abort):
            out.append(s.name)
    return out


def log_only(sinks: list[QueueSink], severity: str, code: str, message: str,
             timeout_s: float = 30.0) -> list[str]:
    """A run that ends before its first tick (e.g. the driver cannot open): log why, close."""
    for s in sinks:
        s.start(None)
        s.event(0.0, severity, code, message)
    return close_all(sinks, timeout_s)
