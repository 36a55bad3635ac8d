"""A real daemon on the simulated rig, driven through its real socket with `rigd ctl`, on the
wall clock and on the virtual clock at a speed factor. Each command's reply names the rig time
of the tick that applied it; the MCAP log has its event at that tick and its effect in that
tick's sample. Every invalid request is refused with the field named and changes nothing."""

import json

import numpy as np
import pytest

from rigd.api.client import RpcFailed
from rigd.logs.parts import read_log

from support.api_daemon import Daemon, at

SETS = ("open_loop.until_s=0.0", "loop.progress_s=0")


def _ok(d, *args):
    r = d.ctl("--json", *args)
    assert r.returncode == 0, (args, r.stderr)
    return json.loads(r.stdout)


def _refused(d, *args, field):
    r = d.ctl(*args)
    assert r.returncode == 2, (args, r.returncode, r.stderr)
    assert field in r.stderr, (args, r.stderr)
    return r.stderr


def _effects(d, replies):
    """The log read back: each reply's tick has its command's event."""
    log = read_log(d.log)
    cmds = [e for e in log.events if e[2].startswith("cmd_")]
    for method, rep in replies:
        assert any(e[2] == f"cmd_{method}" and e[0] == rep["t"] for e in cmds), (method, rep)
    return log


def test_every_command_through_rigd_ctl_on_the_wall_clock(tmp_path):
    with Daemon(tmp_path, *SETS) as d:
        d.wait_ready()
        st = _ok(d, "status")
        assert st["state"] == "running" and st["mode"] == "auto" and st["log"] == str(d.log)
        w = d.ctl("watch", "--rate", "20", "--count", "3")  # not a tty: a line per update
        lines = w.stdout.splitlines()
        assert w.returncode == 0 and len(lines) == 3, w
        assert all("closed loop, ablsmc" in x and " y2 " in x and "late" in x for x in lines)
        r = []
        _refused(d, "ref", "3", "12", field="tank")
        _refused(d, "gains", "C=-1", field="gains.C: Input should be greater than or equal to 0.000001")
        _refused(d, "gains", "Cx=1", field="gains.Cx: unknown key")
        _refused(d, "switch", "pid", field="kind: Input should be")
        _refused(d, "manual", "1", "2", "3", field="u: List should have at most 2 items")
        _refused(d, "resume", field="not held")
        _refused(d, "ref", "1", '{kind="sine", offset=10}', field="signal.amplitude: Field "
                 "required")
        r.append(("set_reference", _ok(d, "ref", "1", "12")))
        r.append(("set_gains", _ok(d, "gains", "w=0.2", "--reset")))
        assert r[-1][1]["state"] == {"beta": [0.5], "kappa": [0.5]}
        r.append(("switch_controller", _ok(d, "switch", "pi", "tau_c_s=2")))
        r.append(("manual", _ok(d, "manual", "3", "2")))
        r.append(("hold", _ok(d, "hold", "--reason", "checking a valve")))
        r.append(("resume", _ok(d, "resume")))
        r.append(("auto", _ok(d, "auto")))
        r.append(("mark", _ok(d, "mark", "valve", "checked")))
        st = _ok(d, "status")
        assert st["controller"]["kind"] == "pi" and st["controller"]["gains"]["tau_c_s"] == 2
        assert st["commands"] == {"applied": 8, "rejected": 7, "queued": 0}
        assert _ok(d, "summary")["controller"] == "ablsmc"  # the run's configured law
        r.append(("stop", _ok(d, "stop")))
        assert d.wait() == 0, d.err[-2000:]
    log = _effects(d, r)
    s = log.samples
    t = dict(r)
    i = at(log, t["set_reference"]["t"])
    assert s["yr1"][i] == 12.0 and s["yr1"][i - 1] == 10.0
    i = at(log, t["set_gains"]["t"])
    assert abs(s["beta"][i] - 0.5) < abs(s["beta"][i - 1] - 0.5)
    i = at(log, t["switch_controller"]["t"])
    assert np.isnan(s["integral1"][i - 1]) and np.isfinite(s["integral1"][i])
    i = at(log, t["manual"]["t"])
    assert (s["u1"][i], s["u2"][i]) == (3.0, 2.0) and not s["closed_loop"][i]
    i = at(log, t["hold"]["t"])
    assert (s["u1"][i], s["u2"][i]) == (0.0, 0.0)
    i = at(log, t["resume"]["t"])  # held from manual: its voltages again
    assert (s["u1"][i], s["u2"][i]) == (3.0, 2.0)
    i = at(log, t["auto"]["t"])
    assert s["closed_loop"][i] and abs(s["u1"][i] - 3.0) < 1e-9  # PI, bumpless
    marks = [e for e in log.events if e[2] == "cmd_mark"]
    assert '"note":"valve checked"' in marks[0][3] and "(rigd ctl)" in marks[0][3]
    ending = [e for e in log.events if e[2] == "stopped"]
    assert ending and "rigd ctl stop from uid" in ending[0][3]
    assert not any(e[2].startswith("cmd_") and e[0] not in [x["t"] for _, x in r]
                   for e in log.events)  # a refused request left no command in the log
    assert "Traceback" not in d.err


def test_commands_on_the_virtual_clock_at_a_speed_factor(tmp_path):
    with Daemon(tmp_path, *SETS, "loop.speed=3.0", clock="virtual", duration=300.0) as d:
        d.wait_ready()
        assert _ok(d, "status")["loop"]["clock"] == "virtual"
        r = [("set_reference", _ok(d, "ref", "2", "6", "--rate", "0.5")),
             ("switch_controller", _ok(d, "switch", "asmc")),
             ("manual", _ok(d, "manual", "2.5", "1.5")),
             ("stop", _ok(d, "stop", "--reason", "done"))]
        assert d.wait() == 0, d.err[-2000:]
    log = _effects(d, r)
    s = log.samples
    i = at(log, r[0][1]["t"])
    j = at(log, r[1][1]["t"])
    assert np.abs(np.diff(s["yr2"][i - 1:j])).max() <= 0.5 * 0.01 + 1e-12  # rate-limited
    assert np.isfinite(s["beta"][j])
    i = at(log, r[2][1]["t"])
    assert (s["u1"][i], s["u2"][i]) == (2.5, 1.5)


def test_a_raw_request_names_every_bad_field(tmp_path):
    with Daemon(tmp_path, *SETS) as d:
        d.wait_ready()
        with d.client() as c:
            with pytest.raises(RpcFailed) as err:
                c.call("set_reference", {"tank": 0, "signal": "high", "rate_cm_s": -1})
            fields = {f["field"] for f in err.value.data}
            assert err.value.code == -32602
            assert {"tank", "rate_cm_s"} <= fields and any(f.startswith("signal") for f in fields)
            with pytest.raises(RpcFailed) as err:
                c.call("fly")
            assert err.value.code == -32601 and "known: status" in err.value.message
            assert c.call("status")["commands"]["applied"] == 0
        d.stop()


def test_ctl_finds_the_daemon_by_itself_or_says_why(tmp_path):
    import os
    import subprocess

    from support.api_daemon import RIGD, ROOT

    env = {**os.environ, "XDG_RUNTIME_DIR": str(tmp_path)}
    r = subprocess.run([*RIGD, "ctl", "status"], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 3 and "no running rigd daemon found" in r.stderr
