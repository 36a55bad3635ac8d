"""The queue machinery every sink shares, and the one place that builds sinks from config.

Control thread: `submit(record)` appends the tuple to a list; every `batch` records, or once
`batch_s` of wall time has passed since the last hand-over, the list goes onto a bounded queue
as one item (a queue operation per tick would cost more than the record itself). A worker
thread drains the queue. Policy when the queue is full:
- wall clock: the batch is dropped, counted, and the first drop is logged as an event; the
  tick never waits;
- virtual clock: there is no deadline and dropping would corrupt an offline result, so the
  control thread waits for the worker (back-pressure), but never for a stalled one: a worker
  stuck on one item for `stall_s` (a stopped or hung log writer) fails the sink, which then
  drops and counts like a full queue.
Events go through the same queue, after the samples buffered before them (an event from the
control thread hands its buffer over first), so a run's last events follow its last sample
in the log. A worker that fails reports one error event and keeps draining, so a dead sink
never stops control. close() has a deadline: a worker that has not finished by then is
abandoned, with an error event that counts the samples it never wrote.
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Callable

from ..record import fields

Report = Callable[[float, str, str, str], None]  # (t, severity, code, message): Loop.event


class SinkError(Exception):
    """A sink that cannot start (e.g. an unwritable log path); the message is for the user."""


class QueueSink:
    """Base of the MCAP and Rerun sinks: batches records off the control tick."""

    name = "sink"

    def __init__(self, n_tanks: int, virtual: bool, batch: int | None = None,
                 batch_s: float = 0.1, queue_batches: int = 64, stall_s: float = 2.0) -> None:
        if batch is None:  # wall clock: a batch every batch_s; virtual: every 1024 ticks
            batch = 1024 if virtual else 4096
        self.fields = fields(n_tanks)
        self._wall = self.fields.index("wall_ns")
        self._t = self.fields.index("t")
        self.virtual = virtual
        self._batch, self._batch_ns = batch, int(batch_s * 1e9)
        self._buf: list[tuple] = []
        self._due = 0
        self._q: queue.Queue = queue.Queue(maxsize=queue_batches)
        self._report: Report | None = None
        self._thread: threading.Thread | None = None
        self.records = 0  # handed to the worker
        self.dropped = 0  # records lost to a full queue (wall clock) or a stalled worker
        self.dropped_events = 0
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
        self._deadline = float("inf")  # closing: monotonic s by which the worker must be done
        self._abort: Callable[[], bool] | None = None
        self._abandoned = False

    # ---- control thread ------------------------------------------------------------------
    def submit(self, record: tuple) -> None:
        buf = self._buf
        buf.append(record)
        if len(buf) >= self._batch or record[self._wall] >= self._due:
            self._push(record)

    def _push(self, last: tuple | None = None) -> None:
        """Queue the buffered batch; `last` is its newest record (None when closing)."""
        batch, self._buf = self._buf, []
        if not batch:
            return
        if last is not None:
            self._due = last[self._wall] + self._batch_ns
            self.last_t = last[self._t]
        if self._put(("s", batch)):
            self.records += len(batch)
            return
        first = self.dropped == 0
        self.dropped += len(batch)
        if first:
            self.say("warning", f"{self.name}_queue_full",
                     f"{self.name} sink queue full: {len(batch)} samples dropped "
                     f"(counted; the total is logged at the end of the run)")

    def _put(self, item: tuple) -> bool:
        """Queue item: on the wall clock at once or not at all; on the virtual clock or when
        closing, waiting for the worker, but not for a stalled one, nor past the deadline."""
        if not (self.virtual or self._closing):
            try:
                self._q.put_nowait(item)
                return True
            except queue.Full:
                return False
        while not self._stalled:
            try:
                self._q.put(item, timeout=0.05)
                return True
            except queue.Full:
                if self.check_stall() or (self._closing and (
                        time.monotonic() >= self._deadline
                        or (self._abort is not None and self._abort()))):
                    break
        return False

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
        the buffered samples go first, so the event follows them in the log."""
        if threading.current_thread() is self._thread:
            # the worker's own event (its sink's trouble, the disk guard): written at once, in
            # order with what it is writing, never queued behind itself (waiting on its own
            # full queue would deadlock, dropping it would lose the one event that says why)
            if self.failed is None and not self._ending:  # not after the log's end
                try:
                    self.write_event(t, severity, code, message)
                except Exception as exc:  # noqa: BLE001
                    self._fail(exc)
            else:
                self.dropped_events += 1
            return
        item = ("e", (t, severity, code, message))
        if threading.get_ident() == self._owner:
            self._push()
        if not self._put(item):
            self.dropped_events += 1

    def call(self, fn: Callable[[], None]) -> bool:
        """Run fn on the worker thread, in order with the records before it (a live retune,
        from the control thread: queued as a batch is, so on the wall clock it never waits);
        False when the queue would not take it."""
        if threading.get_ident() == self._owner:
            self._push()
        return self._put(("c", fn))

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
        self._deadline, self._abort = time.monotonic() + timeout_s, abort
        self._closing = True  # the run is over: no deadline left to protect, so wait
        self._push()
        if self.dropped:
            self.say("warning", f"{self.name}_dropped", f"{self.name} sink dropped "
                     f"{self.dropped} samples and {self.dropped_events} events to a full queue")
        if self.failed is not None and self.records > self.sent:
            self.say("error", f"{self.name}_lost", f"{self.name} sink failed ({self.failed}): "
                     f"{self.records - self.sent} of {self.records} samples never written")
        if self._thread is None:
            return True
        self._put(("x", None))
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
            kind, item = self._q.get()
            if kind == "x":
                break
            if self.failed is not None:
                continue  # keep draining so the control thread never blocks on a dead sink
            self._sign = self.consumer_progress()  # where a stall window would start
            self._busy_ns = self._sign_ns = time.monotonic_ns()
            try:
                if kind == "s":
                    self.write_samples(item)
                    self.sent += len(item)
                elif kind == "c":
                    item()
                else:
                    self.write_event(*item)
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
