"""The sim plant's hand-inlined hot paths hold the same bits as the code they stand for: its
uncoupled and orifice fast paths against its general RK4 stage code."""

from hypothesis import given, settings
from hypothesis import strategies as st

from rigd.drivers.sim.plant import Plant, PlantParams


@settings(max_examples=40, deadline=None)
@given(n=st.sampled_from([1, 2]), h0=st.tuples(st.floats(0.0, 30.0), st.floats(0.0, 30.0)),
       u=st.lists(st.tuples(st.floats(-2.0, 15.0), st.floats(-2.0, 15.0)), min_size=1,
                  max_size=20),
       span=st.sampled_from([1e-3, 0.01, 0.037]), max_step=st.sampled_from([1e-3, 0.01]))
def test_plant_fast_path_is_bit_identical_to_the_general_rk4(n, h0, u, span, max_step):
    pr = PlantParams(k_odd=(-0.1795, -0.2)[:n], k_even=(0.1944, 0.21)[:n], h0=h0[:n],
                     coupling="off", max_step_s=max_step, u_min=-5.0, u_max=20.0)
    _fast_path_matches_rk4(pr, [cmd[:n] for cmd in u], span, max_step, coupled=False)


def _fast_path_matches_rk4(pr, u, span, max_step, coupled):
    """advance_to (its fast path) against _rk4's sub-steps, command after command."""
    fast, slow = Plant(pr), Plant(pr)
    for k, cmd in enumerate(u):
        fast.command(list(cmd))
        slow.command(list(cmd))
        t = (k + 1) * span
        fast.advance_to(t)
        steps = max(1, int((t - slow.t) / max_step + 0.999999))  # advance_to's sub-steps
        dt = (t - slow.t) / steps
        for _ in range(steps):
            slow._rk4(dt, coupled)
        slow.p, slow.t = list(slow.cmd), t
        assert fast.h == slow.h


@settings(max_examples=40, deadline=None)
@given(h0=st.tuples(st.floats(0.0, 30.0), st.floats(0.0, 30.0)),
       u=st.lists(st.tuples(st.floats(-2.0, 15.0), st.floats(-2.0, 15.0)), min_size=1,
                  max_size=20),
       span=st.sampled_from([1e-3, 0.01, 0.037]), max_step=st.sampled_from([1e-3, 0.01]),
       k_o=st.sampled_from([0.05, 0.1269, 2.0]))
def test_plant_orifice_path_is_bit_identical_to_the_general_rk4(h0, u, span, max_step, k_o):
    """The default job's plant after the valve opens: _orifice_steps against _rk4's stages."""
    pr = PlantParams(h0=h0, coupling="orifice", coupling_open_s=0.0, orifice_k=k_o,
                     max_step_s=max_step, u_min=-5.0, u_max=20.0)
    _fast_path_matches_rk4(pr, u, span, max_step, coupled=True)
