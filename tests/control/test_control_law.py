"""The composed step: built from the model, the observer and the law; observer convergence,
saturation, anti-windup, open loop, dt handling."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigd import build
from rigd.config import load
from rigd.control import controllers
from rigd.control.controllers.ablsmc import ABLSMC, AblsmcGains
from rigd.control.controllers.dobsmc import NDOSMC, NdosmcGains
from rigd.control.controllers.open_loop import OpenLoop, OpenLoopGains
from rigd.control.law import ControlLaw, Limits
from rigd.control.model import TankModel
from rigd.control.observer import OutputDO

M1 = TankModel((-0.1795,), (0.1944,))


def _law(ctrl=None, lo=-1e3, hi=1e3, **kw):
    ctrl = ctrl or NDOSMC((0.1944,), NdosmcGains())
    return ControlLaw(M1, OutputDO(15.0), ctrl, Limits((lo,), (hi,)), **kw)


def test_observer_tracks_a_constant_output_disturbance_at_rate_alpha():
    """With y = x + d, d constant, dhat - d decays as exp(-alpha t) (decision on (3)-(4), (11))."""
    do, d, alpha, dt = OutputDO(15.0), 0.8, 15.0, 1e-3
    dhat = [0.0]
    for k in range(1, 201):
        dhat = do.step([4.0 + d], [4.0], dhat, dt)
        assert d - dhat[0] == pytest.approx(d * math.exp(-alpha * k * dt), rel=1e-9)


def test_observer_follows_slow_disturbance_with_lag_one_over_alpha():
    # d = A sin(w t), w << alpha: steady-state error ~ A w / alpha (first-order filter)
    do, dt, A, w = OutputDO(15.0), 1e-3, 1.5, 0.014
    dhat, worst = [0.0], 0.0
    for k in range(1, 200001):
        t = k * dt
        dhat = do.step([A * math.sin(w * (t - dt))], [0.0], dhat, dt)
        if t > 5.0:
            worst = max(worst, abs(A * math.sin(w * t) - dhat[0]))
    assert worst < 1.2 * A * w / 15.0


def test_saturation_clamps_and_flags_and_freezes_adaptation():
    ctrl = ABLSMC((0.1944,), AblsmcGains())
    law = _law(ctrl, lo=0.0, hi=5.0)
    u = law.step(0.0, 0.0, [0.0], [10.0], [0.0])  # large error: u_raw >> 5 V
    assert u == [5.0] and law.u_raw[0] > 5.0 and law.saturated == [True]
    beta0 = ctrl.beta[0]
    law.step(0.01, 0.01, [0.0], [10.0], [0.0])
    assert ctrl.beta[0] == beta0 and law.held  # anti-windup: frozen while saturated
    law2 = _law(ABLSMC((0.1944,), AblsmcGains()))
    law2.step(0.0, 0.0, [0.0], [10.0], [0.0])
    law2.step(0.01, 0.01, [0.0], [10.0], [0.0])
    assert law2.controller.beta[0] > beta0 and not law2.held  # unsaturated: it adapts


def test_gain_bound_clamps_and_is_flagged():
    ctrl = ABLSMC((0.1944,), AblsmcGains(beta_max=0.6))
    law = _law(ctrl)
    for k in range(200):
        law.step(k * 0.01, 0.01 if k else 0.0, [0.0], [10.0], [0.0])
    assert ctrl.beta[0] == 0.6 and law.held


def test_open_loop_phase_applies_fixed_voltage_then_starts_the_law():
    law = _law(open_loop_until_s=1.0, open_loop=OpenLoop(1, OpenLoopGains(u=[0.9])))
    assert law.step(0.0, 0.0, [0.0], [10.0], [0.0]) == [0.9] and not law.closed_loop
    u = law.step(1.0, 1.0, [0.0], [10.0], [0.0])
    assert law.closed_loop and u[0] > 0.9


def test_xhat_integrates_the_applied_voltage_with_measured_dt():
    law = _law(lo=0.0, hi=2.0)
    law.step(0.0, 0.0, [0.0], [10.0], [0.0])  # u saturates at 2 V
    law.step(0.5, 0.5, [0.0], [10.0], [0.0])  # xhat advanced over the measured 0.5 s with 2 V
    assert law.xhat[0] == pytest.approx(M1.step([0.0], [2.0], 0.5)[0])


def test_metrics_keep_ss_erms_finite_across_a_sensor_fault():
    from rigd.control.metrics import TankStats

    s = TankStats(window=(0.0, 10.0))
    for k, y in enumerate([9.0, float("nan"), 11.0, float("inf")]):
        s.add(k * 0.1, y, 10.0, 1.0)
    r = s.result()
    assert r["ss_erms"] == 1.0 and r["ss_bad_samples"] == 2


class _Spy:
    """A law (or the open-loop source) that records what the step hands it, then answers as
    the real one does."""

    def __init__(self, real):
        self.real, self.updates, self.adapts = real, [], []

    def __getattr__(self, name):
        return getattr(self.real, name)

    def update(self, e, F, dhat_dot, yr_dot, t_c):
        u = self.real.update(e, F, dhat_dot, yr_dot, t_c)
        self.updates.append((list(e), list(F), list(dhat_dot), list(u)))
        return u

    def adapt(self, dt, u, saturated):
        self.adapts.append((dt, list(u), list(saturated)))
        return self.real.adapt(dt, u, saturated)


levels = st.floats(-1.0, 40.0, allow_nan=False)


@settings(max_examples=30, deadline=None)
@given(kind=st.sampled_from(controllers.kinds()), tanks=st.sampled_from([1, 2]),
       ys=st.lists(st.tuples(levels, levels), min_size=2, max_size=30),
       dt=st.sampled_from([1e-3, 0.01, 0.013]), open_until=st.sampled_from([0.0, 0.05]),
       u_max=st.sampled_from([3.0, 12.0, 1000.0]))
def test_step_is_built_from_the_model_the_observer_and_the_law(kind, tanks, ys, dt,
                                                                open_until, u_max):
    """ControlLaw.step (compiled here, when built) against the functions it calls: xhat by the
    model's RK4 (74) with the applied u, dhat by the DO's ZOH step with the previous y, the law
    handed e (25), F(xhat) and dhat_dot, adapting over dt with what was applied, and u its
    output clamped to the pump range."""
    cfg = load(None, [f"controller.kind={kind}", f"rig.tanks={tanks}",
                      f"open_loop.until_s={open_until}", f"pumps.u_max={u_max}"])
    law = build.law(cfg)
    law.controller, law.open_loop = _Spy(law.controller), _Spy(law.open_loop)
    model, obs, lim = law.model, law.observer, law.limits
    y_prev = None
    for k, (a, b) in enumerate(ys):
        y, yr, yrd = [a, b][:tanks], [10.0, 5.0][:tanks], [0.1, 0.0][:tanks]
        x0, d0, u0, sat0 = list(law.xhat), list(law.dhat), list(law.u), list(law.saturated)
        adapting, h = law.closed_loop, dt if k else 0.0
        n_adapts = len(law.controller.adapts)
        u = law.step(k * dt, h, y, yr, yrd)
        xhat, dhat, dhat_dot = list(law.xhat), list(law.dhat), list(law.dhat_dot)  # arrays
        if y_prev is not None:
            assert xhat == model.step(x0, u0, h)
            assert dhat == obs.step(y_prev, x0, d0, h)
        assert dhat_dot == obs.rate(y, xhat, dhat)
        assert (law.controller.adapts[-1] == (h, u0, sat0)) if adapting and y_prev is not None \
            else len(law.controller.adapts) == n_adapts
        src = law.open_loop if k * dt < open_until else law.controller
        e, F, dd, u_raw = src.updates[-1]
        assert e == [yi - ri for yi, ri in zip(y, yr)]
        assert F == model.F(xhat) and dd == dhat_dot and u_raw == law.u_raw
        assert u == [min(max(v, lo), hi) for v, lo, hi in zip(u_raw, lim.u_min, lim.u_max)]
        assert law.saturated == [ui != vi for ui, vi in zip(u, u_raw)]
        y_prev = y


SUBCLASSES = r"""
import json
from rigd.control.controllers.ablsmc import ABLSMC, AblsmcGains
from rigd.control.law import ControlLaw, Limits
from rigd.control.model import TankModel
from rigd.control.observer import OutputDO


