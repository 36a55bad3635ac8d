"""The queue machinery every sink shares, and the one place that builds sinks from config.

Control thread: `submit(record)` appends the tuple to a list; every `batch` records, or once
`batch_s` of wall time has passed since the last hand-over, the list goes onto a bounded queue
as one item (a queue operation per tick would cost more than the record itself). A worker
thread drains the queue. Policy when the queue is full:
- wall clock: the batch is dropped, counted, and the first drop is logged as an event; the
  tick never waits;
- virtual clock: there is no deadline and dropping would corrupt an offline result, so the
  control thread waits for the worker (back-pressure).
Events go through the same queue. A worker that fails reports one error event and keeps
draining, so a dead sink never stops control.
"""

from __future__ import annotations

import queue
import threading
from typing import Callable

from ..record import fields

Report = Callable[[float, str, str, str], None]  # (t, severity, code, message): Loop.event


class SinkError(Exception):
    """A sink that cannot start (e.g. an unwritable log path); the message is for the user."""


class QueueSink:
    """Base of the MCAP and Rerun sinks: batches records off the control tick."""

    name = "sink"

    def __init__(self, n_tanks: int, virtual: bool, batch: int | None = None,
                 batch_s: float = 0.1, queue_batches: int = 64) -> None:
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
        self.dropped = 0  # records lost to a full queue (wall clock only)
        self.dropped_events = 0
        self.failed: str | None = None
        self.last_t = 0.0
        self._closing = False
        self._ending = False  # the worker is in close_worker: its own events are not written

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
        try:
            if self.virtual or self._closing:  # no deadline to protect: wait, lose nothing
                self._q.put(("s", batch))
            else:
                self._q.put_nowait(("s", batch))
            self.records += len(batch)
        except queue.Full:
            first = self.dropped == 0
            self.dropped += len(batch)
            if first:
                self.say("warning", f"{self.name}_queue_full",
                         f"{self.name} sink queue full: {len(batch)} samples dropped "
                         f"(counted; the total is logged at the end of the run)")

    def event(self, t: float, severity: str, code: str, message: str) -> None:
        """Thread-safe: the loop and the workers both report events."""
        if threading.current_thread() is self._thread:
            # the worker's own event (its sink's trouble, the disk guard): written at once, never
            # queued behind itself (waiting on its own full queue would deadlock, dropping it
            # would lose the one event that says why)
            if self.failed is None and not self._ending:  # not after the log's end
                try:
                    self.write_event(t, severity, code, message)
                except Exception as exc:  # noqa: BLE001
                    self._fail(exc)
            return
        item = ("e", (t, severity, code, message))
        if self.virtual or self._closing:
            self._q.put(item)
            return
        try:
            self._q.put_nowait(item)
        except queue.Full:
            self.dropped_events += 1

    def call(self, fn: Callable[[], None]) -> None:
        """Run fn on the worker thread, in order with the records before it (a live retune)."""
        self._q.put(("c", fn))

    # ---- lifecycle -----------------------------------------------------------------------
    def start(self, report: Report | None) -> None:
        """Start the worker; `report` routes the sink's own events into the run's events."""
        self._report = report
        self._thread = threading.Thread(target=self._work, name=f"rigd-{self.name}",
                                        daemon=True)
        self._thread.start()

    def close(self, timeout_s: float = 30.0) -> None:
        """Hand over what is buffered, report losses, stop the worker and wait for it."""
        self._closing = True  # the run is over: no deadline left to protect, so wait
        self._push()
        if self.dropped:
            self.say("warning", f"{self.name}_dropped", f"{self.name} sink dropped "
                     f"{self.dropped} samples and {self.dropped_events} events to a full queue")
        if self._thread is None:
            return
        try:
            self._q.put(("x", None), timeout=timeout_s)
        except queue.Full:
            pass
        self._thread.join(timeout_s)

    def _work(self) -> None:
        try:
            self.open_worker()
        except Exception as exc:  # noqa: BLE001 - reported, and the run goes on
            self._fail(exc)
        while True:
            kind, item = self._q.get()
            if kind == "x":
                break
            if self.failed is not None:
                continue  # keep draining so the control thread never blocks on a dead sink
            try:
                if kind == "s":
                    self.write_samples(item)
                elif kind == "c":
                    item()
                else:
                    self.write_event(*item)
            except Exception as exc:  # noqa: BLE001
                self._fail(exc)
        self._ending = True
        try:
            self.close_worker()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def say(self, severity: str, code: str, message: str) -> None:
        """Report one of the sink's own events into the run (from any thread)."""
        if self._report is not None:
            self._report(self.last_t, severity, code, message)

    def _fail(self, exc: BaseException) -> None:
        if self.failed is not None:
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


def close_all(sinks: list[QueueSink]) -> None:
    """Close in reverse order, so the MCAP log (first) still records the others' last events."""
    for s in reversed(sinks):
        s.close()


def log_only(sinks: list[QueueSink], severity: str, code: str, message: str) -> None:
    """A run that ends before its first tick (e.g. the driver cannot open): log why, close."""
    for s in sinks:
        s.start(None)
        s.event(0.0, severity, code, message)
    close_all(sinks)
