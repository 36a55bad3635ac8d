"""The loop's contract: a stop request or a driver fault leaves the pumps at 0 V."""

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rigd import build
from rigd.config import load
from rigd.errors import EXIT_DRIVER
from rigd.runtime.loop import Loop
from rigd.runtime.record import fields

from rigd.drivers.base import DriverTimeoutError, Reading

from support.fakes import FakeTime, StallingDriver, StopAfter, Wrapped


def test_stop_request_zeroes_pumps_and_records_an_event(make_loop):
    sink = StopAfter(500)
    loop = make_loop(load(None, ["open_loop.until_s=0"]), sinks=[sink])
    drv = loop.driver
    sink.loop = loop
    res = loop.run()
    assert res.ticks == 501 and res.exit_code == 0  # 500 of control, then the safe tick
    f = fields(2)
    u1, u2, y1 = f.index("u1"), f.index("u2"), f.index("y1")
    assert sink.records[-2][u1] > 0.0  # pump 1 was running when the stop came
    last = sink.records[-1]
    assert (last[u1], last[u2]) == (0.0, 0.0) and last[y1] == last[y1]  # measured, at 0 V
    assert [r[0] for r in sink.records] == list(range(501))
    assert drv.plant.cmd == [0.0, 0.0]
    assert res.events[-1].code == "stopped" and "SIGTERM" in res.stop_reason


def test_a_completed_run_ends_on_its_safe_tick(make_loop):
    """The run's last tick (t = duration) sends 0 V and is the last sample."""
    sink = StopAfter(10**9)
    loop = make_loop(load(None, ["open_loop.until_s=0", "rig.duration_s=5"]), sinks=[sink])
    res = loop.run()
    f = fields(2)
    assert res.ticks == 501 and res.stop_reason == "completed"
    assert sink.records[-1][f.index("t")] == 5.0
    assert sink.records[-1][f.index("u1")] == 0.0 < sink.records[-2][f.index("u1")]
    assert res.events[-1].code == "completed"


class FailingSim(Wrapped):
    """The sim driver whose link times out at tick n (a driver fault mid-run)."""

    def __init__(self, inner, n):
        super().__init__(inner)
        self.n, self.k = n, 0

    def read(self, t):
        self.k += 1
        if self.k == self.n:
            raise DriverTimeoutError("no answer from the DAQ within 50 ms")
        return self.inner.read(t)


def test_driver_fault_mid_run_exits_3_with_pumps_zeroed(make_loop):
    cfg = load(None, ["open_loop.until_s=0"])
    drv = build.driver(cfg)
    drv.open()
    sink = StopAfter(10**9)
    res = make_loop(cfg, FailingSim(drv, 300), sinks=[sink]).run()
    assert res.exit_code == EXIT_DRIVER and res.ticks == 300  # 299, then the safe sample
    assert drv.plant.cmd == [0.0, 0.0]
    assert res.events[-1].code == "driver_timeout" and "50 ms" in res.events[-1].message
    f = fields(2)
    last = sink.records[-1]
    assert last[f.index("u1")] == last[f.index("u2")] == 0.0
    assert last[f.index("y1")] != last[f.index("y1")]  # no reading at that tick: NaN
    assert last[f.index("k")] == 299 and last[f.index("t")] == 2.99  # the tick that faulted


def test_skipped_ticks_are_counted_and_reported_without_a_flood(make_loop):
    """A 35 ms stall every 50 ticks at 100 Hz, skip policy: every skipped tick is counted, and
    overrun_skip events come at most once per second of rig time, carrying the counts."""
    from rigd.runtime.clock import WallClock

    cfg = load(None, ["rig.duration_s=20", "loop.overrun=skip"])
    ft = FakeTime()
    drv = build.driver(cfg)
    drv.open()
    loop = make_loop(cfg, StallingDriver(drv, ft, 35, every=50),  # 3.5 periods at 100 Hz
                     clock=WallClock(0.01, "skip", 0.0, time_ns=ft.time_ns, sleep=ft.sleep))
    res = loop.run()
    skips = [e for e in res.events if e.code == "overrun_skip"]
    assert res.skipped_ticks > 0 and res.ticks + res.skipped_ticks == 2001
    assert len(skips) <= 21 and len(skips) < res.skipped_ticks
    assert sum(int(e.message.split()[0]) for e in skips) == res.skipped_ticks
    assert all(b.t - a.t >= 1.0 for a, b in zip(skips, skips[1:-1]))


