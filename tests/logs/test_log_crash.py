"""Crash safety: SIGKILL a running daemon (wall clock, sim driver); the log keeps all but at most
1 s of samples, `rigd replay` reads what is there and says what was lost, `rigd recover`
yields a file the indexed reader accepts."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from rigd.logs.parts import read_log
from support.logs import wait_for_samples

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def children(pid: int) -> list[int]:
    text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    return [int(c) for c in text.split()]


def alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except (FileNotFoundError, IndexError):
        return False


def start_daemon(path: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "rigd", "--duration", "60", "--set", "loop.clock=wall",
         "--log", str(path)], env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def indexed_count(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _, ch, _ in make_reader(f).iter_messages() if ch.topic == "/rig/sample")


def replay(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rigd", "replay", str(path), "--json"],
                          env=ENV, capture_output=True, text=True)


def test_sigkill_of_daemon_and_writer_loses_at_most_1_s(tmp_path):
    path = tmp_path / "crash.mcap"
    proc = start_daemon(path)
    try:
        wait_for_samples(path, 250, proc)  # 2.5 s of a 100 Hz run
        (writer,) = children(proc.pid)
        os.kill(writer, signal.SIGKILL)  # both processes at once, as a power cut would
        os.kill(proc.pid, signal.SIGKILL)
        killed_ns = time.time_ns()
    finally:
        proc.kill()
        proc.wait()
    for _ in range(300):  # until the kernel has ended the writer (and dropped its log lock)
        if not alive(writer):
            break
        time.sleep(0.1)
    log = read_log(path)
    s = log.samples
    assert len(s) >= 250 and list(s["seq"]) == list(range(len(s)))  # contiguous from tick 0
    lost_s = (killed_ns - int(s["wall_ns"][-1])) * 1e-9
    assert lost_s <= 1.0, f"{lost_s:.3f} s of samples lost"
    assert log.end is None and any("not closed" in x for x in log.losses())
    with pytest.raises(Exception):  # the cut-off file has no summary: the indexed reader fails
        indexed_count(path)

    p = replay(path)
    assert p.returncode == 0, p.stderr
    assert "not closed" in p.stderr and f'"ticks": {len(s)}' in p.stdout

    good = tmp_path / "good.mcap"
    r = subprocess.run([sys.executable, "-m", "rigd", "recover", str(path), "-o", str(good)],
                       env=ENV, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert indexed_count(good) == len(s)
    assert len(read_log(good).samples) == len(s)


def test_sigkill_of_the_daemon_alone_leaves_a_sealed_log(tmp_path):
    path = tmp_path / "sealed.mcap"
    proc = start_daemon(path)
    try:
        wait_for_samples(path, 150, proc)
        (writer,) = children(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        for _ in range(300):  # the writer sees EOF, seals the file and exits
            if not alive(writer):
                break
            time.sleep(0.1)
    finally:
        proc.kill()
    log = read_log(path)
    assert indexed_count(path) == len(log.samples) >= 150
    assert log.end == {"closed": "false"}
    assert log.events[-1][2] == "log_unclosed"


def test_ctrl_c_to_the_process_group_closes_a_complete_log(tmp_path):
    """Ctrl-C reaches the daemon and its writer; the writer waits for the daemon to close."""
    path = tmp_path / "int.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "rigd", "--duration", "60", "--set", "loop.clock=wall",
         "--log", str(path), "--json"], env=ENV, stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL, start_new_session=True, text=True)
    try:
        wait_for_samples(path, 100, proc)
        os.killpg(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0
    ticks = json.loads(out)["ticks"]
    log = read_log(path)
    assert log.end["closed"] == "true" and len(log.samples) == ticks == indexed_count(path)
    assert "stopped" in [e[2] for e in log.events] and log.losses() == []
