"""The supervisor's checks one by one, driven sample by sample (no loop, no clock)."""

import math
import threading
import time

import pytest

from rigd.drivers.base import Reading
from rigd import build
from rigd.config import load
from rigd.errors import SafetyTrip
from rigd.safety import RUNNING, STOPPED, TRIPPED, Supervisor
from rigd.safety.config import SafetyConfig

from support.fakes import StopAfter, Wrapped

DT = 0.01


class Events:
    def __init__(self):
        self.items = []

    def __call__(self, t, severity, code, message):
        self.items.append((t, severity, code, message))

    def codes(self):
        return [c for _, _, c, _ in self.items]


def make(**safety):
    cfg = load(None, [f"safety.{k}={v!r}".replace("'", '"') for k, v in safety.items()])
    law = build.law(cfg)
    sup = Supervisor(cfg.safety, 2, law, DT)
    ev = Events()
    sup.bind(ev)
    return sup, law, ev


def feed(sup, levels, k0=0, u=(3.0, 3.0), stale=None, age=0.0):
    """Feed a list of (y1, y2) samples from tick k0; returns the tick of the first trip."""
    for j, y in enumerate(levels):
        k = k0 + j
        t = k * DT
        ok = sup.check(t, 0, Reading(t - age, list(y), stale=list(stale or [])))
        sup.command(t, DT, list(u) if ok else [0.0, 0.0])
        if sup.state == TRIPPED:
            return k
    return None


def test_healthy_samples_run_and_every_transition_is_an_event():
    sup, _, ev = make()
    assert feed(sup, [(5.0, 5.0)] * 50) is None
    assert sup.state == RUNNING
    sup.end(0.5, "completed")
    assert sup.state == STOPPED
    assert ev.codes() == ["state_running", "state_stopped"]
    assert "starting -> running" in ev.items[0][3] and "running -> stopped" in ev.items[1][3]


@pytest.mark.parametrize("bad, code", [(math.nan, "nan"), (math.inf, "nan"), (-5.0, "range"),
                                       (80.0, "range"), (9.0, "rate")])
def test_implausible_sample_trips_after_bad_samples_and_never_reaches_the_law(bad, code):
    sup, law, ev = make()
    feed(sup, [(5.0, 5.0)] * 10)
    oks = [sup.check((10 + j) * DT, 0, Reading((10 + j) * DT, [bad, 5.0])) for j in range(3)]
    assert oks == [False, False, False]
    assert sup.state == TRIPPED and sup.cause == code
    assert isinstance(sup.trip, SafetyTrip) and sup.trip.code == code
    assert sup.command(0.13, DT, [7.0, 7.0]) == [0.0, 0.0]
    assert law.u == [0.0, 0.0]  # the model (74) is told the applied voltage
    assert ev.codes()[-1] == "state_tripped"


def test_isolated_glitch_below_bad_samples_holds_and_does_not_trip():
    sup, _, _ = make()
    feed(sup, [(5.0, 5.0)] * 10)
    assert sup.check(0.10, 0, Reading(0.10, [math.nan, 5.0])) is False
    assert feed(sup, [(5.0, 5.0)] * 10, k0=11) is None
    assert sup.state == RUNNING


def test_high_level_trips_at_once_and_hold_resumes_below_the_hysteresis():
    sup, _, ev = make(policy="hold", resume_s=0.5)
    feed(sup, [(27.5, 5.0)] * 5)
    k = feed(sup, [(28.2, 5.0)], k0=5)
    assert k == 5 and sup.cause == "level_high" and sup.trip is None  # hold: no stop
    assert "safety_level_high" in ev.codes()
    for j in range(100):  # above 28 - 1: stays tripped
        sup.check((6 + j) * DT, 0, Reading((6 + j) * DT, [27.5, 5.0]))
    assert sup.state == TRIPPED
    for j in range(60):
        sup.check((106 + j) * DT, 0, Reading((106 + j) * DT, [26.5, 5.0]))
    assert sup.state == RUNNING
    assert ev.codes()[-1] == "state_running" and "healthy for 0.50 s" in ev.items[-1][3]


def test_stale_timestamp_and_stale_flags_trip():
    sup, _, _ = make(stale_s=0.2)
    assert feed(sup, [(5.0, 5.0)] * 5, age=0.1) is None
    assert feed(sup, [(5.0, 5.0)], k0=5, age=0.3) == 5 and sup.cause == "stale"
    sup, _, _ = make(stale_s=0.2)
    k = feed(sup, [(5.0, 5.0)] * 40, stale=[False, True])
    assert sup.cause == "stale" and k == 21  # fresh at tick 0, older than 0.2 s at tick 21


