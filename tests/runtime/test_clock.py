"""The clocks' accounting, driven by a fake time source (never by wall time)."""

from rigd.runtime.clock import VirtualClock, WallClock

from support.fakes import FakeTime


def test_wall_clock_hits_absolute_deadlines_without_drift():
    ft = FakeTime()
    c = WallClock(0.01, spin_s=0.0, time_ns=ft.time_ns, sleep=ft.sleep)
    c.start()
    t0 = ft.now
    for k in range(100):
        tk = c.next()
        assert tk.k == k and tk.lateness_ns == 0
        assert ft.now == t0 + k * 10_000_000  # deadline t0 + k period, no accumulated drift
        ft.now += 3_000_000  # 3 ms of work per tick
    assert all(abs(s - 0.007) < 1e-9 for s in ft.sleeps[1:])


def test_catch_up_runs_missed_ticks_late_and_counts_them():
    ft = FakeTime()
    c = WallClock(0.01, overrun="catch_up", spin_s=0.0, time_ns=ft.time_ns, sleep=ft.sleep)
    c.start()
    c.next()
    ft.now += 35_000_000  # a 35 ms stall
    late = [(t.k, t.lateness_ns, t.dt) for t in (c.next() for _ in range(3))]  # Tick is reused
    assert [k for k, _, _ in late] == [1, 2, 3]  # nothing dropped
    assert [lat for _, lat, _ in late] == [25_000_000, 15_000_000, 5_000_000]
    assert late[0][2] == 0.035 and late[1][2] == 0.0  # measured dt handed to the controller
    nxt = c.next()
    assert nxt.k == 4 and nxt.lateness_ns == 0 and nxt.dt == 0.005


def test_skip_drops_missed_deadlines_and_reports_how_many():
    ft = FakeTime()
    c = WallClock(0.01, overrun="skip", spin_s=0.0, time_ns=ft.time_ns, sleep=ft.sleep)
    c.start()
    c.next()
    ft.now += 35_000_000
    tk = c.next()
    assert tk.k == 3 and tk.skipped == 2 and tk.lateness_ns == 5_000_000
    assert c.next().k == 4


def test_spin_window_sleeps_short_then_busy_waits():
    ft = FakeTime(poll_ns=50_000)  # each poll costs 50 us of fake time
    c = WallClock(0.01, spin_s=0.002, time_ns=ft.time_ns, sleep=ft.sleep)
    c.start()
    c.next()
    c.next()
    assert ft.sleeps and ft.sleeps[-1] < 0.0081  # slept until ~2 ms before the deadline
    assert ft.polls > 10  # then spun


def test_virtual_clock_is_exact_and_paces_only_when_asked():
    ft = FakeTime()
    c = VirtualClock(0.001, time_ns=ft.time_ns, sleep=ft.sleep)
    c.start()
    ticks = [(tk.k, tk.t, tk.dt) for tk in (c.next() for _ in range(3))]
    assert ticks == [(0, 0.0, 0.0), (1, 0.001, 0.001), (2, 0.002, 0.001)]
    assert ft.sleeps == []
    paced = VirtualClock(0.1, speed=2.0, time_ns=ft.time_ns, sleep=ft.sleep)
    paced.start()
    paced.next()
    paced.next()
    assert ft.sleeps == [0.05]  # 0.1 s of rig time at 2x real time


def test_wall_clock_says_how_long_its_thread_sleeps_yet():
    """What the endpoint's gate reads from another thread: ns to the next spin window."""
    ft = FakeTime()
    c = WallClock(0.001, spin_s=0.0002, time_ns=ft.time_ns, sleep=ft.sleep)
    c.start()
    c.next()  # tick 0 at t0
    ft.now += 30_000  # the tick's work
    assert c.slack_ns() == 1_000_000 - 200_000 - 30_000
    ft.now += 900_000  # past the spin window's start: the tick thread is awake
    assert c.slack_ns() < 0
