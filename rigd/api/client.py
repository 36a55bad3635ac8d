"""A synchronous JSON-RPC client of the control endpoint (what `rigd ctl` and the tests use)."""

from __future__ import annotations

import itertools
import json
import socket
from pathlib import Path
from typing import Any, Iterator

from .protocol import MAX_REPLY, reply
from ..errors import RigdError


class RpcFailed(RigdError):
    """The daemon answered with an error."""

    def __init__(self, code: int, message: str, data: Any = None) -> None:
        super().__init__(message)
        self.code, self.message, self.data = code, message, data


class Client:
    """One connection: call() waits for its reply (notifications that arrive meanwhile are
    kept for notifications()); every wait is bounded by timeout_s."""

    def __init__(self, path: str | Path | None = None, tcp: tuple[str, int] | None = None,
                 token: str = "", name: str = "rigd ctl", timeout_s: float = 10.0) -> None:
        if tcp is not None:
            self.sock = socket.create_connection(tcp, timeout=timeout_s)
        else:
            self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self.sock.settimeout(timeout_s)
            self.sock.connect(str(path))
        self._buf = b""
        self._ids = itertools.count(1)
        self._notes: list[dict] = []
        self.hello = self.call("hello", {"client": name, **({"token": token} if token else {})})

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _line(self) -> dict | list:
        while b"\n" not in self._buf:
            chunk = self.sock.recv(1 << 16)
            if not chunk:
                raise ConnectionError("the daemon closed the connection")
            self._buf += chunk
            if len(self._buf) > MAX_REPLY:
                raise ConnectionError("reply line too long")
        raw, self._buf = self._buf.split(b"\n", 1)
        return reply(raw)

    def send(self, method: str, params: dict | None = None) -> int:
        rid = next(self._ids)
        req: dict[str, Any] = {"jsonrpc": "2.0", "id": rid, "method": method}
        if params is not None:
            req["params"] = params
        try:
            self.sock.sendall(json.dumps(req).encode() + b"\n")
        except (BrokenPipeError, ConnectionResetError):  # not ours to raise as such: a broken
            self._said_before_closing(rid)  # pipe means our stdout's reader left
        return rid

    def _said_before_closing(self, rid: int) -> None:
        """The daemon closed before request rid: raise the error it said before closing, to
        this request or to none (busy, when it was over api.max_clients and answered at
        once), or that it closed. Notifications on the way are kept, as call() keeps them."""
        while True:
            try:
                msg = self._line()
            except ConnectionError:  # its end (EOF, a reset), or what it said is not JSON
                raise
            except OSError:  # a timeout
                raise ConnectionError("the daemon closed the connection") from None
            if isinstance(msg, dict) and "method" in msg and "id" not in msg:
                self._notes.append(msg)
            elif isinstance(msg, dict) and msg.get("id") in (rid, None) \
                    and isinstance(msg.get("error"), dict):
                e = msg["error"]
                raise RpcFailed(e.get("code", 0), e.get("message", ""), e.get("data"))

    def call(self, method: str, params: dict | None = None) -> Any:
        rid = self.send(method, params)
        while True:
            msg = self._line()
            if isinstance(msg, dict) and "method" in msg and "id" not in msg:
                self._notes.append(msg)
                continue
            if isinstance(msg, dict) and msg.get("id") in (rid, None):
                if "error" in msg:
                    e = msg["error"]
                    raise RpcFailed(e.get("code", 0), e.get("message", ""), e.get("data"))
                return msg["result"]

    def notifications(self) -> Iterator[dict]:
        """Notifications as they come (after subscribe), until the connection ends."""
        while True:
            while self._notes:
                yield self._notes.pop(0)
            msg = self._line()
            if isinstance(msg, dict) and "method" in msg:
                yield msg