class BadReading(Wrapped):
    """The sim driver, whose read at tick n returns `bad(reading)` instead, or raises."""

    def __init__(self, inner, n, bad):
        super().__init__(inner)
        self.n, self.k, self.bad = n, 0, bad

    def read(self, t):
        self.k += 1
        r = self.inner.read(t)
        return self.bad(r) if self.k == self.n else r


def _nan_time(r):
    return Reading(float("nan"), r.levels)


def _raise(r):
    raise ValueError("a plugin's own bug")


class _Booby:
    """A read result whose levels raise when read (a plugin's property, a __getattr__)."""

    def __init__(self, t):
        self.t, self.stale = t, ()

    @property
    def levels(self):
        raise RuntimeError("a property's own bug")


@pytest.mark.parametrize("bad, code, says", [
    (lambda r: None, "contract", "NoneType None, not a Reading"),
    (lambda r: Reading(r.t, r.levels[:1]), "contract", "1 level(s), expected 2"),
    (lambda r: Reading(r.t, [1, 2]), "contract", "level 1 as int 1, expected a float"),
    (_nan_time, "contract", "sample time of nan: not finite"),
    (lambda r: Reading(r.t - 1.0, r.levels), "contract", "earlier than the last one"),
    (lambda r: Reading(r.t, r.levels, stale=[False]), "contract", "1 stale flag(s)"),
    (_raise, "exception", "read() raised ValueError: a plugin's own bug"),
    (lambda r: _Booby(r.t), "contract", "a _Booby that raised RuntimeError when read"),
])
def test_what_a_driver_returns_or_raises_is_checked_at_the_boundary(make_loop, bad, code, says):
    """Anything but n floats at a finite, non-decreasing time (or any exception) is a driver
    fault naming the driver: exit 3, and the last sample is the pumps at 0 V, levels NaN."""
    cfg = load(None, ["open_loop.until_s=0"])
    drv = build.driver(cfg)
    drv.open()
    sink = StopAfter(10**9)
    res = make_loop(cfg, BadReading(drv, 100, bad), sinks=[sink]).run()
    assert res.exit_code == EXIT_DRIVER and res.events[-1].code == f"driver_{code}"
    assert says in res.events[-1].message and "driver 'sim'" in res.events[-1].message
    f = fields(2)
    last = sink.records[-1]
    assert res.ticks == 100 and last[f.index("u1")] == last[f.index("u2")] == 0.0
    assert math.isnan(last[f.index("y1")]) and drv.plant.cmd == [0.0, 0.0]


def test_no_nonfinite_command_reaches_a_driver_without_the_supervisor(make_loop):
    """[safety] disabled, a sensor reading NaN: the law's u goes NaN, the loop's own check
    trips u_nonfinite before driver.write (exit 4)."""
    cfg = load(None, ["open_loop.until_s=0", "safety.enabled=false",
                      "driver.faults=[{target='sensor1', kind='off', at_s=1.0}]"])

    class Writes(Wrapped):
        def __init__(self, inner):
            super().__init__(inner)
            self.sent = []

        def write(self, t, u):
            self.sent.append(list(u))
            self.inner.write(t, u)

    drv = build.driver(cfg)
    drv.open()
    w = Writes(drv)
    res = make_loop(cfg, w).run()
    assert res.exit_code == 4 and res.events[-1].code == "safety_u_nonfinite"
    assert w.sent and all(v == v for u in w.sent for v in u)  # never a NaN to the driver
    assert drv.plant.cmd == [0.0, 0.0]