def test_stuck_needs_the_pump_to_move():
    sup, _, _ = make(stuck_s=1.0, stuck_du=1.0)
    sup.u_last = [3.0, 3.0]
    assert feed(sup, [(5.0, 5.0)] * 300, u=(3.0, 3.0)) is None  # constant pump: no evidence
    sup, _, _ = make(stuck_s=1.0, stuck_du=1.0)
    k = None
    for j in range(300):
        t = j * DT
        sup.check(t, 0, Reading(t, [5.0, 5.0 + 1e-3 * j]))
        sup.command(t, DT, [3.0 + 0.02 * j, 3.0])
        if sup.state == TRIPPED:
            k = j
            break
    assert sup.cause == "stuck" and k == 151  # pump moved 1 V by tick 51, level unchanged 1 s on
    assert "tank 1" in sup.trip.args[0]


def test_dry_run_guard_latches_even_with_hold():
    sup, _, _ = make(policy="hold", dry_s=2.0)
    k = feed(sup, [(5.0, 5.0)] * 400, u=(11.0, 3.0))
    assert sup.cause == "dry_run" and k == 200 and sup.trip is not None  # latched: stops


def test_range_and_slew_filter_and_freeze_adaptation():
    sup, law, _ = make(u_max=6.0, slew_v_s=100.0)
    sup.check(0.0, 0, Reading(0.0, [5.0, 5.0]))
    out = sup.command(0.0, 0.0, [9.0, -2.0])  # first tick: dt = 0, no slew
    assert out == [6.0, 0.0] and law.u == [6.0, 0.0] and law.saturated == [True, True]
    sup.check(DT, 0, Reading(DT, [5.0, 5.0]))
    out = sup.command(DT, DT, [0.0, 3.0])
    assert out == pytest.approx([5.0, 1.0])  # 100 V/s x 10 ms = 1 V per tick


def test_nonfinite_command_and_gain_bound_stop_under_any_policy():
    sup, _, _ = make(policy="hold")
    sup.check(0.0, 0, Reading(0.0, [5.0, 5.0]))
    assert sup.command(0.0, DT, [math.nan, 1.0]) == [0.0, 0.0]
    assert sup.cause == "u_nonfinite" and sup.trip is not None
    sup, law, _ = make(policy="hold", gain_max=10.0)
    law.controller.beta = [50.0]
    sup.check(0.0, 0, Reading(0.0, [5.0, 5.0]))
    assert sup.command(0.0, DT, [1.0, 1.0]) == [0.0, 0.0]
    assert sup.cause == "gain_bound" and sup.trip is not None


def test_gain_bound_watches_every_tank_with_per_tank_gains():
    """per_tank: tank 2's group growing past the bound trips, though tank 1's (the logged
    gains) stays small."""
    cfg = load(None, ["controller.ablsmc.per_tank=true", "safety.gain_max=10.0"])
    law = build.law(cfg)
    sup = Supervisor(cfg.safety, 2, law, DT)
    sup.bind(Events())
    law.controller.beta[1] = 50.0
    assert law.law_fields()[0] < 10.0  # the record's beta: tank 1's group
    sup.check(0.0, 0, Reading(0.0, [5.0, 5.0]))
    assert sup.command(0.0, DT, [1.0, 1.0]) == [0.0, 0.0]
    assert sup.cause == "gain_bound" and sup.trip is not None


def test_late_tick_trips_the_watchdog():
    sup, _, _ = make(watchdog_s=0.5)
    sup.check(0.0, 0, Reading(0.0, [5.0, 5.0]))
    sup.check(DT, 600_000_000, Reading(DT, [5.0, 5.0]))
    assert sup.cause == "watchdog" and "600 ms late" in sup.trip.args[0]


class BlockingDriver:
    """A driver whose read hangs (a wedged DAQ) until released."""

    kind = "blocking"

    def __init__(self):
        self.safe = threading.Event()

    def safe_state(self):
        self.safe.set()


