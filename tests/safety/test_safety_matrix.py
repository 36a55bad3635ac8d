"""The fault matrix (tests/support/fault_matrix.py): each injected fault x each supervisor policy, on the
virtual clock, judged from the run's real MCAP log read back."""


import pytest

from support import fault_matrix as fm

CELLS = [(c, p) for c in fm.CASES + fm.BENIGN for p in fm.POLICIES]


@pytest.mark.parametrize("case, policy", CELLS, ids=[f"{c.name}-{p}" for c, p in CELLS])
def test_fault_cell(case, policy, tmp_path):
    r = fm.run_case(case, policy, tmp_path / "run.mcap")
    assert r["exit_code"] == fm.expected_exit(case, policy), r
    # every tick is in the log, in order, up to the end (the trip tick included)
    assert r["logged"] == r["ticks"] == r["mcap_samples"] and r["seq_contiguous"], r
    assert r["mcap_events"] == r["events"]  # the indexed reader sees the same events
    assert r["commanded_end"] == [0.0, 0.0]
    assert r["last_u_zero"] and r["replay_same"], r  # every ending: 0 V last; replay agrees
    if not case.cause and not case.driver_fault:
        assert not any(e.startswith(("safety_", "driver_")) or e == "state_tripped"
                       for e in r["events"]), r
        return
    assert r["detect_ticks"] is not None and 1 <= r["detect_ticks"] <= case.max_ticks, r
    if case.driver_fault:
        assert f"driver_{case.driver_fault}" in r["events"]
        return
    assert r["cause"] == case.cause, r
    assert f"safety_{case.cause}" in r["events"] and "state_tripped" in r["events"]
    assert r["zero_at_trip"] and r["logged_through_trip"], r
    assert r["events"][-1] == "state_stopped"
    if policy == "hold" and fm.expected_exit(case, policy) == 0:
        # resumed once healthy (a plausible wrong value can be accepted, then trip again)
        states = [e for e in r["events"] if e.startswith("state_")]
        assert states.count("state_running") >= 2 and states[-2] == "state_running", states
