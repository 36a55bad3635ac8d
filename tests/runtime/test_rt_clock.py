"""Clock timing logic on a fake time source (never wall time): the idle hook, the device-paced
clock, the simulated DAQ's sample clock, and the loop paced by it."""

import pytest

from rigd.drivers.base import DriverError, DriverTimeoutError
from rigd.drivers.sim.sample_clock import SampleClock
from rigd import build
from rigd.runtime.clock import DeviceClock, VirtualClock, WallClock
from rigd.config import load
from rigd.errors import EXIT_DRIVER
from rigd.runtime.loop import Loop
from rigd.runtime.parts import LoopParts

from support.fakes import FakeTime

MS = 1_000_000


def test_wall_clock_gives_its_slack_to_idle_before_sleeping():
    ft = FakeTime(5_000 * MS)
    c = WallClock(0.01, spin_s=0.0, time_ns=ft.time_ns, sleep=ft.sleep)
    calls = []

    def idle(now, budget):
        calls.append((now, budget))
        ft.now += 2 * MS  # a 2 ms collection inside the slack

    c.idle = idle
    c.start()
    c.next()
    ft.now += 3 * MS  # 3 ms of tick work
    tk = c.next()
    # slack = 10 ms period - 3 ms work; idle used 2 ms of it, the clock sleeps the rest
    assert calls[-1][1] == 7 * MS
    assert ft.sleeps[-1] == pytest.approx(0.005)
    assert tk.k == 1 and tk.lateness_ns == 0


def test_wall_clock_never_calls_idle_without_slack():
    ft = FakeTime(5_000 * MS)
    c = WallClock(0.01, spin_s=0.0, time_ns=ft.time_ns, sleep=ft.sleep)
    calls = []
    c.idle = lambda now, budget: calls.append(budget)
    c.start()
    c.next()
    ft.now += 12 * MS  # overrun: the deadline has passed
    c.next()
    assert calls == []


def test_virtual_clock_calls_idle_every_4096_ticks():
    c = VirtualClock(0.001)
    calls = []
    c.idle = lambda now, budget: calls.append(budget)
    c.start()
    for _ in range(3 * 4096 + 1):
        c.next()
    assert len(calls) == 4  # ticks 0, 4096, 8192, 12288


class FakeDevice:
    """A driver whose sample clock hands out the timestamps it is given."""

    kind = "fake"

    def __init__(self, stamps):
        self.stamps = list(stamps)
        self.period = None

    def sample_clock(self, period_s):
        self.period = period_s

        def wait(timeout_s):
            if not self.stamps:
                raise DriverTimeoutError(f"no sample within {timeout_s} s")
            return self.stamps.pop(0)
        return wait


def test_device_clock_stamps_ticks_with_the_sample_time_and_counts_missed_samples():
    ft = FakeTime(5_000 * MS)
    t0 = ft.now
    dev = FakeDevice([t0, t0 + 10 * MS, t0 + 40 * MS, t0 + 50 * MS])
    c = DeviceClock(0.01, dev, time_ns=ft.time_ns)
    c.start()
    assert dev.period == 0.01
    ft.now = t0 + 30_000  # picked up 30 us after the device latched it
    a = c.next()
    assert (a.k, a.t, a.dt, a.lateness_ns, a.skipped) == (0, 0.0, 0.0, 30_000, 0)
    ft.now = t0 + 10 * MS + 5_000
    b = c.next()
    assert (b.k, b.t, b.dt, b.lateness_ns, b.skipped) == (1, 0.01, 0.01, 5_000, 0)
    ft.now = t0 + 40 * MS
    d = c.next()  # the device took samples at 20 and 30 ms that the loop never saw
    assert (d.k, d.skipped, d.dt) == (4, 2, pytest.approx(0.03))
    ft.now = t0 + 50 * MS
    assert c.next().k == 5
    with pytest.raises(DriverTimeoutError):
        c.next()