def test_watchdog_zeroes_the_pumps_of_an_open_stretch_then_interrupts():
    """A tick's driver stretch open for longer than watchdog_s: safe_state from the thread,
    then the interrupt of the control thread (here a callback), with a message naming the
    driver."""
    from rigd.safety.watchdog import Watchdog

    drv, hit = BlockingDriver(), threading.Event()
    beat = [time.perf_counter_ns(), 0]  # a stretch that opened now and never closes
    wd = Watchdog(beat, drv, 0.2, interrupt=hit.set)
    wd.start()
    try:
        assert hit.wait(timeout=30.0), "the watchdog never interrupted"
    finally:
        wd.halt()
    assert drv.safe.is_set() and wd.zeroed
    assert "driver 'blocking'" in wd.message and "did not return within 0.2 s" in wd.message


def test_watchdog_leaves_a_ticking_loop_alone():
    from rigd.safety.watchdog import Watchdog

    drv, hit = BlockingDriver(), threading.Event()
    beat = [0, 0]
    wd = Watchdog(beat, drv, 0.1, interrupt=hit.set)
    wd.start()
    try:
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:  # short stretches, each closed at once
            beat[0] = time.perf_counter_ns()
            time.sleep(0.001)
            beat[1] = time.perf_counter_ns()
    finally:
        wd.halt()
    assert not hit.is_set() and not drv.safe.is_set()


def test_finish_raises_when_a_hold_run_ends_tripped():
    sup, _, _ = make(policy="hold")
    feed(sup, [(5.0, 5.0)] * 3)
    feed(sup, [(40.0, 5.0)] * 3, k0=3)
    with pytest.raises(SafetyTrip):
        sup.finish(None)
    sup.finish("SIGINT")  # a user stop stays a clean stop


def test_config_rejects_empty_ranges():
    with pytest.raises(ValueError):
        SafetyConfig(y_min=10.0, y_max=5.0)
    from rigd.config import ConfigError
    with pytest.raises(ConfigError, match="safety pump range"):
        load(None, ["safety.u_min=13"])


class RecordingSim(Wrapped):
    """The real sim driver, with every command it is given kept."""

    def __init__(self, cfg):
        super().__init__(build.driver(cfg))
        self.inner.open()
        self.writes = []

    def write(self, t, u):
        self.writes.append((t, list(u)))
        self.inner.write(t, u)

    def safe_state(self):
        self.writes.append((None, [0.0, 0.0]))
        self.inner.safe_state()


def ramp_run(ramp_down_s, sink, duration_s=10.0):
    """A supervised loop on the sim (open loop at 0.9234 V) whose sink asks it to stop; its
    recording driver and the result."""
    from rigd.runtime.loop import Loop
    from rigd.runtime.parts import LoopParts

    cfg = load(None, ["open_loop.until_s=100", f"safety.ramp_down_s={ramp_down_s}"])
    drv = RecordingSim(cfg)
    law = build.law(cfg)
    loop = Loop(LoopParts(drv, law, build.references(cfg), build.clock(cfg), duration_s, 0.01,
                          build.tank_stats(cfg), [sink], supervisor=build.supervisor(cfg, law),
                          ramp_down_s=cfg.safety.ramp_down_s))
    sink.loop = loop
    return drv, loop.run()


def test_signal_stop_ramps_the_pumps_down_then_zeroes_them():
    """The ramp belongs to the loop: every ramp tick and the final 0 V tick is a sample."""
    from rigd.runtime.record import fields

    sink = StopAfter(200)
    drv, res = ramp_run(0.5, sink)
    assert res.exit_code == 0 and res.ticks == 250  # 200, then 49 ramp ticks and the safe tick
    i = fields(2).index("u1")
    ramp = [r[i] for r in sink.records[200:]]
    assert ramp == [u[0] for t, u in drv.writes[200:250]]  # the log holds what was sent
    assert len(ramp) == 50 and ramp[-1] == 0.0
    assert all(a > b for a, b in zip(ramp, ramp[1:]))  # strictly falling
    assert ramp[0] == pytest.approx(0.9234 * 49 / 50)
    codes = [e.code for e in res.events]
    assert codes.index("ramp_down") < codes.index("stopped") < codes.index("state_stopped")


def test_a_second_signal_cuts_the_ramp_short():
    class Forcing(StopAfter):
        def submit(self, rec):
            super().submit(rec)
            if len(self.records) == 210:
                self.loop.force("SIGINT")

    drv, res = ramp_run(60, Forcing(200), duration_s=1e5)
    assert res.ticks == 211 and drv.writes[210][1] == [0.0, 0.0]  # the next tick is safe
    assert "second signal" in res.stop_reason and res.exit_code == 0