def test_a_blocked_read_is_a_link_fault_on_the_virtual_clock(make_loop):
    """The watchdog zeroes the pumps and interrupts the blocked call (SIGUSR1 to this, the
    main thread): driver_timeout, exit 3, with the 0 V sample."""
    import threading

    cfg = load(None, ["open_loop.until_s=0"])
    drv = build.driver(cfg)
    drv.open()
    forever = threading.Event()

    class Blocks(Wrapped):
        k = 0

        def read(self, t):
            self.k += 1
            if self.k == 50:
                forever.wait()
            return self.inner.read(t)

    sink = StopAfter(10**9)
    loop = make_loop(cfg, Blocks(drv), sinks=[sink], watchdog_s=0.3)
    res = loop.run()
    assert res.exit_code == EXIT_DRIVER and res.events[-1].code == "driver_timeout"
    assert "did not return within 0.3 s" in res.events[-1].message
    assert "in read()" in res.events[-1].message and "pumps zeroed" in res.events[-1].message
    assert res.ticks == 50 and sink.records[-1][fields(2).index("u1")] == 0.0


def test_the_loop_refuses_a_law_that_is_not_a_control_law():
    """Compiled, the tick calls its law, supervisor and tank statistics as C methods of their
    types (loop.pxd): anything else is a TypeError naming the type, before any tick (compiled
    or pure, when run() starts)."""
    from rigd.runtime.loop import Loop
    from rigd.runtime.parts import LoopParts

    cfg = load(None, ["log.enabled=false", "rig.duration_s=1"])
    drv = build.driver(cfg)
    drv.open()
    with pytest.raises(TypeError, match="ControlLaw"):
        Loop(LoopParts(drv, object(), build.references(cfg), build.clock(cfg), 1.0, 0.01,
                       build.tank_stats(cfg))).run()
    assert drv.commanded == [0.0, 0.0]  # no tick reached the pumps


class BeatProbe(Wrapped):
    """The sim driver, noting perf_counter_ns beside the loop's beat at each read and write."""

    def __init__(self, inner):
        super().__init__(inner)
        self.loop, self.reads, self.writes = None, [], []

    def read(self, t):
        self.reads.append((self.loop.beat[0], time.perf_counter_ns()))
        return self.inner.read(t)

    def write(self, t, u):
        self.writes.append(time.perf_counter_ns())
        self.inner.write(t, u)


def test_the_loop_reads_the_watchdogs_clock(make_loop):
    """The tick's clock reads (compiled: C's clock_gettime) are time.perf_counter_ns, which the
    watchdog compares them with: each stretch starts before its read, on the same clock."""
    cfg = load(None, ["open_loop.until_s=0", "rig.duration_s=2"])
    drv = build.driver(cfg)
    drv.open()
    probe = BeatProbe(drv)
    loop = probe.loop = make_loop(cfg, probe)
    res = loop.run()
    assert res.ticks == 201 and len(probe.reads) == 201
    for start, now in probe.reads:
        assert 0 <= now - start < 10**9, (start, now)  # the same clock, and the beat came first
    assert 0 <= loop.beat[1] - probe.writes[-1] < 10**9


class BrokenReference:
    """A reference that works for `n` calls, then raises (an API ramp's or a plugin's bug)."""

    def __init__(self, inner, n):
        self.inner, self.n = inner, n

    def __call__(self, t):
        self.n -= 1
        if self.n < 0:
            raise ZeroDivisionError("a reference's own bug")
        return self.inner(t)


def test_a_reference_that_raises_ends_the_run_with_the_pumps_at_0_v(make_loop):
    """The loop's own error (exit 1, internal_*), not an exception out of run(): the last
    sample is the pumps at 0 V, its reference NaN (asked again on the way out, it raises)."""
    sink = StopAfter(10**9)
    loop = make_loop(load(None, ["open_loop.until_s=0"]), sinks=[sink])
    loop.refs[0] = BrokenReference(loop.refs[0], 300)
    res = loop.run()
    f = fields(2)
    last = sink.records[-1]
    assert res.exit_code == 1 and res.events[-1].code == "internal_ZeroDivisionError"
    assert "a reference's own bug" in res.events[-1].message
    assert res.ticks == 301 and last[f.index("u1")] == last[f.index("u2")] == 0.0
    assert math.isnan(last[f.index("yr1")]) and last[f.index("yr2")] == 5.0
    assert loop.driver.plant.cmd == [0.0, 0.0]


