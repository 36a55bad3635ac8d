"""Resources: a full disk, an unwritable log path or a dead log writer during a run. The rig
stays safe and [safety] on_log_failure decides: stop safely (exit 4) or go on without a log."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support.logs import wait_for_samples
from support.procs import reaped

from rigd import cli
from rigd.config import load
from rigd.run import execute

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("policy", ["stop", "continue"])
def test_disk_full_mid_run(policy, small_fs):
    tiny_disk = small_fs("128k")
    # paced at 100x real time (3 s of wall time): the writer meets the full disk at one of its
    # 0.5 s flushes, well inside the run, however fast the machine is; the free-space guard
    # is off (it would stop the run before the disk is full, as it should)
    cfg = load(None, ["rig.duration_s=300", "loop.speed=100",
                      f'log.path="{tiny_disk / "run.mcap"}"', f"safety.on_log_failure={policy}",
                      "log.stop_free_mb=0"])
    loop, res = execute(cfg, progress=False, handle_signals=False)
    codes = [e.code for e in res.events]
    assert "mcap_failed" in codes  # the sink says it died, and why
    why = next(e.message for e in res.events if e.code == "mcap_failed")
    assert "No space left on device" in why, why
    assert loop.driver.commanded == [0.0, 0.0]
    if policy == "stop":
        assert res.exit_code == 4 and "safety_log_failed" in codes
        assert res.ticks < 30001
    else:
        assert res.exit_code == 0 and "log_lost" in codes
        assert res.ticks == 30001  # control went on to the end without its log


def test_unwritable_log_path_fails_before_the_rig(tmp_path, no_driver, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert cli.main(["run", "--log", str(blocker / "run.mcap"), "--duration", "5"]) == 2
    err = capsys.readouterr().err
    assert "cannot create" in err and "Traceback" not in err


def _writer_pid(pid: int, timeout_s: float = 20.0) -> int:
    """The MCAP writer child of the daemon."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        for task in Path(f"/proc/{pid}/task").glob("*"):
            for kid in (task / "children").read_text().split():
                if "mcap_writer" in Path(f"/proc/{kid}/cmdline").read_text():
                    return int(kid)
        time.sleep(0.05)
    raise AssertionError("no MCAP writer process")


@pytest.mark.parametrize("policy, code", [("stop", 4), ("continue", 0)])
def test_killed_log_writer(policy, code, tmp_path):
    """The log writer process dies (SIGKILL) on the wall clock: the policy decides."""
    p = subprocess.Popen(
        [sys.executable, "-m", "rigd", "run", "--set", "loop.clock=wall", "--duration", "12",
         "--set", f"safety.on_log_failure={policy}", "--log", str(tmp_path / "r.mcap"),
         "--json"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    with reaped(p):
        w = _writer_pid(p.pid)
        wait_for_samples(tmp_path / "r.mcap", 10, p)  # the loop ticks (not a fixed sleep)
        os.kill(w, signal.SIGKILL)
        out, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    s = json.loads(out)
    codes = [e["code"] for e in s["events"]]
    assert "mcap_failed" in codes
    assert ("safety_log_failed" if policy == "stop" else "log_lost") in codes
    assert "Traceback" not in err


def test_a_stop_to_the_daemons_group_at_once_leaves_a_whole_log(tmp_path):
    """SIGTERM to the daemon's process group the moment its log writer exists, while the
    writer may still be importing (before it ignores stop signals): the writer is in a group
    of its own, so the log survives (it died there: the run ended 'log_failed', exit 4)."""
    log = tmp_path / "r.mcap"
    p = subprocess.Popen(
        [sys.executable, "-m", "rigd", "run", "--set", "loop.clock=wall", "--duration", "30",
         "--log", str(log), "--json"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=True)
    with reaped(p, group=True):
        _writer_pid(p.pid)
        os.killpg(p.pid, signal.SIGTERM)
        out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert "Traceback" not in err
    from rigd.logs.parts import read_log

    lg = read_log(log)
    assert lg.end is not None and lg.end["closed"] == "true" and not lg.losses()
