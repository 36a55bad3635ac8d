"""The command line as a user drives it: real subprocesses, real signals."""

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from rigd.control import controllers

ROOT = Path(__file__).resolve().parents[2]
RIGD = [sys.executable, "-m", "rigd"]


def run(*args, timeout=120):
    return subprocess.run([*RIGD, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT)


@pytest.mark.parametrize("kind", controllers.kinds())
def test_json_summary_for_every_controller(kind):
    r = run("--config", "config/paper-table3.toml", "--set", f"controller.kind={kind}",
            "--duration", "20", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)  # stdout is exactly one JSON object
    assert s["controller"] == kind and s["ticks"] == 20_001
    assert set(s["lateness_us"]) >= {"p50", "p99", "max"}
    assert s["late_ticks"] == 0
    assert len(s["tanks"]) == 1
    assert set(s["tanks"][0]) >= {"ss_erms", "u_norm2", "u_max", "u_tv"}


def test_table_summary_and_run_alias():
    r = run("run", "--duration", "50")
    assert r.returncode == 0
    assert "| tank | ss_eRMS" in r.stdout and "ablsmc" in r.stdout
    assert r.stdout.count("\n| 1 |") == 1 and r.stdout.count("\n| 2 |") == 1


def test_check_prints_the_resolved_config():
    r = run("check", "--config", "config/paper-table3.toml", "--set", "controller.kind=ndosmc")
    assert r.returncode == 0
    assert 'kind = "ndosmc"' in r.stdout and "omega = 10.25" in r.stdout


def test_usage_errors_exit_2():
    assert run("--no-such-flag").returncode == 2
    assert run("--duration", "-5").returncode == 2
    assert run("--set", "nonsense").returncode == 2


def test_a_set_of_only_dashes_is_kept_as_given_by_every_command_that_takes_one():
    """argparse strips `--set=--` to []; the command line keeps the text, which the config
    refuses like any assignment without KEY= (exit 2, one line naming it)."""
    from rigd.cli import parser

    for argv in (["check", "--set=--"], ["run", "--set=--", "--set", "a=1"],
                 ["replay", "x.mcap", "--as", "asmc", "--set=--"]):
        assert parser(argv[0]).parse_args(argv).sets[0] == "--", argv
    r = run("check", "--set=--")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "--set --: expected KEY.PATH=VALUE" in r.stderr


def test_sigint_stops_cleanly_with_pumps_zeroed_and_a_summary(tmp_path):
    """SIGINT once the loop ticks (samples in its log: not a fixed sleep, which a loaded
    machine's slow start-up outlasts)."""
    from support.logs import wait_for_samples

    log = tmp_path / "run.mcap"
    p = subprocess.Popen([*RIGD, "--set", "loop.clock=wall", "--set", "loop.rate_hz=100",
                          "--duration", "60", "--json", "--log", str(log)],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_samples(log, 10, p)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 0, err
    s = json.loads(out)
    assert s["stop_reason"] == "stopped by SIGINT" and 0 < s["ticks"] < 6001
    assert any(e["code"] == "stopped" for e in s["events"])


def test_a_config_error_names_each_flag_once(tmp_path):
    """--log X is two overrides (log.enabled, log.path): the error's source says it once."""
    bad = tmp_path / "bad.toml"
    bad.write_text('[[commands]]\nat_s = 1\nmethod = "mark"\nparams = { text = "x" }\n')
    p = subprocess.run([sys.executable, "-m", "rigd", "--config", str(bad), "--log",
                        str(tmp_path / "x.mcap"), "--duration", "3"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "commands[0].params" in p.stderr, p.stderr
    assert p.stderr.count(f"--log {tmp_path / 'x.mcap'}") == p.stderr.count("commands[0]")
    assert not (tmp_path / "x.mcap").exists()
