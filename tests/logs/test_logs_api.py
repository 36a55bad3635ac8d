"""rigd.logs, the public log API: a real daemon's log read back as columns, events, commands
and marks; the summary over a window equal to `rigd replay --window` and to numpy's own sums; a
split run opened by its directory and by the name given to --log alike; a third-party driver's
log read where that driver is not installed."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rigd import logs as rlogs
from rigd.logs.run import Event, command_of

from support.fakes import SCHEDULE, echo_log

ROOT = Path(__file__).resolve().parents[2]


def cli(*args, env=None, cwd=None):
    p = subprocess.run([sys.executable, "-m", "rigd", *args], capture_output=True, text=True,
                       timeout=120, env=env, cwd=cwd)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    return p.stdout


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    (d / "schedule.toml").write_text(SCHEDULE)
    cli("--config", str(ROOT / "config/sim.toml"), "--config", str(d / "schedule.toml"),
         "--duration", "60", "--log", str(d / "one.mcap"))
    cli("--config", str(ROOT / "config/sim.toml"), "--set", "log.split_s=15", "--duration",
         "60", "--log", str(d / "split.mcap"))
    return d


def test_columns_events_commands_and_marks(logged):
    run = rlogs.load(logged / "one.mcap")
    assert run.name == "one" and run.controller == "ablsmc" and run.tanks == 2
    assert len(run) == 6001 and run.t[0] == 0.0 and run.t[-1] == pytest.approx(60.0)
    assert run["u1"].dtype == np.float64 and np.all(np.isfinite(run["y2"]))
    assert run.units()["y1"] == "cm" and run.units()["u2"] == "V"
    with pytest.raises(KeyError, match="not a field"):
        run["nope"]
    assert [(c.t, c.method, c.by) for c in run.commands] == [
        (20.0, "mark", "schedule"), (40.0, "set_reference", "schedule")]
    assert run.commands[1].params["signal"] == {"kind": "constant", "value": 16.0}
    assert run.marks == [rlogs.Mark(20.0, "before the step", "schedule")]
    assert run.events[-1].code == "state_stopped" and run.losses() == []
    assert run.time_of("mark:before") == 20.0 and run.time_of("cmd:set_reference") == 40.0
    assert run.time_of("valve") == 179.0  # the simulated rig's coupling, from the config
    with pytest.raises(rlogs.LogError, match="no 'mark:nothing'"):
        run.time_of("mark:nothing")
    df = run.to_pandas() if _has("pandas") else None
    if df is not None:
        assert df.index.name == "t" and np.array_equal(df["y1"].to_numpy(), run["y1"])


def _has(mod: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(mod) is not None


def test_window_summary_is_replays_and_numpys(logged):
    run = rlogs.load(logged / "one.mcap")
    s = run.summary(window=(40.0, 60.0))
    out = json.loads(cli("replay", str(logged / "one.mcap"), "--window", "40", "60", "--json"))
    assert s["tanks"] == out["tanks"] and s["ss_window_s"] == [40.0, 60.0]
    keep = (run.t >= 40.0) & (run.t <= 60.0)
    for i, tk in enumerate(s["tanks"], 1):
        e = run[f"yr{i}"][keep] - run[f"y{i}"][keep]
        assert tk["ss_erms"] == pytest.approx(np.sqrt(np.mean(e * e)), rel=1e-12)
        assert tk["u_max"] == np.max(np.abs(run[f"u{i}"][keep]))
        every = run[f"u{i}"][keep][::10]  # 100 Hz, ‖u‖2 sampled every 0.1 s from the window
        assert tk["u_norm2"] == pytest.approx(np.sqrt(np.sum(every * every)), rel=1e-12)
    whole = run.summary()
    assert whole["tanks"] != s["tanks"] and "window_s" not in whole
    assert run.between(40.0, 60.0).summary()["ticks"] == int(np.count_nonzero(keep))


def test_a_split_run_by_its_directory_and_by_its_name(logged):
    by_name = rlogs.load(logged / "split.mcap")
    by_dir = rlogs.load(logged / "split")
    assert (logged / "split").is_dir() and not (logged / "split.mcap").exists()
    assert len(list((logged / "split").glob("*.mcap"))) >= 4
    assert by_name.samples.tobytes() == by_dir.samples.tobytes() and len(by_dir) == 6001
    assert by_name.events == by_dir.events and by_name.losses() == [] == by_dir.losses()
    assert by_name.summary()["tanks"] == by_dir.summary()["tanks"]
    [joined] = rlogs.load_all(sorted((logged / "split").glob("*.mcap")))
    assert joined.samples.tobytes() == by_dir.samples.tobytes()


def test_a_third_party_drivers_log_without_the_driver(tmp_path):
    """Written with an installed plugin driver, read in a process that does not have it."""
    echo_log(tmp_path)
    code = ("import json, sys, rigd.logs\n"
            "import importlib.util as u; assert u.find_spec('rigd_echo_daq') is None\n"
            "r = rigd.logs.load(sys.argv[1])\n"
            "print(json.dumps([r.config['driver'], len(r), r.summary()['ticks']]))")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "echo.mcap")],
                         capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    driver, n, ticks = json.loads(out.stdout)
    assert driver == {"kind": "echo_daq", "level_cm": 4.0} and n == 501 == ticks
    rep = subprocess.run([sys.executable, "-m", "rigd", "replay", str(tmp_path / "echo.mcap")],
                         capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert rep.returncode == 0 and "501 ticks" in rep.stdout, rep.stderr


@pytest.mark.parametrize("message, want", [
    ('by schedule: {"note":"x"}', ("schedule", {"note": "x"})),
    ('by name: {evil: {"note":"y"}', ("name: {evil", {"note": "y"})),
    ('by uid 0: not json', ("uid 0: not json", {})),
])
def test_command_of_splits_the_sender_at_the_json(message, want):
    c = command_of(Event(1.0, "info", "cmd_mark", message))
    assert (c.by, c.params) == want
    assert command_of(Event(1.0, "info", "phase", message)) is None


LONG = "x" * 5000  # a name the kernel refuses to look up (ENAMETOOLONG), found by the fuzz


@pytest.mark.parametrize("argv", [
    ["replay", LONG], ["replay", LONG, "--as", "pi"], ["export", LONG, "--to", "csv"],
    ["compare", LONG, LONG], ["runs", LONG], ["identify", LONG], ["recover", LONG, "-o", "x"],
], ids=lambda a: " ".join(x[:8] for x in a))
def test_a_name_too_long_to_look_up_is_one_line_exit_2(argv, tmp_path):
    p = subprocess.run([sys.executable, "-m", "rigd", *argv], capture_output=True, text=True,
                       timeout=60, cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-500:]
    assert len(p.stderr.strip().splitlines()) == 1
