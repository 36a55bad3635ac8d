"""The sinks' queue policy: bounded by bytes; on the wall clock a full queue drops (samples
first) and counts, said in events, and never waits; the way out has room reserved, or waits
bounded by its deadline; on the virtual clock it applies back-pressure and loses nothing; a
failing sink reports once and never blocks control."""

import re
import threading
import time

from rigd.runtime.record import fields
from rigd.sinks.base import QueueSink


class Gate(QueueSink):
    """A sink whose worker waits on a gate, so the queue fills."""

    name = "gate"

    def __init__(self, virtual, fail=False, **kw):
        kw.setdefault("queue_bytes", 2 * 10 * 8 * len(fields(1)))
        super().__init__(1, virtual, batch=10, batch_s=1e9, **kw)
        self.gate = threading.Event()
        self.got: list[tuple] = []
        self.events: list[str] = []
        self.fail = fail

    def write_event(self, t, severity, code, message):
        self.events.append(code)

    def write_samples(self, batch):
        self.gate.wait()
        if self.fail:
            raise OSError("disk full")
        self.got += batch


def rec(i):
    f = fields(1)
    r = [0.0] * len(f)
    r[0], r[f.index("wall_ns")] = i, 0
    return tuple(r)


def test_wall_clock_full_queue_drops_counts_and_reports_once():
    """Drops are counted where they happen and said in `gate_dropped` events (at most one a
    second, and a last one at close) whose counts add up to the totals."""
    events = []
    s = Gate(virtual=False)
    s.start(lambda *e: events.append(e))
    for i in range(100):  # 10 batches into a queue of 2 with a stalled worker: never waits
        s.submit(rec(i))
    assert s.dropped > 0 and [e[2] for e in events] == ["gate_dropped"]
    s.gate.set()
    s.close()
    assert len(s.got) + s.dropped == 100
    assert [e[2] for e in events] == ["gate_dropped", "gate_dropped"]
    said = [re.search(r"(\d+) samples and (\d+) events dropped", e[3]).groups() for e in events]
    assert sum(int(n) for n, _ in said) == s.dropped
    assert f"({s.dropped} samples and 0 events in all, counted)" in events[-1][3]


def test_virtual_clock_waits_and_loses_nothing():
    s = Gate(virtual=True)
    s.start(None)
    feeder = threading.Thread(target=lambda: [s.submit(rec(i)) for i in range(100)])
    feeder.start()
    feeder.join(0.5)
    assert feeder.is_alive()  # back-pressure: the producer waits for the stalled worker
    s.gate.set()
    feeder.join()
    s.close()
    assert [r[0] for r in s.got] == list(range(100)) and s.dropped == 0


def test_a_failing_sink_reports_once_and_keeps_draining():
    events = []
    s = Gate(virtual=True, fail=True)
    s.gate.set()
    s.start(lambda *e: events.append(e))
    for i in range(100):
        s.submit(rec(i))
    s.close()
    assert [e[2] for e in events] == ["gate_failed", "gate_lost"]  # once, then the loss
    assert "disk full" in events[0][3] and "100 of 100 samples never written" in events[1][3]
    assert s.failed and s.records == 100


def test_a_stalled_worker_fails_the_sink_and_the_producer_stops_waiting():
    """Virtual clock: a worker stuck on one write for stall_s is a failed sink; the producer
    drops and counts from then on instead of waiting forever, and close() abandons it."""
    events = []
    s = Gate(virtual=True)
    s._stall_ns = int(0.3e9)
    s.start(lambda *e: events.append(e))
    for i in range(100):  # never returns on main: the gate stays shut
        s.submit(rec(i))
    assert s.failed and "stalled" in s.failed and s.dropped > 0
    assert s.close(timeout_s=1.0) is False
    codes = [e[2] for e in events]
    assert codes[0] == "gate_failed" and "gate_abandoned" in codes
    assert s.records + s.dropped == 100
    s.gate.set()


def test_a_burst_of_10000_events_is_a_few_items_and_a_full_queue_drops_samples_first():
    """10,000 events from the control thread go as a few batches, bounded by their bytes;
    with the queue full of samples, a batch's events still go when its samples do not."""
    s = Gate(virtual=False, queue_bytes=8 << 20)
    s.start(None)
    for i in range(10_000):
        s.event(0.0, "info", "cmd_mark", f"by test: {i}")
    s.submit(rec(0))  # hands the batch over
    assert 1 <= len(s._q) <= 3 and s.dropped_events == 0
    s.gate.set()
    s.close()
    assert s.events.count("cmd_mark") == 10_000 and s.got == [rec(0)]

    s = Gate(virtual=False)  # a queue of two batches of samples
    s.start(None)
    for i in range(100):
        s.submit(rec(i))
        if i % 10 == 5:
            s.event(0.0, "info", f"cmd_{i}", "by test")
    assert s.dropped > 0
    s.gate.set()
    s.close()
    assert s.events[:10] == [f"cmd_{i}" for i in range(5, 100, 10)]
    assert s.dropped_events == 0 and len(s.got) + s.dropped == 100


def test_the_way_out_has_room_reserved_beyond_a_full_queue():
    """Wall clock: a burst filled the queue (the run's newest record dropped with it); the way
    out's safe sample and ending events still go, the dropped newest record again before them."""
    s = Gate(virtual=False)
    s.start(lambda *e: s.event(*e))  # its own reports back into it, as Loop.event does
    for i in range(100):
        s.submit(rec(i))
    assert s.dropped > 0
    s.way_out()
    s.submit(rec(100))  # the 0 V sample
    s.event(1.0, "info", "stopped", "stopped by test")
    s.gate.set()
    s.close()
    assert [r[0] for r in s.got][-2:] == [99, 100]
    assert s.events[-2:] == ["stopped", "gate_dropped"]  # the last report at close
    assert len(s.got) + s.dropped == 101


def test_the_way_out_waits_for_room_until_its_deadline_or_a_second_signal():
    """No reserve left: the way out waits for the worker (its items are not dropped), but no
    longer than way_out_s, and not once abort() is true."""
    s = Gate(virtual=False, reserve_bytes=0, way_out_s=30.0)
    s.start(None)
    for i in range(60):
        s.submit(rec(i))
    s.way_out()
    threading.Timer(0.3, s.gate.set).start()
    for i in range(60, 90):  # waits for the gate, loses nothing
        s.submit(rec(i))
    assert s.close() and [r[0] for r in s.got][-30:] == list(range(60, 90))

    s = Gate(virtual=False, reserve_bytes=0, way_out_s=0.3)
    s.start(None)
    for i in range(60):
        s.submit(rec(i))
    t0 = time.monotonic()
    s.way_out()
    for i in range(60, 90):  # the deadline passes: dropped and counted, not waited for
        s.submit(rec(i))
    assert time.monotonic() - t0 < 20 and s.dropped >= 30
    assert s.close() is False  # its deadline is close()'s: past, the worker is abandoned
    assert s.records + s.dropped == 90
    s.gate.set()

    forced = []
    s = Gate(virtual=False, reserve_bytes=0, way_out_s=600.0)
    s.start(None)
    for i in range(60):
        s.submit(rec(i))
    s.way_out(lambda: bool(forced))
    threading.Timer(0.3, forced.append, (True,)).start()
    t0 = time.monotonic()
    for i in range(60, 90):
        s.submit(rec(i))
    assert time.monotonic() - t0 < 60 and s.dropped >= 30
    s.gate.set()
    s.close()
