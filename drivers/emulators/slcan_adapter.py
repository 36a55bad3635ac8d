"""The device side of a USB-CAN adapter speaking SLCAN (Lawicel ASCII), on a pty: the wire and
the adapter between python-can's real `slcan` interface in the daemon and an emulated node in
another process. What a python-can `virtual` bus cannot do: cross a process boundary.

The node uses it like a python-can bus: send(msg) puts a frame on the host's side, recv()
returns the host's frames. Host commands O / C / S<n> / L are acknowledged with CR.
"""

from __future__ import annotations

import os
import select
from pathlib import Path

from .pty_link import PublishedPty


class SlcanAdapter:
    def __init__(self, link: Path) -> None:
        import can

        self._msg = can.Message
        self._pty = PublishedPty(link)  # LinkError if link may not be published at
        self._master = self._pty.master
        self._buf = b""
        self.open = False  # the host sent O: frames flow

    def send(self, msg, timeout: float | None = None) -> None:
        if not self.open:
            return  # a closed adapter puts nothing on the host's side
        kind, width = ("T", 8) if msg.is_extended_id else ("t", 3)
        line = f"{kind}{msg.arbitration_id:0{width}X}{len(msg.data)}{bytes(msg.data).hex().upper()}\r"
        try:
            os.write(self._master, line.encode("ascii"))
        except OSError:
            pass

    def recv(self, timeout: float | None = None):
        """The next data frame from the host within timeout, answering commands on the way."""
        while True:
            frame = self._next_line()
            while frame is not None:
                msg = self._handle(frame)
                if msg is not None:
                    return msg
                frame = self._next_line()
            r, _, _ = select.select([self._master], [], [], timeout or 0.0)
            if not r:
                return None
            try:
                self._buf += os.read(self._master, 4096)
            except OSError:
                return None
            timeout = 0.0

    def _next_line(self) -> bytes | None:
        if b"\r" not in self._buf:
            return None
        line, _, self._buf = self._buf.partition(b"\r")
        return line

    def _handle(self, line: bytes):
        s = line.decode("ascii", "replace").strip("\n")
        if not s:
            return None
        c = s[0]
        reply = b"\r"
        msg = None
        try:
            if c in "OL":
                self.open = True
            elif c == "C":
                self.open = False
            elif c in "tT":
                w = 3 if c == "t" else 8
                n = int(s[1 + w])
                msg = self._msg(arbitration_id=int(s[1:1 + w], 16), is_extended_id=c == "T",
                                data=bytes.fromhex(s[2 + w:2 + w + 2 * n]))
                reply = b"z\r" if c == "t" else b"Z\r"
            elif c not in "SsVvNFZ":
                reply = b"\a"
        except (ValueError, IndexError):
            reply, msg = b"\a", None
        try:
            os.write(self._master, reply)
        except OSError:
            pass
        return msg

    def shutdown(self) -> None:
        self._pty.close()
