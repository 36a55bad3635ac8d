"""Chaos (tests/support/chaos.py): a hostile driver plugin, signals at each phase of a run and a stopped
or killed log writer, each against the daemon as a real process. Each case: the exit code, no
hang (a generous wall-time bound, never a timing claim: the table prints the figures), no
traceback, the event naming the cause, 0 V as the last logged sample wherever the pumps could
still be reached, and `rigd replay` of the log giving the live run's stop reason and exit code.
"""

import pytest

from support import chaos

# no wait on the way out is unbounded: detection (<= 5 s in every case) plus the way out
# (rigd.run.way_out_s), plus slack for a loaded machine
BOUND_S = 5.0 + chaos.WAY_OUT_S + 20.0


@pytest.mark.parametrize("case", chaos.CASES, ids=[c.name for c in chaos.CASES])
def test_chaos_case(case, tmp_path):
    o = chaos.run_case(case, tmp_path)
    assert not o.hung, f"{case.name}: the daemon hung\n{o.stderr[-2000:]}"
    assert o.exit_code == case.exit_code, o.stderr[-2000:]
    assert not o.traceback, o.stderr
    assert o.to_exit_s is not None and o.to_exit_s < BOUND_S, o.to_exit_s
    assert case.event in o.events, (o.events, o.stderr[-2000:])
    if o.summary is not None:
        assert o.summary["exit_code"] == case.exit_code
        assert case.event in [e["code"] for e in o.summary["events"]]
    else:  # the watchdog's last resort prints no summary; it says why on stderr
        assert not case.summary and "driver fault (timeout)" in o.stderr
    assert o.sealed == case.sealed, o.log_events
    if case.zero_last:
        assert o.last_u is not None and all(u == 0.0 for u in o.last_u), o.last_u
        assert o.zeroed  # and the driver was sent 0 V
    if case.sealed == "daemon":  # the log holds it all; replay rebuilds the live ending
        if not case.event.startswith("mcap_"):  # (the log's own end cannot be in it)
            assert case.event in o.log_events, o.log_events
        assert o.replay is not None and o.replay[1] == case.exit_code, o.replay
        if o.summary is not None and o.lost == 0:
            assert o.replay[0] == o.summary["stop_reason"]
    if case.log_reader == "mcap":  # the mcap package's own indexed reader agrees
        assert o.mcap["mcap_samples"] == o.samples and o.mcap["mcap_events"] == o.log_events
    if case.act is chaos.sig_in_open:  # start-up: the driver closed, the log says why
        assert o.driver_closed and o.log_bytes > 0 and o.samples == 0
        assert o.log_events == ["stopped"] and "during driver open" in o.summary["stop_reason"]
