"""The daemon's requests that are not stops, each on a real process on the wall clock: the
summary so far through the control API (`rigd ctl summary`) and on SIGUSR2 (stderr), and
SIGHUP from a terminal that went away (a real pty whose master is closed: the kernel hangs up
the daemon's controlling terminal, sends SIGHUP, and every later write to it fails with EIO):
the daemon reloads, keeps the rig under control, and stops cleanly on SIGTERM."""

import fcntl
import json
import os
import signal
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import numpy as np

from rigd.logs.parts import read_log
from support.procs import reaped, stop

ROOT = Path(__file__).resolve().parents[2]
RIGD = [sys.executable, "-m", "rigd"]


def _env(tmp: Path) -> dict:
    run = tmp / "xdg"
    run.mkdir(mode=0o700, exist_ok=True)
    return {**os.environ, "PYTHONPATH": str(ROOT), "XDG_RUNTIME_DIR": str(run)}


def _argv(tmp: Path, *more: str) -> list[str]:
    return [*RIGD, "run", "--duration", "forever", "--log", str(tmp / "run.mcap"),
            "--set", "loop.clock='wall'", "--set", "open_loop.until_s=0.5", *more]


def _ctl(env: dict, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*RIGD, "ctl", *args], cwd=ROOT, env=env, text=True,
                          capture_output=True, timeout=60)


def _until(cond, timeout_s: float = 60.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.1)
    return False


def _status(env: dict, pid: int) -> dict | None:
    r = _ctl(env, "--pid", str(pid), "--json", "status")
    return json.loads(r.stdout) if r.returncode == 0 else None


def _stopped_cleanly(log_path: Path) -> tuple:
    """The log read back: its events' codes, and the pumps at 0 V in the last sample."""
    log = read_log(log_path)
    codes = [e[2] for e in log.events]
    s = log.samples
    assert s["u1"][-1] == 0.0 and s["u2"][-1] == 0.0
    assert np.all(np.diff(s["seq"]) == 1)
    return codes, log


def test_the_summary_so_far_through_the_api_and_on_sigusr2(tmp_path):
    env = _env(tmp_path)
    err_path = tmp_path / "stderr"
    with open(err_path, "w") as err:
        p = subprocess.Popen(_argv(tmp_path, "--json"), cwd=ROOT, env=env,
                             stdout=subprocess.PIPE, stderr=err, text=True)
    with reaped(p):
        assert _until(lambda: (_status(env, p.pid) or {"t": 0})["t"] > 2.0), "never ran 2 s"
        r = _ctl(env, "--pid", str(p.pid), "--json", "summary")
        assert r.returncode == 0, r.stderr
        s = json.loads(r.stdout)
        assert s["stop_reason"].startswith("running (t = ") and s["exit_code"] == 0
        assert s["rig_time_s"] > 2.0 and s["ticks"] > 200 and s["controller"] == "ablsmc"
        table = _ctl(env, "--pid", str(p.pid), "summary")  # the same, as the run's table
        assert table.returncode == 0 and "running (t = " in table.stdout, table
        os.kill(p.pid, signal.SIGUSR2)  # not SIGUSR1: the loop's watchdog has that one
        assert _until(lambda: "running (t = " in err_path.read_text()), err_path.read_text()
        time.sleep(0.5)
        assert p.poll() is None and _status(env, p.pid)["state"] == "running"
        out, _ = stop(p, signal.SIGTERM)
    assert p.returncode == 0, err_path.read_text()[-2000:]
    final = json.loads(out)
    assert final["stop_reason"] == "stopped by SIGTERM"
    assert final["ticks"] > s["ticks"] and final["rig_time_s"] > s["rig_time_s"]
    codes, _ = _stopped_cleanly(tmp_path / "run.mcap")
    assert "stopped" in codes


def _controlling_tty() -> None:
    """In the child: a session of its own, the pty (its stdin) as controlling terminal."""
    os.setsid()
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)


def test_a_closed_terminal_is_a_reload_and_the_dead_tty_never_ends_the_run(tmp_path):
    env = _env(tmp_path)
    master, slave = os.openpty()
    p = subprocess.Popen(_argv(tmp_path, "--set", "loop.progress_s=0.2",
                               "--set", "loop.rate_hz=1000"), cwd=ROOT, env=env,
                         stdin=slave, stdout=slave, stderr=slave, preexec_fn=_controlling_tty)
    os.close(slave)
    seen = bytearray()
    closed = threading.Event()

    def drain() -> None:  # read the terminal as a user's window does, until it closes
        while not closed.is_set():
            try:
                data = os.read(master, 4096)
            except OSError:
                return
            if not data:
                return
            seen.extend(data)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        assert _until(lambda: b"rigd: t = " in seen), bytes(seen[-500:])
        closed.set()
        os.close(master)  # the window closes: hangup, SIGHUP to the daemon
        t_hup = time.monotonic()
        # progress lines every 0.26 s (256 ticks) now meet EIO: the daemon must tick through them
        assert _until(lambda: time.monotonic() - t_hup > 2.0 and p.poll() is None
                      and (_status(env, p.pid) or {}).get("state") == "running", 30), \
            f"the daemon did not survive the hangup (exit {p.poll()})"
        t_before = _status(env, p.pid)["t"]
        assert _until(lambda: (_status(env, p.pid) or {"t": 0})["t"] > t_before + 1.0, 30)
        p.send_signal(signal.SIGTERM)
        rc = p.wait(timeout=60)  # the summary goes to the dead terminal too: muted
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(30)
    assert rc == 0
    codes, log = _stopped_cleanly(tmp_path / "run.mcap")
    reloads = [e for e in log.events if e[2] == "reloaded"]
    assert reloads and "SIGHUP" in reloads[0][3], log.events
    assert codes.index("stopped") < codes.index("state_stopped"), codes[-5:]
    stop = next(e for e in log.events if e[2] == "stopped")
    assert stop[3] == "stopped by SIGTERM" and stop[0] > reloads[0][0]
