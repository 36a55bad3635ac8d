"""The control socket's file is there only while a connect to it succeeds: it appears once the
socket listens (bound to a hidden name, then linked into place) and goes before the socket
closes, so a `rigd ctl` that finds it is never refused. A real daemon is run with the two
moments stretched (it sleeps before its first Unix listen and after closing its listener, as a
loaded machine may deschedule it there) while this process watches the path. The link into
place still refuses what bind refused: a live daemon's socket or a file that is not a socket,
found at the path at the last moment, is left as it is and the hidden name removed."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from rigd.api import paths
from rigd.api.client import Client
from rigd.api.paths import EndpointError

ROOT = Path(__file__).resolve().parents[2]
BOUND_S = 120.0  # a hang, not a speed claim
STRETCH_S = 1.5  # how long the daemon sleeps at each moment; the watcher polls every 20 ms

# The daemon, with the moments around its socket's file stretched by sleeps.
STRETCHED = r"""
import runpy, socket, sys, time
stretch = float(sys.argv.pop(1))
listen, close = socket.socket.listen, socket.socket.close
once = {"listen", "close"}

def slow_listen(self, *a):
    if self.family == socket.AF_UNIX and "listen" in once:
        once.discard("listen")
        time.sleep(stretch)  # descheduled after bind, before listen
    return listen(self, *a)

def slow_close(self):
    listening = (self.fileno() != -1 and self.family == socket.AF_UNIX
                 and self.getsockopt(socket.SOL_SOCKET, socket.SO_ACCEPTCONN))
    close(self)
    if listening and "close" in once:
        once.discard("close")
        time.sleep(stretch)  # descheduled after closing the listener

