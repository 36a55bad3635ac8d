"""The [[commands]] schedule: the live commands at set rig times, on the virtual clock, through
the same path as the endpoint's. Each command's effect is in the MCAP log at the tick of its
event; a rerun gives the same samples; replay lists every command applied."""

import math
import subprocess
import sys

import numpy as np
import pytest

from rigd.config import ConfigError, load
from rigd.run import execute
from rigd.logs.parts import read_log

from support.api_daemon import ROOT, at

SCHEDULE = """
[rig]
duration_s = 40.0
[reference]
tank1 = { kind = "constant", value = 8.0 }
tank2 = { kind = "constant", value = 4.0 }
[open_loop]
until_s = 0.0
[[commands]]
at_s = 5.0
method = "set_reference"
params = { tank = 1, signal = 10.0 }
[[commands]]
at_s = 8.0
method = "set_reference"
params = { tank = 2, signal = 5.0, rate_cm_s = 0.2 }
[[commands]]
at_s = 10.0
method = "set_gains"
params = { gains = { rho1 = 0.0001, rho2 = 0.0001 }, reset = true }
[[commands]]
at_s = 12.0
method = "switch_controller"
params = { kind = "pi" }
[[commands]]
at_s = 15.0
method = "manual"
params = { u = [3.0, 2.0] }
[[commands]]
at_s = 17.0
method = "hold"
[[commands]]
at_s = 18.0
method = "resume"
[[commands]]
at_s = 19.0
method = "auto"
[[commands]]
at_s = 20.0
method = "mark"
params = { note = "after auto" }
[[commands]]
at_s = 21.0
method = "resume"
[[commands]]
at_s = 22.0
method = "set_reference"
params = { tank = 1, signal = 9.0, at_s = 23.5 }
[[commands]]
at_s = 25.0
method = "stop"
params = { reason = "end of the script" }
"""


def _run(tmp_path, name="s.mcap", text=SCHEDULE, sets=()):
    cfg_path = tmp_path / "sched.toml"
    cfg_path.write_text(text)
    log = tmp_path / name
    _, res = execute(load(cfg_path, [f"log.path='{log}'", *sets]), progress=False,
                     handle_signals=False)
    return res, read_log(log)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("sched"))


def _ev(log, code):
    return [e for e in log.events if e[2] == code]


def test_each_command_takes_effect_at_the_tick_of_its_event(run):
    res, log = run
    s = log.samples
    assert res.exit_code == 0 and res.stop_reason == ("stopped by rigd ctl stop from schedule: "
                                                      "end of the script")
    times = {e[2][4:]: e[0] for e in log.events if e[2].startswith("cmd_")}
    assert len([e for e in log.events if e[2].startswith("cmd_")]) == 11

    i = at(log, _ev(log, "cmd_set_reference")[0][0])
    assert s["yr1"][i - 1] == 8.0 and s["yr1"][i] == 10.0 and abs(s["t"][i] - 5.0) < 1e-9
    assert not np.any(s["yr_dot1"][: at(log, 22.0)])  # a step: no spike in yr_dot

    i = at(log, _ev(log, "cmd_set_reference")[1][0])  # rate-limited: yr continuous
    j = at(log, 14.0)
    dyr = np.abs(np.diff(s["yr2"][i - 1:j]))
    assert dyr.max() <= 0.2 * 0.01 + 1e-12 and s["yr2"][i - 1] == 4.0
    assert np.all(np.abs(s["yr_dot2"][i:j]) <= 0.2 + 1e-12) and s["yr_dot2"][i + 5] == 0.2
    assert s["yr2"][j] == 5.0 and s["yr_dot2"][j] == 0.0  # met the target: its own values

    i = at(log, times["set_gains"])  # reset: beta back to beta0, barely adapting after
    assert s["beta"][i - 1] != 0.5 and abs(s["beta"][i] - 0.5) < 1e-6

    i = at(log, times["switch_controller"])
    assert np.isnan(s["integral1"][i - 1]) and np.isfinite(s["integral1"][i])
    assert np.isfinite(s["beta"][i - 1]) and np.isnan(s["beta"][i])

    i, k = at(log, times["manual"]), at(log, times["hold"])
    assert list(s["u1"][i:k]) == [3.0] * (k - i) and list(s["u2"][i:k]) == [2.0] * (k - i)
    assert not s["closed_loop"][i:k].any() and s["closed_loop"][i - 1]

    r = at(log, times["resume"])  # held from manual: back to manual's voltages
    assert not s["u1"][k:r].any() and not s["u2"][k:r].any()
    assert s["u1"][r] == 3.0

    i = at(log, times["auto"])  # PI from manual: bumpless
    assert s["closed_loop"][i] and not s["closed_loop"][i - 1]
    assert abs(s["u1"][i] - s["u1"][i - 1]) < 1e-9 and abs(s["u2"][i] - s["u2"][i - 1]) < 1e-9

    assert _ev(log, "cmd_mark")[0][3].endswith('{"note":"after auto"}')
    (rej,) = _ev(log, "command_rejected")
    assert abs(rej[0] - 21.0) < 1e-9 and "resume by schedule: resume: not held" in rej[3]

    (later,) = _ev(log, "reference_set")  # asked at 22 s, effective at 23.5 s
    i = at(log, later[0])
    assert abs(later[0] - 23.5) < 1e-9 and s["yr1"][i - 1] == 10.0 and s["yr1"][i] == 9.0
    assert abs(s["t"][-1] - 25.0) < 0.05


def test_a_schedule_reruns_to_the_same_samples(run, tmp_path):
    _, first = run
    _, again = _run(tmp_path, "again.mcap")
    for f in ("y1", "y2", "yr1", "yr2", "u1", "u2", "xhat1", "dhat2", "beta", "integral1"):
        assert np.array_equal(first.samples[f], again.samples[f], equal_nan=True), f


