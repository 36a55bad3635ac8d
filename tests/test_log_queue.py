"""The sinks' queue policy: on the wall clock a full queue drops and counts (one event), never
waits; on the virtual clock it applies back-pressure and loses nothing; a failing sink reports
once and never blocks control."""

import threading

from rigd.record import fields
from rigd.sinks.base import QueueSink


class Gate(QueueSink):
    """A sink whose worker waits on a gate, so the queue fills."""

    name = "gate"

    def __init__(self, virtual, fail=False):
        super().__init__(1, virtual, batch=10, batch_s=1e9, queue_batches=2)
        self.gate = threading.Event()
        self.got: list[tuple] = []
        self.fail = fail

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
    events = []
    s = Gate(virtual=False)
    s.start(lambda *e: events.append(e))
    for i in range(100):  # 10 batches into a queue of 2 with a stalled worker: never waits
        s.submit(rec(i))
    assert s.dropped > 0 and [e[2] for e in events] == ["gate_queue_full"]
    s.gate.set()
    s.close()
    assert len(s.got) + s.dropped == 100
    assert [e[2] for e in events] == ["gate_queue_full", "gate_dropped"]
    assert f"dropped {s.dropped} samples" in events[-1][3]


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
