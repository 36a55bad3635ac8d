"""The Controller protocol every registered law keeps (named state out and in, reset, gains
updates validated by the law's model, a start that knows the applied voltages), PI's tuning,
anti-windup and bumpless start, the open-loop law, and the start of the loop after the
open-loop phase (the issue-10 regression)."""

import math

import pytest
from pydantic import ValidationError

from rigd import build
from rigd.runtime import record
from rigd.config import ConfigError, load
from rigd.control import controllers
from rigd.control.controllers.base import CompiledLaw
from rigd.control.controllers.pi import PI, PiGains, simc
from rigd.control.model import TankModel

from support.fakes import Keep

KINDS = controllers.kinds()
M2 = TankModel((-0.1795, -0.1795), (0.1944, 0.1944))
ZERO = [0.0, 0.0]


def make(kind, **gains):
    law = controllers.law(kind)
    return law, law.make(law.params(**gains), M2, 0.01)


def run_ticks(ctrl, n=50, e=(-2.0, 1.0), u=(12.0, 0.0), sat=(True, True)):
    for _ in range(n):
        ctrl.update(list(e), [-0.5, -0.4], [0.1, 0.0], [0.0, 0.0], 0.0)
        ctrl.adapt(0.01, list(u), list(sat))


@pytest.mark.parametrize("kind", KINDS)
def test_state_round_trips_and_bad_state_is_refused_by_name(kind):
    law, c = make(kind)
    c.start([-1.0, 1.0], ZERO, ZERO, ZERO, [1.0, 2.0])
    run_ticks(c, sat=(False, False))
    st = c.state()
    assert all(isinstance(v, list) and all(isinstance(x, float) for x in v)
               for v in st.values())
    other = make(kind)[1]
    other.restore(st)
    assert other.state() == st and other.record() == c.record()
    with pytest.raises(ValueError, match=f"{kind} state: expected keys"):
        c.restore({**st, "nonsense": [1.0]})
    for name, vals in st.items():
        with pytest.raises(ValueError, match=f"{kind} state: '{name}'"):
            c.restore({**st, name: vals + [1.0]})
        with pytest.raises(ValueError, match="finite"):
            c.restore({**st, name: [math.nan] * len(vals)})
    assert c.state() == st  # a refused restore changes nothing
    c.reset()
    assert c.state() == make(kind)[1].state()
    assert len(c.record()) == len(law.fields(2))


@pytest.mark.parametrize("kind", KINDS)
def test_every_built_in_law_is_a_compiled_law_and_a_stateless_one_never_adapts(kind):
    """The law's step calls a CompiledLaw's update_c() and adapt(), and the supervisor its
    peak_gain(), as C: every built-in law is one, the open loop too (the open-loop source)."""
    law, c = make(kind)
    assert isinstance(c, CompiledLaw)
    if not c.state():  # nothing adaptive: nothing held, no gain for the supervisor's bound
        c.start([-1.0, 1.0], ZERO, ZERO, ZERO, [1.0, 2.0])
        run_ticks(c)
        assert c.adapt(0.01, [12.0, 0.0], [True, True]) is False
        assert math.isnan(c.peak_gain()) and c.record() == ()


@pytest.mark.parametrize("kind", KINDS)
def test_gains_update_is_validated_by_the_laws_own_model(kind):
    law, c = make(kind)
    first = next(iter(law.params.model_fields))
    with pytest.raises(ValidationError, match=first):
        law.gains_with(c.gains, {first: "not a number"})
    with pytest.raises(ValidationError, match="nonsense"):
        law.gains_with(c.gains, {"nonsense": 1.0})
    new = law.gains_with(c.gains, {})
    assert new == c.gains
    c.set_gains(new)
    assert c.gains is new


