"""A real daemon process on the simulated rig, reached through its real control socket, for the
API tests. Its runtime dir is the test's own (XDG_RUNTIME_DIR), so `rigd ctl` finds it by
itself and no other daemon on the machine is in the way. Every wait is bounded."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from rigd.api.client import Client
from rigd.logs.parts import read_log

ROOT = Path(__file__).resolve().parents[2]
RIGD = [sys.executable, "-m", "rigd"]


class Daemon:
    def __init__(self, tmp: Path, *sets: str, duration: float = 60.0, clock: str = "wall",
                 config: str | None = None) -> None:
        self.tmp = Path(tmp)
        self.runtime = self.tmp / "xdg"
        self.runtime.mkdir(mode=0o700, exist_ok=True)
        self.env = {**os.environ, "XDG_RUNTIME_DIR": str(self.runtime)}
        self.log = self.tmp / "run.mcap"
        # the log's writer runs at nice 10: on a loaded machine it may need more than the
        # default 10 s to seal the log on the way out, so these runs give it the bound's most
        argv = [*RIGD, "run", "--duration", str(duration), "--log", str(self.log),
                "--set", f"loop.clock={clock}", "--set", "safety.shutdown_s=60",
                *[a for s in sets for a in ("--set", s)]]
        if config:
            argv += ["--config", config]
        self.proc = subprocess.Popen(argv, cwd=ROOT, env=self.env, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, start_new_session=True)
        self.socket = self.runtime / "rigd" / f"{self.proc.pid}.sock"
        self.out = self.err = ""

    def wait_ready(self, timeout_s: float = 60.0) -> "Daemon":
        """Until the socket answers status with a first sample."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise AssertionError(f"daemon exited early: {self.proc.communicate()[1][-2000:]}")
            if self.socket.exists():
                try:
                    with self.client() as c:
                        if c.call("status")["sample"] is not None:
                            return self
                except OSError:
                    pass
            time.sleep(0.1)
        self.kill()
        raise AssertionError("daemon not ready in time")

    def client(self, **kw) -> Client:
        return Client(self.socket, **kw)

    def ctl(self, *args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
        return subprocess.run([*RIGD, "ctl", *args], cwd=ROOT, env=self.env, text=True,
                              capture_output=True, timeout=timeout_s)

    def wait(self, timeout_s: float = 60.0) -> int:
        try:
            self.out, self.err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError("daemon did not end in time") from None
        return self.proc.returncode

    def stop(self, timeout_s: float = 60.0) -> int:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
        return self.wait(timeout_s)

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.communicate(timeout=30)

    def __enter__(self) -> "Daemon":
        return self

    def __exit__(self, *exc) -> None:
        self.kill()


def events(log) -> list[tuple[float, str, str, str]]:
    return list(log.events)


def at(log, t: float) -> int:
    """Index of the sample at rig time t (the tick an event was logged at)."""
    i = int(np.searchsorted(log.samples["t"], t))
    assert abs(float(log.samples["t"][i]) - t) < 1e-9, (t, log.samples["t"][i])
    return i


def command_events(path: Path, method: str) -> list[tuple[float, str, str, str]]:
    return [e for e in read_log(path).events if e[2] == f"cmd_{method}"]


NOBODY = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
HOSTILE = r"""
import socket, sys, time
port_tcp, port_web, n, churn = (int(a) for a in sys.argv[1:5])
held = []
for i in range(n):  # idle: never a hello, never a whole request; every other one a trickle
    for port in (port_tcp, port_web):
        s = socket.socket()
        s.settimeout(1.0)
        try:
            s.connect(("127.0.0.1", port))
            held.append(s)
        except OSError:
            s.close()
end = time.monotonic() + churn / 1000.0
k = 0
while time.monotonic() < end:  # connect and close, as fast as it goes
    s = socket.socket()
    s.settimeout(1.0)
    try:
        s.connect(("127.0.0.1", (port_tcp, port_web)[k % 2]))
    except OSError:
        pass
    s.close()
    k += 1
print(f"held {len(held)} churned {k}", flush=True)
while not sys.stdin.read(1) == "":  # until the test closes our stdin
    pass
"""


def hostile(tcp_port: int, web_port: int, n: int, churn_ms: int = 0) -> subprocess.Popen:
    """uid 65534 (setpriv) holding n idle connections to each port, after churn_ms of
    connect/close; it prints what it did, then holds them until its stdin closes."""
    py = "/usr/bin/python3" if os.path.exists("/usr/bin/python3") else os.path.realpath(
        sys.executable)
    return subprocess.Popen([*NOBODY, py, "-I", "-c", HOSTILE, str(tcp_port), str(web_port),
                             str(n), str(churn_ms)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def fds(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))