def test_device_clock_idles_only_before_waiting():
    ft = FakeTime(5_000 * MS)
    t0 = ft.now
    dev = FakeDevice([t0, t0 + 10 * MS])
    c = DeviceClock(0.01, dev, time_ns=ft.time_ns)
    budgets = []
    c.idle = lambda now, budget: budgets.append(budget)
    c.start()
    c.next()
    assert budgets == []  # no sample yet: nothing to budget from
    ft.now = t0 + 1 * MS  # tick done 1 ms after the sample
    c.next()
    assert budgets == [10 * MS - 10 * MS // 4 - 1 * MS]  # up to a quarter period before it


def test_device_clock_on_a_driver_without_sample_clock_is_a_driver_error():
    c = DeviceClock(0.01, object())
    with pytest.raises(DriverError, match="no sample clock"):
        c.start()


def test_sim_sample_clock_latches_on_a_fixed_grid():
    ft = FakeTime(5_000 * MS)
    sc = SampleClock(0.001, spin_s=0.0, time_ns=ft.time_ns, sleep=ft.sleep)
    t0 = sc.wait(1.0)
    assert t0 == ft.now  # the first sample is at once
    ft.now += 300_000
    assert sc.wait(1.0) == t0 + MS and ft.now == t0 + MS  # slept to the next edge
    ft.now += 3_500_000  # the caller is 3.5 ms late
    assert sc.wait(1.0) == t0 + 4 * MS  # the newest latched edge, without waiting
    assert ft.now == t0 + 4_500_000
    assert sc.wait(1.0) == t0 + 5 * MS


def test_sim_sample_clock_spins_the_last_stretch():
    ft = FakeTime(5_000 * MS, poll_ns=10_000)  # each poll costs 10 us of fake time
    sc = SampleClock(0.01, spin_s=0.001, time_ns=ft.time_ns, sleep=ft.sleep)
    sc.wait(1.0)
    sc.wait(1.0)
    assert ft.sleeps and ft.sleeps[-1] < 0.0095  # slept up to ~1 ms before the edge
    assert ft.polls > 50  # then polled the clock to the edge


class FakeTimeSim:
    """The sim driver with its DAQ sample clock on fake time, so the loop runs device-paced
    without wall time."""

    def __init__(self, inner, ft, stop_after=None):
        self.inner, self.ft, self.stop_after = inner, ft, stop_after
        self.kind = "sim"

    def sample_clock(self, period_s):
        sc = SampleClock(period_s, spin_s=0.0, time_ns=self.ft.time_ns, sleep=self.ft.sleep)
        n = {"k": 0}

        def wait(timeout_s):
            n["k"] += 1
            if self.stop_after is not None and n["k"] > self.stop_after:
                raise DriverTimeoutError(f"DAQ gave no sample within {timeout_s} s")
            return sc.wait(timeout_s)
        return wait

    def __getattr__(self, name):
        return getattr(self.inner, name)


def _device_loop(ft, stop_after=None):
    cfg = load("config/paper-table3.toml", ["loop.clock=device", "loop.rate_hz=100",
                                             "rig.duration_s=2", "log.enabled=false"])
    drv = build.driver(cfg)
    drv.open()
    fake = FakeTimeSim(drv, ft, stop_after)
    clock = DeviceClock(0.01, fake, time_ns=ft.time_ns)
    return drv, Loop(LoopParts(fake, build.law(cfg), build.references(cfg), clock,
                               cfg.rig.duration_s, 0.01, build.tank_stats(cfg)))


def test_loop_paced_by_the_device_runs_every_sample_on_its_grid():
    ft = FakeTime(5_000 * MS)
    _, loop = _device_loop(ft)
    res = loop.run()
    assert res.exit_code == 0 and res.ticks == 201 and res.skipped_ticks == 0
    assert res.rig_time_s == pytest.approx(2.0)
    # paced by the (fake) device alone: 2 s of samples (the last, at t = 2 s, the safe tick)
    assert sum(ft.sleeps) == pytest.approx(2.0)


def test_a_device_that_stops_sampling_is_a_link_fault_with_pumps_at_zero():
    ft = FakeTime(5_000 * MS)
    drv, loop = _device_loop(ft, stop_after=50)
    res = loop.run()
    assert res.exit_code == EXIT_DRIVER and res.ticks == 51  # 50, then the 0 V sample
    assert res.events[-1].code == "driver_timeout"
    assert drv.plant.cmd == [0.0]