def test_adaptive_state_carries_over_a_gains_update_and_restarts_when_its_shape_changes():
    law, c = make("ablsmc")
    run_ticks(c, sat=(False, False))
    beta = c.state()["beta"]
    assert beta[0] > 0.5
    c.set_gains(law.gains_with(c.gains, {"w": 0.3}))
    assert c.state()["beta"] == beta and c.w == 0.3
    c.set_gains(law.gains_with(c.gains, {"beta_max": 0.6}))
    assert c.state()["beta"] == [0.6]  # clamped to the new bound
    c.set_gains(law.gains_with(c.gains, {"per_tank": True}))
    assert c.state() == {"beta": [0.5, 0.5], "kappa": [0.5, 0.5]}  # one group per tank now
    assert c.peak_gain() == 0.5
    dob = controllers.law("dobsmc36")
    assert dob.gains_with(dob.params(), {"lambda": 2.0}).lambda_ == 2.0  # the TOML alias


def test_simc_gains_from_the_nominal_model():
    """tau = 2 sqrt(10) / 0.1795 = 35.23 s; kp = 1 / (0.1944 (1 + 0.005)) = 5.1184 V/cm;
    ti = min(35.23, 4 (1 + 0.005)) = 4.02 s (theta = Ts / 2 at 100 Hz)."""
    kp, ti = simc(M2, [10.0, 5.0], 1.0, 0.005)
    assert kp == pytest.approx([5.118441, 5.118441], rel=1e-6)
    assert ti == pytest.approx([4.02, 4.02])
    _, ti_slow = simc(M2, [10.0, 0.1], 20.0, 0.0)
    assert ti_slow == pytest.approx([35.2316, 2 * math.sqrt(0.1) / 0.1795], rel=1e-4)
    c = PI(M2, PiGains(), 0.01)
    assert c.kp == kp and c.ki == pytest.approx([k / t for k, t in zip(kp, ti)])
    own = PI(M2, PiGains(kp=[2.0, 3.0], ti_s=[10.0, 20.0]), 0.01)
    assert own.ki == [0.2, 0.15]


def test_pi_start_is_bumpless_and_so_is_a_retune():
    c = PI(M2, PiGains(), 0.01)
    e, u_applied = [-9.0, -4.0], [0.9234, 2.5]
    c.start(e, ZERO, ZERO, ZERO, u_applied)
    assert c.update(e, ZERO, ZERO, ZERO, 0.0) == pytest.approx(u_applied, abs=1e-12)
    c.adapt(0.01, u_applied, [False, False])
    before = list(c.update(e, ZERO, ZERO, ZERO, 0.01))  # u is a buffer the next update refills
    c.set_gains(PiGains(kp=[1.0, 1.0], ti_s=[5.0, 5.0]))
    assert c.update(e, ZERO, ZERO, ZERO, 0.01) == pytest.approx(before, abs=1e-12)


def test_pi_back_calculation_stops_the_integrator_winding_up():
    """r = 10 cm for 60 s with the pump pinned at 12 V: with back-calculation the output stays
    within kp r of what the pump gets; with a tracking time 1e6 times longer it winds up."""
    outs = {}
    for tt in (None, 4.02e6):
        c = PI(M2, PiGains(tt_s=tt), 0.01)
        c.start([0.0, 0.0], ZERO, ZERO, ZERO, ZERO)
        for _ in range(6000):
            v = c.update([-10.0, -10.0], ZERO, ZERO, ZERO, 0.0)
            held = c.adapt(0.01, [12.0, 12.0], [True, True])
        outs[tt] = v[0]
        assert held
    kp = c.kp[0]
    assert outs[None] < 12.0 + kp * 10.0 + 1.0  # about u_max + kp r: no wind-up
    assert outs[4.02e6] > 12.0 + kp * 10.0 + 100.0  # ~ ki r t = 1.27 * 10 * 60 = 764 V more


