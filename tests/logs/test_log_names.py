"""Logs are found by the name the user gave: a run logged with `--log runs/x.mcap` under a
split config (runs/x/x-00000.mcap, ...) is opened by that name by replay, identify, replay
--as, recover and rigd.logs.read.read_log, and the daemon says where its log is at the start
and in its summary. A live daemon holds a lock on its log directory: a second one beside it
is told of a live neighbour, not a crashed predecessor, and refused where both would write the
same file; once the first is SIGKILLed, the next start reports the crash. Real processes, each
bounded."""

import json
import os
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rigd.logs.parts import read_log

ROOT = Path(__file__).resolve().parents[2]
RIGD = [sys.executable, "-m", "rigd"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "RIGD_LOG_DIR": "runs"}  # log.dir: cwd/runs
SPLIT = ["--config", str(ROOT / "config" / "sim.toml"), "--set", "log.split_s=3600"]


def rigd(cwd: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    r = subprocess.run([*RIGD, *args], cwd=cwd, env=ENV, capture_output=True, text=True,
                       timeout=timeout)
    assert "Traceback" not in r.stderr, r.stderr
    return r


@pytest.fixture(scope="module")
def split_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("names")
    r = rigd(d, *SPLIT, "--duration", "60", "--log", "runs/step.mcap")
    assert r.returncode == 0, r.stderr
    return d, r


def test_a_split_run_says_where_its_log_is(split_run):
    d, r = split_run
    assert (d / "runs" / "step" / "step-00000.mcap").is_file() and not (d / "runs" /
                                                                        "step.mcap").exists()
    assert "rigd: logging to runs/step/" in r.stderr.splitlines(), r.stderr
    assert "log: runs/step/" in r.stdout.splitlines(), r.stdout


@pytest.mark.parametrize("cmd", [("replay", "runs/step.mcap"),
                                 ("replay", "runs/step.mcap", "--json"),
                                 ("identify", "runs/step.mcap"),
                                 ("replay", "runs/step.mcap", "--as", "pi")],
                         ids=["replay", "replay-json", "identify", "replay-as"])
def test_every_command_opens_a_split_run_by_its_logged_name(split_run, cmd):
    d, _ = split_run
    r = rigd(d, *cmd)
    assert r.returncode == 0, r.stderr
    if "--json" in cmd:
        s = json.loads(r.stdout)
        assert s["log"] == "runs/step/" and s["ticks"] == 6001, s["log"]
    elif cmd[0] == "identify":
        assert "[model]" in r.stdout and "rigd identify: runs/step: 6001 samples" in r.stdout
    elif "--as" in cmd:
        assert "rigd replay runs/step --as pi" in r.stdout and "counterfactual completed" in r.stdout


def test_recover_of_a_split_run_names_the_part_to_recover(split_run):
    d, _ = split_run
    r = rigd(d, "recover", "runs/step.mcap", "-o", "good.mcap")
    assert r.returncode == 2 and not (d / "good.mcap").exists(), r.stderr
    assert "split log" in r.stderr and "rigd recover runs/step/step-00000.mcap -o" in r.stderr
    part = rigd(d, "recover", "runs/step/step-00000.mcap", "-o", "good.mcap")
    assert part.returncode == 0 and (d / "good.mcap").stat().st_size > 0, part.stderr


def test_read_log_takes_the_logged_name(split_run):
    d, _ = split_run
    lg = read_log(d / "runs" / "step.mcap")
    assert len(lg.samples) == 6001 and lg.path == str(d / "runs" / "step")
    with pytest.raises(Exception, match="no such file"):
        read_log(d / "runs" / "nothing.mcap")


def _live(d: Path, name: str) -> subprocess.Popen:
    """A wall-clock daemon logging to runs/<name>.mcap, writing its state file; returned once it
    has said where it logs (so its lock is held)."""
    p = subprocess.Popen([*RIGD, "--set", "loop.clock=wall", "--set", "state.every_s=1",
                          "--set", "api.enabled=false", "--duration", "300",
                          "--log", f"runs/{name}.mcap"], cwd=d, env=ENV,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    sel = selectors.DefaultSelector()
    sel.register(p.stderr, selectors.EVENT_READ)
    end, seen = time.monotonic() + 60, ""
    while "rigd: logging to" not in seen:
        assert time.monotonic() < end and p.poll() is None, seen
        if sel.select(timeout=1):
            seen += p.stderr.readline()
    return p


def _events(r: subprocess.CompletedProcess) -> dict[str, str]:
    assert r.returncode == 0, r.stderr
    return {e["code"]: e["message"] for e in json.loads(r.stdout)["events"]}


def test_a_live_neighbour_is_not_a_crashed_predecessor(tmp_path):
    a = _live(tmp_path, "z")  # names sort by start: z is the newest other entry
    try:
        locks = list((tmp_path / "runs").glob(".rigd-*.lock"))
        assert [json.loads(f.read_text())["pid"] for f in locks] == [a.pid]
        quick = ["--set", "api.enabled=false", "--duration", "2", "--json"]
        ev = _events(rigd(tmp_path, *quick, "--log", "runs/b.mcap"))
        assert "predecessor_crashed" not in ev, ev
        assert f"rigd pid {a.pid}" in ev["log_dir_shared"] and "runs/z.mcap" in \
            ev["log_dir_shared"]
        same = rigd(tmp_path, *quick, "--log", "runs/z.mcap")
        assert same.returncode == 2 and f"another daemon, rigd pid {a.pid}" in same.stderr \
            and "runs/z.mcap" in same.stderr, same.stderr
        state = rigd(tmp_path, *quick, "--log", "runs/c.mcap", "--set", "state.every_s=1")
        assert state.returncode == 2 and "state file runs/rigd-state.json" in state.stderr, \
            state.stderr
        assert not (tmp_path / "runs" / "c.mcap").exists()
    finally:
        a.send_signal(signal.SIGKILL)
        a.wait(timeout=30)
    ev = _events(rigd(tmp_path, "--set", "api.enabled=false", "--duration", "2", "--json",
                      "--log", "runs/d.mcap"))
    assert "log_dir_shared" not in ev and "z.mcap" in ev["predecessor_crashed"] and \
        "killed" in ev["predecessor_crashed"], ev  # its writer outlived it and sealed the file
    assert not list((tmp_path / "runs").glob(".rigd-*.lock"))  # the dead one's, cleared
