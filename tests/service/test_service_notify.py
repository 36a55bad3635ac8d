"""systemd notify: the daemon as a real process, $NOTIFY_SOCKET a real datagram socket bound
here. READY, then WATCHDOG at a steady pace, STATUS, and STOPPING last; WATCHDOG stops while a
fake driver stalls the loop, with the loop's own watchdog on: a stall within its watchdog_s
comes back (WATCHDOG again), one beyond it is interrupted (SIGUSR1, rigd.safety.watchdog) and
ends the run as a driver timeout, STOPPING=1 sent on the way out. The kernel's receive
timestamp of each datagram (SO_TIMESTAMPNS) says when it was sent, whatever this process's
own delays."""

import json
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from support.fakes import plugin_dist
from support.procs import reaped

ROOT = Path(__file__).resolve().parents[2]
STALL_AT_S = 3.0
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux's value; Python lacks the name

STALLING = """
    import json, os, time
    from typing import Literal
    from pydantic import BaseModel, ConfigDict
    from rigd.drivers.sim.config import SimDriverConfig
    from rigd.drivers.sim.driver import SimDriver

    class StallConfig(BaseModel):
        model_config = ConfigDict(extra="forbid")
        kind: Literal["stall_sim"]
        at_s: float
        stall_s: float

    class StallSim(SimDriver):
        '''The simulated rig, whose read blocks once for stall_s at rig time at_s (a link that
        hangs); it writes the stall's wall-clock start and end to $STALL_FILE.'''
        kind = "stall_sim"
        config_model = StallConfig

        def __init__(self, config, n_tanks):
            super().__init__(SimDriverConfig(), n_tanks)
            self.at_s, self.stall_s, self.done = config.at_s, config.stall_s, False

        def read(self, t):
            if not self.done and t >= self.at_s:
                self.done = True
                t0 = time.time_ns()
                self.note([t0])
                time.sleep(self.stall_s)  # the watchdog may interrupt it (LinkHung)
                self.note([t0, time.time_ns()])
            return super().read(t)

        def note(self, times):
            path = os.environ["STALL_FILE"]
            with open(path + ".tmp", "w") as f:
                json.dump(times, f)
            os.replace(path + ".tmp", path)  # the test never reads half a file
"""


class Listener(threading.Thread):
    """Collects (kernel receive time [ns], message) from a bound datagram socket."""

    def __init__(self, path: str) -> None:
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(path)
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.settimeout(0.2)
        self.got: list[tuple[int, str]] = []
        self.stop = False

    def run(self) -> None:
        while not self.stop:
            try:
                data, anc, _, _ = self.sock.recvmsg(4096, 1024)
            except socket.timeout:
                continue
            ns = time.time_ns()
            for level, kind, raw in anc:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                    sec, nsec = struct.unpack("qq", raw[:16])
                    ns = sec * 1_000_000_000 + nsec
            for line in data.decode().splitlines():
                self.got.append((ns, line))

    def wait_for(self, key: str, timeout_s: float, after: int = 0) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if any(m.startswith(key) for _, m in self.got[after:]):
                return True
            time.sleep(0.05)
        return False


@pytest.mark.parametrize("watchdog_s, stall_s", [(5.0, 2.0), (1.0, 30.0)],
                         ids=["stall-within-watchdog_s", "stall-beyond-watchdog_s"])
def test_notify_ready_watchdog_status_stopping_and_a_stalled_loop(tmp_path, watchdog_s,
                                                                   stall_s):
    plugin_dist(tmp_path, "rigd_stall_sim", "StallSim", STALLING)
    sock = str(tmp_path / "notify.sock")
    lis = Listener(sock)
    lis.start()
    stall_file = tmp_path / "stall.json"
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}:{ROOT}:{ROOT / 'tests'}",
           "NOTIFY_SOCKET": sock, "WATCHDOG_USEC": "400000", "STALL_FILE": str(stall_file)}
    env.pop("WATCHDOG_PID", None)
    cmd = [sys.executable, "-m", "rigd", "--duration", "forever", "--json",
           "--set", "loop.clock='wall'", "--set", "driver.kind='stall_sim'",
           "--set", f"driver.at_s={STALL_AT_S}", "--set", f"driver.stall_s={stall_s}",
           "--set", f"safety.watchdog_s={watchdog_s}", "--log", str(tmp_path / "run.mcap")]
    interrupted = stall_s > watchdog_s
    try:
        with reaped(subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)) as p:
            assert lis.wait_for("READY=1", 60), "no READY=1"
            deadline = time.monotonic() + 60
            while not stall_file.exists() and time.monotonic() < deadline:
                time.sleep(0.05)
            assert stall_file.exists(), "the driver never stalled"
            if not interrupted:
                while len(json.loads(stall_file.read_text())) < 2 and time.monotonic() < deadline:
                    time.sleep(0.05)
                n = len(lis.got)
                assert lis.wait_for("WATCHDOG=1", 30, after=n), "no WATCHDOG=1 after the stall"
                time.sleep(1.0)
                p.send_signal(signal.SIGTERM)
            out, err = p.communicate(timeout=60)
    finally:
        lis.stop = True
        lis.join(2)
    summary = json.loads(out)
    if interrupted:  # the loop's watchdog took the stuck read: a driver timeout, exit 3
        assert p.returncode == 3, err[-2000:]
        assert "timeout" in summary["stop_reason"], summary["stop_reason"]
    else:
        assert p.returncode == 0, err[-2000:]
        assert summary["stop_reason"] == "stopped by SIGTERM"
    msgs = [m for _, m in lis.got]
    keys = [m.split("=", 1)[0] for m in msgs]
    assert keys[0] == "READY" and msgs[0] == "READY=1"
    assert keys[-2:] == ["STOPPING", "STATUS"] and msgs[-1].startswith("STATUS=stopping")
    assert keys.count("STOPPING") == 1
    assert "STATUS" in keys[1:-2] and all(m.startswith("STATUS=t = ") for m in msgs[1:-2]
                                          if m.startswith("STATUS"))
    wd = [ns for ns, m in lis.got if m == "WATCHDOG=1"]
    stall = json.loads(stall_file.read_text())
    t0 = stall[0]
    t1 = stall[1] if len(stall) > 1 else float("inf")
    before = [ns for ns in wd if ns < t0]
    during = [ns for ns in wd if t0 + 50_000_000 < ns < t1]  # 50 ms: a tick already running
    after = [ns for ns in wd if ns >= t1]
    assert len(before) >= 5 and not during, (len(before), len(during), len(after))
    assert bool(after) != interrupted, len(after)  # back after a stall it survived, only
    # a steady stream (every WatchdogSec / 4 = 0.1 s while the loop ticks): outside the stall no
    # gap as long as the stall's (a generous bound: a loaded machine delays ticks, never 2 s)
    gaps = [(b - a) * 1e-9 for a, b in zip(before, before[1:])]
    assert max(gaps) < 2.0, gaps
