"""Chaos on the links (tests/support/chaos_links.py): the daemon and `rigd emulate` as real processes,
the emulator SIGKILLed (the device dies and its link vanishes) or SIGSTOPped (the device hangs)
mid-run with the pumps on, for each protocol that crosses a process boundary.

Each run must end in exit 3 within a generous wall-time bound (a hang check, not a timing
figure: the measured times are the tool's table), with no traceback, the summary printed, and
an MCAP log that is complete and readable and holds the driver's error event and every tick.
0 V cannot be in the log's last sample here: with the device dead or hung nothing reaches the
pumps, so the 0 V is the device's own watchdog (checked when the hung device is thawed).
"""

from __future__ import annotations


import pytest

from support import chaos_links as chaos

CASES = [(n, a) for n in chaos.NAMES for a in chaos.ACTIONS]
HANG_S = 30.0  # beyond the driver's own bound: time for a loaded machine, then it is a hang


@pytest.mark.parametrize("name, action", CASES, ids=[f"{n}-{a}" for n, a in CASES])
def test_emulator_dies_mid_run(name, action, tmp_path):
    r = chaos.run_case(name, action, tmp_path)
    assert r["exit_code"] == 3, r["stderr"]
    assert r["exit_s"] < r["bound_s"] + HANG_S, r
    assert not r["traceback"], r["stderr"]
    s = r["summary"]
    assert s is not None and s["exit_code"] == 3, r["stderr"]
    assert s["stop_reason"].startswith("driver fault"), s["stop_reason"]
    errors = [e["code"] for e in s["events"] if e["severity"] == "error"]
    assert errors == [r["expect_code"]], s["events"]
    assert "rigd: driver fault" in r["stderr"], r["stderr"]
    # the log: closed by the daemon, nothing lost, every tick in it, the event in it
    assert r["log_closed"] and r["losses"] == [], r
    # at least the ticks that turned the pumps on (how many more ran before the signal is the
    # machine's load: the kill lands 0.3 s of wall time after the emulator saw the pumps on)
    assert r["samples"] == s["ticks"] == r["indexed_samples"] > 0, r
    assert r["last_error"] == r["expect_code"], r
    if action == "freeze":  # thawed after the daemon's exit: the device zeroes its own pumps
        line = r["watchdog"]
        assert line is not None and line.endswith("-> [0.000, 0.000] V"), line
