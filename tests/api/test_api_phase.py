"""The operator view tells the truth about what acts on the pumps: `rigd ctl status` and
`rigd ctl watch`, as real processes against a real daemon on the simulated rig (wall clock),
name the phase (open loop until t, closed loop, manual, hold) and the law with its own gains; a
rate-limited reference asked while the loop is open is held and ramps from the tank's level
once it closes (the MCAP log shows it); the summary and the replay name the laws that ran and
when."""

import json
import subprocess
import time

import numpy as np

from rigd.logs.parts import read_log

from support.api_daemon import RIGD, ROOT, Daemon, at

UNTIL_S = 20.0  # the open-loop phase: long enough for the first commands on a loaded machine


def _out(d, *args) -> str:
    r = d.ctl(*args)
    assert r.returncode == 0, (args, r.returncode, r.stderr)
    return r.stdout


def _closed(d, timeout_s: float = 90.0) -> dict:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        with d.client() as c:
            st = c.call("status")
        if st["phase"]["name"] == "closed_loop":
            return st
        time.sleep(0.2)
    raise AssertionError(f"the loop did not close: {st['phase']}")


def test_status_watch_and_summary_name_the_phase_and_the_law(tmp_path):
    with Daemon(tmp_path, f"open_loop.until_s={UNTIL_S}", "loop.progress_s=0",
                duration=600.0) as d:
        d.wait_ready()
        st = _out(d, "status")
        assert f"phase: open loop until {UNTIL_S:g} s, then ablsmc" in st, st
        assert "law ablsmc (not acting yet): C=30.5" in st, st
        ref = json.loads(_out(d, "--json", "ref", "1", "12", "--rate", "0.5"))
        assert "the ramp starts from the tank's level when the loop closes (at 20 s)" \
            in ref["ramp"], ref
        assert "(held: the ramp starts when the loop closes)" in _out(d, "status")
        lines = _out(d, "watch", "--rate", "20", "--count", "2").splitlines()
        assert len(lines) == 2 and all(f"open loop until {UNTIL_S:g} s, then ablsmc" in x
                                       for x in lines), lines
        _closed(d)
        lines = _out(d, "watch", "--rate", "20", "--count", "2").splitlines()
        assert all("closed loop, ablsmc" in x for x in lines), lines
        _out(d, "switch", "pi")
        st = _out(d, "status")
        assert "phase: closed loop, pi" in st and "law pi" in st and "tau_c_s=" in st, st
        assert "C=30.5" not in st  # ABLSMC's gains are not PI's
        _out(d, "manual", "2", "2")
        assert "phase: manual (pi on auto)" in _out(d, "status")
        _out(d, "hold")
        assert "phase: hold (pi on resume)" in _out(d, "status")
        _out(d, "resume")
        _out(d, "auto")
        assert "phase: closed loop, pi" in _out(d, "status")
        _out(d, "stop")
        assert d.wait() == 0, d.err[-2000:]
    head = d.out.splitlines()[0]
    assert head.startswith(f"rigd run: open loop 0.0-{UNTIL_S:.1f} s, ablsmc {UNTIL_S:.1f}-"), head
    assert ", pi " in head and ", manual " in head and ", hold " in head, head
    log = read_log(d.log)
    s = log.samples
    (cmd,) = [e for e in log.events if e[2] == "cmd_set_reference"]
    (start,) = [e for e in log.events if e[2] == "ramp_started"]
    i, j = at(log, cmd[0]), at(log, start[0])
    assert s["t"][j] >= UNTIL_S and s["closed_loop"][j] and not s["closed_loop"][j - 1]
    held = s["yr1"][i:j]
    assert np.all(held == held[0]), "the reference moved while the loop was open"
    assert abs(s["yr1"][j] - s["y1"][j - 1]) < 0.5 * 0.01 + 1e-9  # from the level, one step
    closed = (s["t"] >= UNTIL_S) & (s["t"] < UNTIL_S + 4.0)
    assert s["u1"][closed].max() < 6.0  # no closing on a step: pump 1 far from its 12 V
    r = subprocess.run([*RIGD, "replay", "--json", str(d.log)], cwd=ROOT, capture_output=True,
                       text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr
    laws = [(p["phase"], p["law"]) for p in json.loads(r.stdout)["laws"]]
    assert laws == [("open_loop", "ablsmc"), ("closed_loop", "ablsmc"), ("closed_loop", "pi"),
                    ("manual", "pi"), ("hold", "pi"), ("manual", "pi"), ("closed_loop", "pi")]
