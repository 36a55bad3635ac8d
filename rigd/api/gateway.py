"""The daemon's side of the API gateway process (rigd.api.gateway_main): spawned with the
TCP and page listeners the endpoint bound, supervised, stopped with the endpoint.

The loop never depends on it: it is one more client of the Unix socket. Its stdin is a pipe
the daemon holds, so however the daemon ends (SIGKILL too) the gateway sees EOF and exits; its
stdout carries its counts, which status shows. A gateway that exits while the daemon runs is an
error event in the log (api_gateway_died) and on stderr; the control socket serves on.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path
from typing import Callable

from .paths import EndpointError

STOP_S = 3.0  # the gateway's own shutdown (the page's connections closed) before a kill
COUNTS = ("pending", "turned_away", "cut", "refused", "forwarded", "page_turned_away",
          "loop_errors")


class Gateway:
    """One gateway process for the endpoint's TCP listener and page listener (either None)."""

    def __init__(self, daemon_socket: Path, settings: dict, tcp: socket.socket | None,
                 web: socket.socket | None, on_death: Callable[[str], None]) -> None:
        """Spawned, not waited for: the listeners already listen, so a client that connects
        before the gateway is up waits in their queue. on_death(why): the gateway ended
        while the daemon still runs (or never started)."""
        self.counts = dict.fromkeys(COUNTS, 0)
        self.alive = False  # from its ready line to its end
        self._closing = False
        self._on_death = on_death
        fds = {k: s.fileno() for k, s in (("tcp_fd", tcp), ("web_fd", web)) if s is not None}
        r, self._pipe = os.pipe()
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "rigd.api.gateway_main", str(daemon_socket)],
                stdin=r, stdout=subprocess.PIPE, pass_fds=tuple(fds.values()),
                close_fds=True,  # not the daemon's stdout: it carries the --json summary
                process_group=0)  # a Ctrl-C to the daemon's group is the daemon's to handle
        except OSError as exc:
            os.close(self._pipe)
            raise EndpointError(f"api: cannot start the gateway ({sys.executable}): "
                                f"{exc.strerror or exc}") from None
        finally:
            os.close(r)
        self.pid = self.proc.pid
        os.write(self._pipe, json.dumps({**settings, **fds}).encode() + b"\n")
        self._thread = threading.Thread(target=self._watch, name="rigd-api-gateway",
                                        daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        for raw in self.proc.stdout:
            try:
                msg = json.loads(raw)
            except ValueError:
                continue
            if not isinstance(msg, dict):
                continue
            if msg.get("ready"):
                self.alive = True
            else:
                self.counts.update((k, v) for k, v in msg.items() if k in self.counts)
        rc = self.proc.wait()
        self.alive = False
        if not self._closing:
            how = f"signal {-rc}" if rc < 0 else f"exit {rc}"
            self._on_death(f"the API gateway (pid {self.pid}) ended ({how}): TCP and the "
                           f"operator page are down; the control socket serves on")

    def status(self) -> dict:
        return {"pid": self.pid, "alive": self.alive}

    def close(self) -> None:
        """Its stdin closed (it stops serving and exits), then a kill if it has not."""
        self._closing = True
        try:
            os.close(self._pipe)
        except OSError:
            pass
        try:
            self.proc.wait(STOP_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(STOP_S)
        self._thread.join(STOP_S)
        self.proc.stdout.close()