def test_replay_lists_every_command_applied(run):
    _, log = run
    out = subprocess.run([sys.executable, "-m", "rigd", "replay", log.path], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "commands: 11 applied" in out.stdout
    for m in ("set_reference", "set_gains", "switch_controller", "manual", "hold", "resume",
              "auto", "mark", "stop"):
        assert f" s {m} by schedule" in out.stdout, m


@pytest.mark.parametrize("entry, message", [
    ('method = "set_reference"\nparams = { tank = 3, signal = 1.0 }',
     "commands[0].params.tank: Input should be 1 or 2"),
    ('method = "set_reference"\nparams = { tank = 1, signal = { kind = "sine" } }',
     "commands[0].params.signal.amplitude: Field required"),
    ('method = "launch"', "commands[0]: unknown method 'launch'"),
    ('method = "set_gains"\nparams = { gains = { C = -1 } }',
     "commands[0].params.gains.C: Input should be greater than or equal to 0.000001 (got -1) "
     "(the law then: ablsmc)"),
    ('method = "switch_controller"\nparams = { kind = "pid" }',
     "commands[0].params.kind: Input should be 'ablsmc'"),
    ('method = "mark"\nparams = { note = "" }', "commands[0].params.note: String should have"),
    ('method = "manual"\nparams = { u = [1.0, 2.0], extra = 1 }',
     "commands[0].params.extra: unknown key"),
])
def test_a_bad_entry_is_a_config_error_naming_the_field(tmp_path, entry, message, no_driver):
    p = tmp_path / "bad.toml"
    p.write_text(f"[[commands]]\nat_s = 1.0\n{entry}\n")
    with pytest.raises(ConfigError) as err:
        load(p)
    assert message in str(err.value)


def test_gains_are_checked_against_the_law_they_will_meet(tmp_path, no_driver):
    """After a scheduled switch to pi, an ABLSMC gain is not one of the active law's."""
    p = tmp_path / "bad.toml"
    p.write_text('[[commands]]\nat_s = 1.0\nmethod = "switch_controller"\nparams = { kind = '
                 '"pi" }\n[[commands]]\nat_s = 2.0\nmethod = "set_gains"\nparams = { gains = '
                 '{ C = 20.0 } }\n')
    with pytest.raises(ConfigError) as err:
        load(p)
    assert "commands[1].params.gains.C: unknown key" in str(err.value)
    assert "(the law then: pi)" in str(err.value)


def test_the_schedule_needs_no_endpoint(run):
    """An as-fast-as-possible virtual run opens no socket ([api] enabled = auto)."""
    _, log = run
    assert not _ev(log, "api_listening") and math.isfinite(float(log.samples["t"][-1]))


HELD_TRIP = """
[rig]
duration_s = 15.0
[open_loop]
until_s = 0.0
[safety]
policy = "hold"
[driver]
kind = "sim"
faults = [{ target = "sensor1", kind = "garbage", at_s = 5.0, for_s = 0.5 }]
[[commands]]
at_s = 4.0
method = "hold"
[[commands]]
at_s = 5.2
method = "resume"
"""


def test_resume_waits_for_the_supervisor_to_run_again(tmp_path):
    """Resumed while the supervisor is tripped (hold policy), the pumps stay at 0 V until it
    runs again, then the law takes over (the event `resumed` at that tick)."""
    _, log = _run(tmp_path, text=HELD_TRIP)
    s = log.samples
    (trip,) = [e for e in log.events if e[2] == "state_tripped"]
    (back,) = [e for e in log.events if e[2] == "state_running" and e[0] > trip[0]]
    (resumed,) = _ev(log, "resumed")
    assert 5.0 <= trip[0] < 5.2 < back[0] <= resumed[0] < back[0] + 0.02
    i, k = at(log, 4.0), at(log, resumed[0])
    assert not s["u1"][i:k].any() and not s["closed_loop"][i:k].any()
    assert s["closed_loop"][k] and s["u1"][k:].any()


def _burst(n: int, at_s: float) -> str:
    return "".join(f'[[commands]]\nat_s = {at_s}\nmethod = "mark"\nparams = {{ note = "m{i}" }}\n'
                   for i in range(n))


@pytest.mark.parametrize("clock", ["virtual", "wall"])
def test_a_burst_is_applied_a_share_a_tick_in_order_and_what_the_end_left_is_said(tmp_path,
                                                                                 clock):
    """3,000 marks due at one instant, 10 ticks before the end of a 1 kHz run: each tick applies
    its share (virtual clock: 64, the same every run; wall clock: a quarter of the period of
    wall time, so the loop keeps its rate), in the schedule's order; the entries the end left
    unapplied are counted in a warning, none lost unsaid."""
    n = 3000
    text = f"[rig]\nduration_s = 1.0\n[loop]\nrate_hz = 1000.0\nclock = \"{clock}\"\n" + \
        _burst(n, 0.99)
    _, log = _run(tmp_path, text=text)
    marks = _ev(log, "cmd_mark")
    assert [m[3] for m in marks] == [f'by schedule: {{"note":"m{i}"}}' for i in range(len(marks))]
    per_tick = np.unique([m[0] for m in marks], return_counts=True)[1]
    left = _ev(log, "schedule_unapplied")
    if clock == "virtual":
        assert set(per_tick) == {64} and len(per_tick) == 10  # the ticks 0.990 s to 0.999 s
    else:  # 250 us of marks a tick, each tens of microseconds: none took them all
        assert len(per_tick) > 1 and per_tick.max() < n
    (ev,) = left
    assert ev[3].startswith(f"{n - len(marks)} [[commands]] entries due from t = 0.990 s")