socket.socket.listen, socket.socket.close = slow_listen, slow_close
sys.argv[0] = "rigd"
runpy.run_module("rigd", run_name="__main__", alter_sys=True)
"""


class Watch:
    """Every 20 ms while the daemon lives: if the socket's file is there, connect (the first
    time at once, then at most every EVERY_S: connects queued while the daemon does not yet
    serve must not fill its listen queue of 64). The first connection asks status (a connect
    queued before the daemon serves is served)."""

    EVERY_S = 0.2

    def __init__(self, path: Path, proc: subprocess.Popen) -> None:
        self.path, self.proc = path, proc
        self.t0 = time.monotonic()
        self.outcomes: list[tuple[float, str]] = []  # (s from start, "ok" or the error)
        self.first: dict | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        end, last = time.monotonic() + BOUND_S, -1.0
        while self.proc.poll() is None and time.monotonic() < end:
            now = time.monotonic()
            if os.path.lexists(self.path) and (last < 0 or now - last >= self.EVERY_S):
                last = now
                self._connect()
            time.sleep(0.02)

    def _connect(self) -> None:
        t = round(time.monotonic() - self.t0, 3)
        try:
            c = Client(self.path, timeout_s=60.0)
        except FileNotFoundError:
            return  # gone between the look and the connect: the daemon has ended
        except OSError as exc:
            self.outcomes.append((t, type(exc).__name__))
            return
        with c:
            self.outcomes.append((t, "ok"))
            if self.first is None:
                self.first = c.call("status")


@pytest.fixture(scope="module")
def watched(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sockfile")
    runtime = tmp / "xdg"
    runtime.mkdir(mode=0o700)
    env = {**os.environ, "XDG_RUNTIME_DIR": str(runtime), "PYTHONPATH": str(ROOT)}
    argv = [sys.executable, "-c", STRETCHED, str(STRETCH_S), "run", "--duration", "3",
            "--log", str(tmp / "run.mcap"), "--set", "loop.clock=wall",
            "--set", "loop.progress_s=0", "--set", "safety.shutdown_s=60"]
    proc = subprocess.Popen(argv, cwd=tmp, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    watch = Watch(runtime / "rigd" / f"{proc.pid}.sock", proc)
    try:
        _, err = proc.communicate(timeout=BOUND_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate(timeout=30)
        raise AssertionError("the daemon hung") from None
    watch.thread.join(30)
    assert proc.returncode == 0 and "Traceback" not in err, err[-3000:]
    return watch


def test_a_client_that_finds_the_socket_file_connects_and_is_served(watched):
    assert watched.outcomes, "the watcher never saw the socket's file"
    assert watched.outcomes[0][1] == "ok", watched.outcomes[:5]
    assert watched.first is not None and watched.first["endpoint"]["socket"] == str(watched.path)


def test_whenever_the_file_is_there_a_connect_succeeds_to_the_end(watched):
    refused = [o for o in watched.outcomes if o[1] != "ok"]
    assert not refused, f"{len(refused)} of {len(watched.outcomes)} refused: {refused[:5]}"
    assert not os.path.lexists(watched.path)


def racing(monkeypatch, appear) -> None:
    """clear_stale finds the path free the first time; then `appear` puts something there, as
    another process would between the check and the link."""
    calls = []
    real = paths.clear_stale

    def clear_stale(path: Path) -> None:
        real(path)
        if not calls:
            appear(path)
        calls.append(path)

    monkeypatch.setattr(paths, "clear_stale", clear_stale)


def hidden(d: Path) -> list[str]:
    return [n for n in os.listdir(d) if n.startswith(".")]


def test_a_live_socket_that_appears_at_the_last_moment_is_left_and_refused(tmp_path,
                                                                            monkeypatch):
    path = tmp_path / "d.sock"
    other = socket.socket(socket.AF_UNIX)
    theirs = []

    def appear(p: Path) -> None:
        other.bind(str(p))
        other.listen(1)
        theirs.append(os.lstat(p).st_ino)

    racing(monkeypatch, appear)
    try:
        with pytest.raises(EndpointError, match="another daemon listens"):
            paths.listen_unix(path, 0o600, None, 4)
        assert os.lstat(path).st_ino == theirs[0]
        c = socket.socket(socket.AF_UNIX)
        c.connect(str(path))  # still the other daemon's
        c.close()
    finally:
        other.close()
    assert hidden(tmp_path) == []


def test_a_file_that_appears_at_the_last_moment_is_not_clobbered(tmp_path, monkeypatch):
    path = tmp_path / "d.sock"
    racing(monkeypatch, lambda p: p.write_text("keep"))
    with pytest.raises(EndpointError, match="exists and is not a socket"):
        paths.listen_unix(path, 0o600, None, 4)
    assert path.read_text() == "keep" and hidden(tmp_path) == []


def test_a_stale_socket_that_appears_at_the_last_moment_is_replaced(tmp_path, monkeypatch):
    path = tmp_path / "d.sock"
    stale = socket.socket(socket.AF_UNIX)
    racing(monkeypatch, lambda p: stale.bind(str(p)))  # bound, never listening
    s, inode = paths.listen_unix(path, 0o600, None, 4)
    try:
        st = os.lstat(path)
        assert st.st_ino == inode and st.st_mode & 0o777 == 0o600
        c = socket.socket(socket.AF_UNIX)
        c.connect(str(path))
        c.close()
    finally:
        s.close()
        stale.close()
    assert hidden(tmp_path) == []


@pytest.mark.parametrize("name", ["plain", "a" * 120])
def test_a_path_that_cannot_be_the_socket_is_one_line_exit_2(tmp_path, name):
    d = tmp_path / "s"
    d.mkdir(mode=0o700)
    (d / "plain").write_text("keep")
    r = subprocess.run([sys.executable, "-m", "rigd", "run", "--duration", "1",
                        "--log", str(tmp_path / "run.mcap"), "--set", "loop.clock=wall",
                        "--set", f"api.socket='{d / name}'"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=BOUND_S,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "not a socket" in r.stderr or "path too long" in r.stderr, r.stderr
    assert (d / "plain").read_text() == "keep" and sorted(os.listdir(d)) == ["plain"]
