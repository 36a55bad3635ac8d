"""The systemd notify protocol (sd_notify(3)): READY=1, WATCHDOG=1, STATUS=..., STOPPING=1 as
datagrams to the AF_UNIX socket named by $NOTIFY_SOCKET (abstract when it starts with "@").

Written here rather than taken from a package: the protocol is one sendto() of a datagram, and
the kept options do not fit: `sdnotify` (last release 2017) swallows every error silently, and
`systemd-python` / `cysystemd` are C extensions that need libsystemd's headers to build, which a
clean CI machine or a lab PC's venv does not have.
"""

from __future__ import annotations

import os
import socket


class Notifier:
    """Sends to the service manager, if there is one; without $NOTIFY_SOCKET every call is a
    no-op, so the daemon runs the same under systemd, in a shell and in tests."""

    def __init__(self, environ: dict[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        addr = env.get("NOTIFY_SOCKET", "")
        self.addr = "\0" + addr[1:] if addr.startswith("@") else addr
        self.sock: socket.socket | None = None
        self.error: str | None = None  # the first failed send, said once by the caller
        if self.addr:
            try:
                self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            except OSError as exc:
                self.error = f"cannot create the notify socket: {exc.strerror or exc}"
        self.watchdog_s = watchdog_interval(env)

    @property
    def active(self) -> bool:
        return self.sock is not None

    def send(self, **fields: str) -> bool:
        """One datagram of KEY=value lines (keys upper-cased); False if it could not be sent."""
        if self.sock is None:
            return False
        msg = "\n".join(f"{k.upper()}={v}" for k, v in fields.items()).encode()
        try:
            self.sock.sendto(msg, self.addr)
            return True
        except OSError as exc:
            if self.error is None:
                self.error = f"notify to {self.addr.lstrip(chr(0))!r} failed: {exc.strerror or exc}"
            return False

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


def watchdog_interval(env: dict[str, str]) -> float | None:
    """The watchdog timeout [s] systemd set (WatchdogSec=), if it is meant for this process:
    $WATCHDOG_USEC, and $WATCHDOG_PID when set must be our pid (sd_watchdog_enabled(3))."""
    usec = env.get("WATCHDOG_USEC", "")
    pid = env.get("WATCHDOG_PID", "")
    if not usec.isdigit() or int(usec) == 0 or (pid and pid != str(os.getpid())):
        return None
    return int(usec) * 1e-6