class Halved(ABLSMC):  # a plugin's variant that overrides update(): the step calls it
    def update(self, e, F, dhat_dot, yr_dot, t_c):
        return [0.5 * v for v in super().update(e, F, dhat_dot, yr_dot, t_c)]


class HalvedC(ABLSMC):  # one that overrides update_c(): the step calls it as C does its base's
    def update_c(self, e, F, dhat_dot, yr_dot, t_c):
        return [0.5 * v for v in super().update_c(e, F, dhat_dot, yr_dot, t_c)]


out = {}
for name, cls in (("plain", ABLSMC), ("update", Halved), ("update_c", HalvedC)):
    law = ControlLaw(TankModel((-0.1795,), (0.1944,)), OutputDO(15.0),
                     cls((0.1944,), AblsmcGains()), Limits((-1e3,), (1e3,)))
    rows = [list(law.step(0.0, 0.0, [1.0], [10.0], [0.0]))]
    law.controller = cls((0.1944,), AblsmcGains())  # a law set later is called alike
    law.closed_loop = False
    rows.append(list(law.step(0.01, 0.01, [1.1], [10.0], [0.0])))
    out[name] = rows
print(json.dumps(out))
"""


@pytest.mark.parametrize("pure", [False, True], ids=["compiled", "pure"])
def test_a_subclass_of_a_built_in_law_is_called_through_its_override(pure):
    """A Python subclass of a built-in law: the step honours an override of update() (called
    as Python, with lists) and one of update_c() (called as C calls its base's), in both
    builds, for the law it was built with and one set later (the controller's setter)."""
    from conftest import run_both_ways

    got = run_both_ways(SUBCLASSES, pure)
    for name in ("update", "update_c"):
        assert got[name] == [[0.5 * v for v in row] for row in got["plain"]], (name, got)
    assert all(v != 0.0 for row in got["plain"] for v in row), got  # halving shows


def test_what_the_step_refills_in_place_cannot_be_assigned():
    """xhat, dhat, dhat_dot and ABLSMC's sigma, phi and g are read through views the step and
    the law refill as C: an assignment would leave them behind (the step on, the record and a
    state file on the new object), so it is an AttributeError; a state file's estimates go in
    through resume()."""
    law = build.law(load(None, []))
    for obj, name in ((law, "xhat"), (law, "dhat"), (law, "dhat_dot"),
                      (law.controller, "sigma"), (law.controller, "phi"), (law.controller, "g")):
        with pytest.raises(AttributeError):
            setattr(obj, name, [0.0, 0.0])
    law.resume([3.0, 4.0], [0.5, -0.5])
    assert list(law.xhat) == [3.0, 4.0] and list(law.dhat) == [0.5, -0.5] and law.closed_loop
    with pytest.raises(ValueError, match="need 2 value"):
        law.resume([3.0], [0.5])
