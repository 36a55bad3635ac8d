"""Chaos, the rig's resources: a disk that fills (a real small tmpfs) on the virtual clock as on
the wall clock, split logs and their retention, a read-only log directory, foreign files in
it, low file-descriptor limits, and studies too large or pointed at a scheduler that never
answers. Each case is a real rigd process with a wall-time bound (a safety net, never a timing
claim): the exit code, no traceback, and the log readable with its last sample at 0 V wherever
the pumps could be reached."""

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

from rigd.sinks.parts import read_logs
from rigd.sinks.read import read_log

ROOT = Path(__file__).resolve().parents[1]
RIGD = [sys.executable, "-m", "rigd"]
BOUND_S = 120.0


def rigd(args: list[str], timeout: float = BOUND_S, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*RIGD, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=kw.pop("cwd", ROOT), **kw)


def clean(r: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in r.stderr, r.stderr[-3000:]


@pytest.fixture
def tmpfs(tmp_path):
    """A real 3 MB file system: the writer would meet ENOSPC for real."""
    d = tmp_path / "small"
    d.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(d)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    yield d
    subprocess.run(["umount", "-l", str(d)], check=False)


def free_b(d: Path) -> int:
    st = os.statvfs(d)
    return st.f_bavail * st.f_frsize


# ---- the free-space guard -----------------------------------------------------------------

@pytest.mark.parametrize("clock, sets", [
    ("virtual", ["log.stop_free_mb=1", "loop.rate_hz=1000", "--duration", "100"]),
    ("virtual", ["--duration", "100"]),  # the default 200 MB: below it from the start
    ("wall", ["log.stop_free_mb=2", "loop.rate_hz=1000", "--duration", "60"]),
], ids=["virtual-1MB", "virtual-default", "wall-2MB"])
def test_disk_guard_stops_before_the_disk_is_full(tmpfs, clock, sets):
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
