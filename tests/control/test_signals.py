"""The excitation signals (staircase, PRBS, chirp): their values worked out by hand, PRBS as
an m-sequence that is a pure function of (seed, t), and their TOML forms."""

import math
import random

import pytest
from pydantic import TypeAdapter, ValidationError

from rigd.control import signals
from rigd.control.signal_spec import SignalSpec


def test_staircase_steps_at_at_s_then_every_step_s_and_holds():
    s = signals.Staircase(start=1.0, step=0.5, step_s=10.0, steps=3, at_s=5.0)
    assert [s(t)[0] for t in (0.0, 4.99, 5.0, 14.99, 15.0, 25.0, 1e4)] == \
        [1.0, 1.0, 1.5, 1.5, 2.0, 2.5, 2.5]
    assert s(7.0)[1] == 0.0


@pytest.mark.parametrize("order", sorted(signals.PRBS_TAPS))
def test_prbs_taps_give_a_maximal_length_sequence(order):
    """An m-sequence: period 2^n - 1 (no shorter one), 2^(n-1) ones."""
    bits = signals.m_sequence(order, 0)
    n = (1 << order) - 1
    assert len(bits) == n and sum(bits) == (n + 1) // 2
    for p in (d for d in range(1, n) if n % d == 0):
        assert bits[p:] + bits[:p] != bits


def test_prbs_is_a_pure_function_of_seed_and_t():
    a, b = signals.Prbs(1.0, 4.0, 2.0, order=7, seed=3), signals.Prbs(1.0, 4.0, 2.0, order=7,
                                                                       seed=3)
    ts = [k * 0.01 for k in range(30000)]
    forward = [a(t)[0] for t in ts]
    shuffled = ts[:]
    random.Random(1).shuffle(shuffled)
    by_t = dict(zip(shuffled, (b(t)[0] for t in shuffled)))
    assert forward == [by_t[t] for t in ts]  # no state: any order of calls, the same values
    assert set(forward) == {1.0, 4.0}
    assert forward != [signals.Prbs(1.0, 4.0, 2.0, order=7, seed=4)(t)[0] for t in ts]
    assert a(254.0 + 1.0) == a(1.0)  # the period: 127 bits of 2 s
    assert signals.Prbs(1.0, 4.0, 2.0, at_s=10.0)(9.99) == (1.0, 0.0)  # low before at_s


def test_chirp_sweeps_linearly_and_its_derivative_is_the_slope():
    c = signals.Chirp(offset=3.0, amplitude=1.0, f0_hz=0.01, f1_hz=0.1, duration_s=100.0,
                      at_s=20.0)
    assert c(10.0) == (3.0, 0.0)
    for t in (20.5, 50.0, 119.0, 150.0):
        h = 1e-5
        slope = (c(t + h)[0] - c(t - h)[0]) / (2 * h)
        assert c(t)[1] == pytest.approx(slope, rel=1e-5, abs=1e-7)
    # instantaneous frequency f0 + (f1 - f0) tau / T: zero crossings 1 / (2 f) apart
    # at tau = 50 s (f = 0.055 Hz) and, after the sweep, at f1
    cross = [t / 100 for t in range(2000, 20000) if (c(t / 100)[0] - 3.0) *
             (c((t + 1) / 100)[0] - 3.0) <= 0]
    late = [b - a for a, b in zip(cross, cross[1:]) if a > 125.0]
    assert late and all(d == pytest.approx(5.0, abs=0.02) for d in late)


def test_signal_specs_build_and_refuse_bad_keys():
    ta = TypeAdapter(SignalSpec)
    s = ta.validate_python({"kind": "prbs", "low": 1.0, "high": 2.0, "bit_s": 3.0, "seed": 9})
    assert s.build()(0.0)[0] in (1.0, 2.0) and s.build().order == 10
    seg = ta.validate_python({"kind": "piecewise", "segments": [
        {"start_s": 0.0, "kind": "constant", "value": 0.0},
        {"start_s": 10.0, "kind": "staircase", "start": 1.0, "step": 1.0, "step_s": 5.0,
         "steps": 2, "at_s": 10.0},
        {"start_s": 30.0, "kind": "chirp", "amplitude": 1.0, "f0_hz": 0.0, "f1_hz": 0.1,
         "duration_s": 60.0, "at_s": 30.0}]}).build()
    assert [seg(t)[0] for t in (5.0, 10.0, 16.0, 30.0)] == [0.0, 2.0, 3.0, 0.0]
    for bad in ({"kind": "prbs", "low": 0, "high": 1, "bit_s": 1, "order": 2},
                {"kind": "staircase", "step": 1, "step_s": 0},
                {"kind": "chirp", "amplitude": 1, "f0_hz": -1, "f1_hz": 1, "duration_s": 1}):
        with pytest.raises(ValidationError):
            ta.validate_python(bad)
    assert math.isfinite(signals.Chirp(0.0, 1.0, 0.0, 0.0, 1.0)(5.0)[0])
