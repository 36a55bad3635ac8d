"""The first bytes of a connection to the daemon's socket from asyncio (the operator page, the
gateway's splice), done on the plain socket before any stream exists.

Over api.max_clients the daemon answers a new connection at once with a busy error and closes
it, without reading. Where that close reaches us before our first write, an asyncio
transport's failed write closes it at once and drops the busy line unread: the client would
hear that the daemon closed, not why. connect() writes on the plain socket instead, reads what
the daemon said before closing, and raises it as Refused.
"""

from __future__ import annotations

import asyncio
import socket
from pathlib import Path

from ..errors import RigdError
from .protocol import MAX_REPLY, reply as reply_of


class Refused(RigdError):
    """The daemon answered with an error and closed (busy): its line, raw and parsed."""

    def __init__(self, line: bytes, reply: dict) -> None:
        e = reply.get("error")
        super().__init__(e.get("message", "") if isinstance(e, dict) else str(e))
        self.line, self.reply = line, reply


async def connect(path: Path, first: bytes, reply: bool = True, limit: int = MAX_REPLY
                  ) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
    """A connection to the daemon's socket that has sent `first` (the gateway's header line,
    hello, whatever follows). reply: hello has an id, and its reply is read here (an error
    raises Refused; the lines after it come through the reader, in order). Without reply (the
    gateway's splice: the client's own hello may be a notification), only a write the daemon
    had closed is answered here: with what it said before closing (Refused), or that it
    closed. limit: the reader's (rigd.api.client's by default; it bounds what is buffered)."""
    loop = asyncio.get_running_loop()
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.setblocking(False)
    try:
        await loop.sock_connect(sock, str(path))
        try:
            await loop.sock_sendall(sock, first)
            closed = False
        except (BrokenPipeError, ConnectionResetError):
            closed = True  # what it said before closing is read below
        rest = b""
        if reply or closed:
            line, rest = await _line(loop, sock, limit)
            msg = reply_of(line)
            if isinstance(msg, dict) and "error" in msg:
                raise Refused(line + b"\n", msg)
            if closed or not isinstance(msg, dict):
                raise ConnectionError("the daemon closed the connection" if closed else
                                      f"the daemon's reply to hello is not an object: "
                                      f"{line[:80]!r}")
        reader = asyncio.StreamReader(limit=limit)
        reader.feed_data(rest)  # before the transport's first read: the order kept
        protocol = asyncio.StreamReaderProtocol(reader)
        transport, _ = await loop.create_unix_connection(lambda: protocol, sock=sock)
        return reader, asyncio.StreamWriter(transport, protocol, reader, loop)
    except BaseException:
        sock.close()
        raise


async def _line(loop: asyncio.AbstractEventLoop, sock: socket.socket, limit: int
                ) -> tuple[bytes, bytes]:
    """The first line the daemon sends (without its newline), and what came after it."""
    buf = bytearray()
    while b"\n" not in buf:
        try:
            chunk = await loop.sock_recv(sock, 1 << 16)
        except (ConnectionResetError, BrokenPipeError):
            chunk = b""
        if not chunk:
            raise ConnectionError("the daemon closed the connection")
        buf += chunk
        if len(buf) > limit:
            raise ConnectionError("reply line too long")
    line, rest = bytes(buf).split(b"\n", 1)
    return line, rest
