"""`rigd emulate` as a child process, for HIL tests and benchmarks: started, awaited until it
says "ready", its output kept, stopped by its own pid (SIGTERM, or SIGKILL on request)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from typing import Sequence


def rigd_args(command: Sequence[str], config: str, sets: Sequence[str] = ()) -> list[str]:
    """argv of `rigd COMMAND --config CONFIG --set S ...` in this interpreter."""
    return [sys.executable, "-m", "rigd", *command, "--config", str(config),
            *(a for s in sets for a in ("--set", s))]


class EmulatorProcess:
    def __init__(self, config: str, sets: Sequence[str] = (), ready_s: float = 20.0) -> None:
        self.cmd = rigd_args(["emulate"], config, sets)
        self.ready_s = ready_s
        self.lines: list[str] = []
        self.proc: subprocess.Popen | None = None
        self._ready = threading.Event()

    def __enter__(self) -> "EmulatorProcess":
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1)
        threading.Thread(target=self._pump, daemon=True).start()
        if not self._ready.wait(self.ready_s) or self.proc.poll() is not None:
            self.stop()
            raise RuntimeError(f"emulator did not become ready: {' '.join(self.cmd)}\n"
                               + "\n".join(self.lines))
        return self

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            if "ready" in line:
                self._ready.set()
        self._ready.set()

    def wait_for(self, text: str, timeout_s: float) -> str | None:
        """The first output line containing text, waiting up to timeout_s for it."""
        end = time.monotonic() + timeout_s
        while True:
            for line in list(self.lines):
                if text in line:
                    return line
            if time.monotonic() > end:
                return None
            time.sleep(0.02)

    def stop(self, sig: int = signal.SIGTERM) -> int:
        if self.proc is None:
            return 0
        if self.proc.poll() is None:
            os.kill(self.proc.pid, sig)
        try:
            rc = self.proc.wait(10.0)
        except subprocess.TimeoutExpired:
            os.kill(self.proc.pid, signal.SIGKILL)
            rc = self.proc.wait(5.0)
        time.sleep(0.05)  # let the reader thread take the last lines
        return rc

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def output(self) -> str:
        return "\n".join(self.lines)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def private_sets(name: str, tmp: str) -> list[str]:
    """--set overrides that give one HIL config (hil_config(name)) a link nobody else uses, so
    runs in parallel (other engineers, CI) do not meet on the same port, path or bus."""
    tag = f"{os.getpid()}-{time.monotonic_ns()}"
    if name in ("serial", "firmware"):
        return [f'driver.port="{tmp}/daq"']
    if name == "modbus-tcp":
        return [f"driver.port={free_port()}"]
    if name == "modbus-rtu":
        return [f'driver.serial_port="{tmp}/rtu"']
    if name == "can-slcan":  # hil-can.toml across processes: an emulated SLCAN adapter on a pty
        return ['driver.interface="slcan"', f'driver.channel="{tmp}/can"',
                "driver.options={sleep_after_open=0}"]
    return [f'driver.channel="rigd-hil-{tag}"']


def hil_config(name: str) -> str:
    """The shipped HIL scenario of a driver name: config/hil-NAME.toml (can-slcan: hil-can)."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return os.path.join(root, "config", f"hil-{'can' if name == 'can-slcan' else name}.toml")
