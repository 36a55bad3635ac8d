"""The tick's hand-inlined hot path holds the same bits as the module functions it stands
for: ControlLaw.step against the composition of observer.py / model.py calls (the sim plant's
integrator is written once: tests/test_sim_plant.py)."""

import copy

from hypothesis import given, settings
from hypothesis import strategies as st

from rigd.config import load
from rigd import build
from rigd.control import controllers

KINDS = controllers.kinds()


def reference_step(law, t, dt, y, yr, yr_dot):
    """ControlLaw.step as the plain composition of the modules' functions."""
    if law._y is not None and dt > 0.0:
        law.dhat = law.observer.step(law._y, law.xhat, law.dhat, dt)
        law.xhat = law.model.step(law.xhat, law.u, dt)
        if law.closed_loop:
            law.held = law.controller.adapt(dt, law.u, law.saturated)
    law._y = y
    dd = law.dhat_dot = law.observer.rate(y, law.xhat, law.dhat)
    e = [yi - ri for yi, ri in zip(y, yr)]
    F = law.model.F(law.xhat)
    if t < law.open_loop_until_s:
        u_raw = law.open_loop.update(e, F, dd, yr_dot, t)
    else:
        if not law.closed_loop:
            law.closed_loop, law._t0 = True, t
            law.controller.start(e, F, dd, yr_dot, law.u)
        u_raw = law.controller.update(e, F, dd, yr_dot, t - law._t0)
    law.u_raw = u_raw
    law.u = [min(max(v, a), b) for v, a, b in zip(u_raw, law.limits.u_min, law.limits.u_max)]
    law.saturated = [ui != vi for ui, vi in zip(law.u, u_raw)]
    return law.u


levels = st.floats(-1.0, 40.0, allow_nan=False)


@settings(max_examples=30, deadline=None)
@given(kind=st.sampled_from(KINDS), tanks=st.sampled_from([1, 2]),
       ys=st.lists(st.tuples(levels, levels), min_size=2, max_size=40),
       dt=st.sampled_from([1e-3, 0.01, 0.013]), open_until=st.sampled_from([0.0, 0.05]),
       u_max=st.sampled_from([3.0, 12.0, 1000.0]))
def test_control_law_step_is_bit_identical_to_the_module_composition(kind, tanks, ys, dt,
                                                                     open_until, u_max):
    cfg = load(None, [f"controller.kind={kind}", f"rig.tanks={tanks}",
                      f"open_loop.until_s={open_until}", f"pumps.u_max={u_max}"])
    fast = build.law(cfg)
    ref = copy.deepcopy(fast)
    for k, (a, b) in enumerate(ys):
        y = [a, b][:tanks]
        yr, yrd = [10.0, 5.0][:tanks], [0.1, 0.0][:tanks]
        t = k * dt
        assert fast.step(t, dt if k else 0.0, y, yr, yrd) == \
            reference_step(ref, t, dt if k else 0.0, y, yr, yrd)
        for attr in ("xhat", "dhat", "dhat_dot", "u_raw", "saturated", "held"):
            assert getattr(fast, attr) == getattr(ref, attr), attr
        assert repr(fast.controller.sigma) == repr(ref.controller.sigma)  # NaN-safe
        assert repr(fast.law_fields()) == repr(ref.law_fields())
