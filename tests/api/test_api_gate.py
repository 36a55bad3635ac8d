"""The endpoint's gate keeps a request's work out of the tick's wake-up (rigd.api.gate)."""

import selectors
import socket

from rigd.api.gate import AFTER_NS, BUDGET_NS, MAX_EVENTS, GatedSelector, TickGate
from rigd.runtime.clock import VirtualClock

from support.api_daemon import Daemon


class Clock:
    period_ns, spin_ns = 1_000_000, 200_000

    def __init__(self, slack: int) -> None:
        self.slack = slack

    def slack_ns(self) -> int:
        return self.slack


def _gate(slack: int):
    sleeps: list[float] = []
    return TickGate(Clock(slack), sleep=sleeps.append), sleeps


def test_room_enough_goes_at_once():
    g, sleeps = _gate(BUDGET_NS)
    g()
    assert sleeps == [] and g.waits == 0


def test_too_little_room_waits_until_past_the_deadline():
    g, sleeps = _gate(100_000)  # the tick wakes in 100 us, spins 200 us, then runs
    g()
    assert sleeps == [(100_000 + 200_000 + AFTER_NS) * 1e-9] and g.waits == 1


def test_a_tick_running_or_late_waits_only_for_its_work():
    g, sleeps = _gate(-5_000_000)
    g()
    assert sleeps == [AFTER_NS * 1e-9]


def test_the_wait_is_never_longer_than_a_period():
    c = Clock(BUDGET_NS - 1)
    c.period_ns = 100_000  # 10 kHz: a period shorter than the budget
    sleeps: list[float] = []
    g = TickGate(c, sleep=sleeps.append)
    g()
    assert sleeps == [(100_000 + AFTER_NS) * 1e-9]


def test_a_virtual_clock_has_no_deadline_to_keep_out_of():
    g = TickGate(VirtualClock(0.001), sleep=lambda s: (_ for _ in ()).throw(AssertionError))
    g()
    assert g.waits == 0


def test_a_live_daemon_answers_every_status_and_steps_aside_for_the_tick(tmp_path):
    """At 1 kHz most moments are within the budget of a wake-up: the gate must have waited,
    and every request still got its answer."""
    with Daemon(tmp_path, "loop.rate_hz=1000", "open_loop.until_s=0",
                "api.rate_per_s=1000") as d:
        d.wait_ready()
        with d.client() as c:
            sts = [c.call("status") for _ in range(100)]
        assert all(st["state"] == "running" for st in sts)
        assert sts[-1]["endpoint"]["gate_waits"] > 0


def test_the_loops_selector_asks_the_gate_each_round_and_takes_a_few_sockets_at_a_time():
    """A churn of ready sockets is taken MAX_EVENTS a round, each round behind the gate; the
    rest stay ready (level-triggered) and every one is served within a few rounds."""
    asked: list[int] = []
    sel = GatedSelector(lambda: asked.append(1))
    pairs = [socket.socketpair() for _ in range(3 * MAX_EVENTS)]
    try:
        for a, b in pairs:
            sel.register(a, selectors.EVENT_READ)
            b.send(b"x")
        seen: set = set()
        for n in range(1, 4):
            ready = sel.select(0)
            assert len(ready) == MAX_EVENTS and len(asked) == n
            for key, _ in ready:
                key.fileobj.recv(1)
                seen.add(key.fileobj)
        assert len(seen) == 3 * MAX_EVENTS and sel.select(0) == []
    finally:
        sel.close()
        for a, b in pairs:
            a.close()
            b.close()
