"""Chaos, the rig's resources: a disk that fills (a real small tmpfs) on the virtual clock as on
the wall clock, split logs and their retention, and studies too large, pointed at a scheduler
that is none or never answers, or interrupted while their rows are checked. Each case is a
real rigd process with a wall-time bound (a safety net, never a timing claim): the exit code,
no traceback, and the log readable with its last sample at 0 V wherever the pumps could be
reached."""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from rigd.logs.parts import read_logs
from rigd.logs.parts import read_log

ROOT = Path(__file__).resolve().parents[2]
RIGD = [sys.executable, "-m", "rigd"]
BOUND_S = 120.0


def rigd(args: list[str], timeout: float = BOUND_S, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*RIGD, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=kw.pop("cwd", ROOT), **kw)


def clean(r: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in r.stderr, r.stderr[-3000:]


def free_b(d: Path) -> int:
    st = os.statvfs(d)
    return st.f_bavail * st.f_frsize


# ---- the free-space guard -----------------------------------------------------------------

@pytest.mark.parametrize("clock, sets", [
    ("virtual", ["log.stop_free_mb=1", "loop.rate_hz=1000", "--duration", "100"]),
    ("virtual", ["--duration", "100"]),  # the default 200 MB: below it from the start
    ("wall", ["log.stop_free_mb=2", "loop.rate_hz=1000", "--duration", "60"]),
], ids=["virtual-1MB", "virtual-default", "wall-2MB"])
def test_disk_guard_stops_before_the_disk_is_full(small_fs, clock, sets):
    tmpfs = small_fs("3m")  # a writer would meet ENOSPC for real
    """The guard counts what the loop hands to the log, not only what the writer, far behind
    on the virtual clock, has written: the run ends on disk_low (exit 4, never "completed"),
    the disk never filled, and the log is whole with the pumps at 0 V last."""
    path = tmpfs / "run.mcap"
    args = ["run", "--log", str(path), "--set", f"loop.clock={clock}",
            "--set", "loop.progress_s=0"]
    for s in sets:
        args += [s] if s.startswith("-") or s.isdigit() else ["--set", s]
    r = rigd(args)
    clean(r)
    assert r.returncode == 4, r.stderr[-2000:]
    assert "disk_low" in r.stderr and "No space left" not in r.stderr, r.stderr[-2000:]
    assert free_b(tmpfs) > 0.5e6  # room was left
    log = read_log(path)
    assert log.end is not None and log.end["closed"] == "true" and not log.losses()
    assert log.samples["u1"][-1] == 0.0 and log.samples["u2"][-1] == 0.0
    assert "safety_disk_low" in [e[2] for e in log.events]


# ---- split logs and retention -------------------------------------------------------------

@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_split_by_size_rolls_near_split_mb_and_retention_keeps_history(tmp_path, compression):
    """split_mb = 0.3: each sealed part within an eighth of it (a chunk) however it compresses;
    keep_mb = 1: retention deletes the oldest parts but never the newest sealed one, so the
    retained log holds the run's recent history, its samples contiguous, 0 V last."""
    path = tmp_path / "s.mcap"
    r = rigd(["run", "--log", str(path), "--duration", "30", "--set", "loop.rate_hz=1000",
              "--set", "log.split_mb=0.3", "--set", "log.keep_mb=1", "--set",
              f"log.compression={compression}", "--set", "loop.progress_s=0"])
    clean(r)
    assert r.returncode == 0, r.stderr[-2000:]
    index = json.loads((tmp_path / "s" / "index.json").read_text())
    assert index["complete"] and index["deleted"]  # retention did delete
    sealed = [e["bytes"] for e in index["files"][:-1] + index["deleted"]]
    assert sealed and all(0.2e6 <= b <= 0.3e6 * 1.15 for b in sealed), sealed
    assert len(index["files"]) >= 2  # the newest sealed part survived the last roll
    (log,) = read_logs([str(tmp_path / "s")])
    seq = log.samples["seq"]
    assert len(seq) >= sum(e["samples"] for e in index["files"]) > index["files"][-1]["samples"]
    assert (seq[1:] - seq[:-1] == 1).all() and seq[-1] == 30_000
    assert log.samples["u1"][-1] == 0.0 and log.samples["u2"][-1] == 0.0


@pytest.mark.parametrize("sets, what", [
    (["log.split_mb=0.3", "log.keep_mb=0.5"], "keep_mb"),
    (["log.split_s=10", "log.keep_files=1"], "keep_files"),
    (["log.split_mb=0.05"], "split_mb"),
])
def test_retention_that_would_keep_nothing_is_refused(tmp_path, sets, what):
    args = ["check"]
    for s in sets:
        args += ["--set", s]
    r = rigd(args, timeout=60)
    clean(r)
    assert r.returncode == 2 and what in r.stderr, r.stderr


# ---- studies: too large, a scheduler that is none or never answers, interrupted ------------

TUNE = """
[tune]
trials = 2
cost = { ss_erms = 1.0 }
[tune.space.ablsmc]
C = { low = 3.05, high = 305.0 }
"""


def study_file(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(f'[study]\nbase = "{ROOT / "config" / "sim.toml"}"\n'
                 'set = ["rig.duration_s=5"]\n' + body)
    return p


@pytest.mark.parametrize("cmd", ["study", "tune"])
@pytest.mark.parametrize("body", [
    "[random]\nsamples = 1000000000\n",
    "[random]\nsamples = 200000\n",
    '[[grid]]\nkey = "driver.seed"\nvalues = [' + ", ".join(map(str, range(400))) + "]\n"
    "[random]\nsamples = 300\n",
], ids=["1e9-samples", "2e5-samples", "grid-x-samples"])
def test_a_study_too_large_is_refused_before_it_is_expanded(tmp_path, cmd, body):
    extra = ["--controller", "ablsmc"] if cmd == "tune" else []
    r = rigd([cmd, "--config", str(study_file(tmp_path, body + TUNE)), "--no-progress", *extra],
             timeout=60)
    clean(r)
    assert r.returncode == 2 and "more than 100000 in one study" in r.stderr, r.stderr[-2000:]


@pytest.mark.parametrize("address", ["nonsense://x", "inproc://x", "tcp://", "udp://h:1"])
def test_a_scheduler_address_dask_cannot_have_is_bad_input(tmp_path, address):
    r = rigd(["study", "--config", str(study_file(tmp_path, "")), "--scheduler", address,
              "--no-progress"], timeout=60)
    clean(r)
    assert r.returncode == 2 and "not a Dask scheduler address" in r.stderr, r.stderr[-2000:]


@pytest.fixture
def mute_port():
    """A TCP port that accepts connections and never says a byte."""
    srv = socket.create_server(("127.0.0.1", 0))
    held: list[socket.socket] = []

    def accept() -> None:
        try:
            while True:
                held.append(srv.accept()[0])
        except OSError:
            return
    threading.Thread(target=accept, daemon=True).start()
    yield srv.getsockname()[1]
    srv.close()
    for c in held:
        c.close()


@pytest.mark.parametrize("cmd", ["study", "tune"])
def test_a_scheduler_that_accepts_and_never_speaks_is_a_link_fault(tmp_path, mute_port, cmd):
    """Past Dask's own connect timeout (30 s by default; 4 s here, set as a lab would, in
    Dask's config by its environment variable): exit 3, said, no hang."""
    extra = ["--controller", "ablsmc"] if cmd == "tune" else []
    r = rigd([cmd, "--config", str(study_file(tmp_path, TUNE)), "--scheduler",
              f"tcp://127.0.0.1:{mute_port}", "--no-progress", *extra],
             env={**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "4s"})
    clean(r)
    assert r.returncode == 3 and "no Dask scheduler answered within 4 s" in r.stderr, \
        r.stderr[-2000:]


@pytest.mark.parametrize("cmd,value", [("study", "abc"), ("study", "-5s"), ("study", "1e400s"),
                                       ("study", "0"), ("tune", "nan")])
def test_a_connect_timeout_that_is_no_time_is_a_usage_error(tmp_path, cmd, value):
    """Dask's connect timeout, read from its config (here its environment variable), that is
    not a time in (0, a day]: one line naming the setting, exit 2, before any connection."""
    extra = ["--controller", "ablsmc"] if cmd == "tune" else []
    r = rigd([cmd, "--config", str(study_file(tmp_path, TUNE)), "--scheduler",
              "tcp://127.0.0.1:9", "--no-progress", *extra],
             env={**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": value})
    clean(r)
    assert r.returncode == 2, r.stderr[-2000:]
    assert f"Dask's distributed.comm.timeouts.connect ({value}, from a Dask config" in r.stderr


def test_sigint_while_a_large_study_is_checked_exits_130_and_says_so(tmp_path):
    """20,000 rows take long to check: the study says so first, and Ctrl-C there is an
    interrupted study (exit 130, said), not a KeyboardInterrupt traceback."""
    study = study_file(tmp_path, "[random]\nsamples = 20000\n")
    p = subprocess.Popen([*RIGD, "study", "--config", str(study), "--no-progress"], cwd=tmp_path,
                         stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(p.stderr), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + BOUND_S
        while time.monotonic() < deadline and not lines and p.poll() is None:
            time.sleep(0.05)
        assert lines and "checking the configs of its 20000 runs" in lines[0], lines
        p.send_signal(signal.SIGINT)
        code = p.wait(timeout=BOUND_S)
        reader.join(timeout=10)
    finally:
        p.kill()
        p.wait()
    err = "".join(lines)
    assert code == 130 and "interrupted" in err and "Traceback" not in err, err