def test_the_loop_calls_drivers_through_their_base_not_by_name():
    """The loop calls a CompiledDriver's read/write as C and any other driver as Python: it
    names no concrete driver, and the sim's is a CompiledDriver and a Driver."""
    from rigd import accel
    from rigd.drivers.base import CompiledDriver, Driver
    from rigd.drivers.sim.config import SimDriverConfig
    from rigd.drivers.sim.driver import SimDriver

    for suffix in (".py", ".pxd"):
        assert "drivers.sim" not in accel.source("rigd.runtime.loop").with_suffix(
            suffix).read_text()
    sim = SimDriver(SimDriverConfig(), 2)
    assert isinstance(sim, CompiledDriver) and isinstance(sim, Driver)
    with pytest.raises(NotImplementedError, match="CompiledDriver.read"):
        CompiledDriver().read(0.0)


CUT_FOLD = """
import sys
import rigd.runtime.loop as L
from rigd.runtime.timing import TickTimes

class Cut(TickTimes):
    hit = 0
    def fold(self, j):
        if j == self.size and not Cut.hit:
            Cut.hit = 1
            raise KeyboardInterrupt  # a Ctrl-C inside the full block's fold
        super().fold(j)

L.TickTimes = Cut
from rigd.config import load
from rigd.run import execute
loop, res = execute(load(None, ["rig.duration_s=100", "log.path='%s'"]), progress=False,
                    handle_signals=False)
h = res.histograms()
print(Cut.hit, res.stop_reason, res.ticks, *{x.n for x in h.values()})
"""


def test_a_ctrl_c_inside_a_full_blocks_fold_ends_at_0_v_with_every_tick_timed(tmp_path):
    """A library caller's Ctrl-C (KeyboardInterrupt, no signal handlers) that lands inside the
    fold of a full timing block: the way out folds that block before its safe sample (it had
    written past the buffer: an IndexError traceback), the run stops by SIGINT, and every tick
    is in every histogram once. Pure (RIGD_PURE=1): the loop's TickTimes is replaced by one
    whose first full fold is interrupted."""
    root = Path(__file__).resolve().parents[2]
    p = subprocess.run([sys.executable, "-c", CUT_FOLD % (tmp_path / "run.mcap")], cwd=root,
                       capture_output=True, text=True, timeout=120,
                       env={**os.environ, "RIGD_PURE": "1", "PYTHONPATH": str(root)})
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr[-2000:]
    hit, *words = p.stdout.split()
    assert hit == "1" and "SIGINT" in " ".join(words[:-2]), p.stdout
    ticks, counts = int(words[-2]), int(words[-1])  # one count: every histogram alike
    assert counts == ticks > 0, p.stdout


class _Calls:
    """A service that counts its calls (EVERY_S, when given: the loop's wall-time gate)."""

    def __init__(self, every_s: float | None = None) -> None:
        self.calls: list[int] = []
        if every_s is not None:
            self.EVERY_S = every_s

    def __call__(self, t: float, ticks: int) -> None:
        self.calls.append(ticks)


@pytest.mark.parametrize("every_s", [None, 3600.0])
def test_the_service_is_called_every_tenth_of_a_second_of_rig_time_and_no_more_often_than_it_asks(
        make_loop, every_s):
    """Every 0.1 s of rig time (10 ticks at 100 Hz); a service with EVERY_S = 1 h is called at
    the first tick only, in a virtual-clock run of seconds of wall time, and has its t and
    ticks set in between."""
    cfg = load("config/sim.toml", ["rig.duration_s=20", "log.enabled=false"])
    svc = _Calls(every_s)
    parts = make_loop(cfg).parts
    res = Loop(parts, service=svc).run()
    assert res.exit_code == 0 and res.ticks > 2000
    assert svc.calls == ([1] if every_s else list(range(1, res.ticks + 1, 10))), svc.calls[:5]
    if every_s:  # not called, but its t and ticks kept current (a reload's events read them)
        assert svc.ticks == res.ticks and svc.t == pytest.approx(20.0)