def test_pid_derivative_is_filtered():
    """A unit step of r: D jumps to kp td / (tf + dt) and decays with tf = td / N."""
    c = PI(M2, PiGains(td_s=2.0, n_filter=10.0, kp=[1.0, 1.0], ti_s=[1e7, 1e7]), 0.01)
    c.start([0.0, 0.0], ZERO, ZERO, ZERO, ZERO)
    v0 = c.update([-1.0, 0.0], ZERO, ZERO, ZERO, 0.0)[0]
    assert v0 == pytest.approx(1.0 + 2.0 / (0.2 + 0.01))  # P + the derivative kick
    for _ in range(100):  # 1 s = 5 filter time constants
        c.adapt(0.01, ZERO, [False, False])
        v = c.update([-1.0, 0.0], ZERO, ZERO, ZERO, 0.0)[0]
    assert 1.0 < v < 1.0 + 2.0 / 0.21 * math.exp(-4.5)  # back to P alone


def test_open_loop_law_follows_its_signals_of_time_since_its_start():
    law, c = make("open_loop", u=[{"kind": "step", "before": 1.0, "after": 3.0, "at_s": 5.0},
                                  2.5])
    assert c.update(ZERO, ZERO, ZERO, ZERO, 4.99) == [1.0, 2.5]
    assert c.update(ZERO, ZERO, ZERO, ZERO, 5.0) == [3.0, 2.5]
    assert math.isnan(c.sigma[0]) and c.record() == () and not law.feedback
    with pytest.raises(ValueError, match="needs 2 signal") as err:
        c.set_gains(law.params(u=[1.0]))
    assert err.value.path == ("u",)  # At: the loader and the live API name the field


def test_a_law_that_lacks_a_signal_per_tank_is_a_config_error():
    with pytest.raises(ConfigError, match=r"controller\.open_loop\.u: needs 2 signal"):
        load(None, ["controller.kind=open_loop", "controller.open_loop.u=[1.0]"])
    with pytest.raises(ConfigError, match=r"controller\.pi\.kp: needs 2 value"):
        load(None, ["controller.kind=pi", "controller.pi.kp=[1.0]"])
    with pytest.raises(ConfigError, match=r"open_loop\.u: needs 2 signal"):
        load(None, ["open_loop.u=[1.0]"])


def test_the_law_starts_from_the_applied_voltages(make_loop):
    """At open_loop.until_s the law's start() gets the voltages the pumps have had: PI's first
    closed-loop u is the open-loop u, to the bit; a sliding-mode law's is its own."""
    for kind, bumpless in (("pi", True), ("ablsmc", False)):
        sink = Keep()
        cfg = load(None, [f"controller.kind={kind}", "rig.duration_s=41",
                          "open_loop.u=[1.5, {kind='staircase', start=0.5, step=0.5, "
                          "step_s=10.0, steps=3}]"])
        make_loop(cfg, sinks=[sink]).run()
        names = record.fields(2)
        rows = [dict(zip(names, r)) for r in sink.records]
        k = next(i for i, r in enumerate(rows) if r["closed_loop"])
        assert rows[k]["t"] == pytest.approx(40.0)
        before = (rows[k - 1]["u1"], rows[k - 1]["u2"])
        assert before == (1.5, 2.0)  # the staircase: 0.5 V more at 0, 10, 20 s
        assert ((rows[k]["u1"], rows[k]["u2"]) == before) == bumpless


def test_an_open_loop_phase_as_long_as_the_run_never_closes_the_loop(make_loop):
    """Issue 10: with open_loop.until_s = rig.duration_s the last tick (t = until_s) closed the
    loop, and u2 jumped from 0 to 6.4 V. The whole run is open loop now, its last tick too."""
    sink = Keep()
    cfg = load(None, ["rig.duration_s=20", "open_loop.until_s=20", "open_loop.u=[2.0, 0.0]"])
    make_loop(cfg, sinks=[sink]).run()
    names = record.fields(2)
    last = dict(zip(names, sink.records[-1]))
    assert last["t"] == pytest.approx(20.0) and not last["closed_loop"]
    assert (last["u_raw1"], last["u_raw2"]) == (2.0, 0.0)
    assert not any(dict(zip(names, r))["closed_loop"] for r in sink.records)
    law = build.law(load(None, ["rig.duration_s=20", "open_loop.until_s=19.99"]))
    assert law.open_loop_until_s == 19.99  # shorter than the run: the loop closes at 19.99 s
