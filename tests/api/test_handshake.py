"""rigd.api.handshake against a real Unix socket served by a thread that plays the daemon:
a busy answer sent before our write could be made is read and raised (a write larger than the
socket's buffer makes that ordering certain: it blocks until the peer closes unread), a
close that says nothing is that it closed, and after a hello's reply the lines that followed
come through the reader in order."""

import asyncio
import socket
import threading

import pytest

from rigd.api.handshake import Refused, connect

BUSY = b'{"jsonrpc":"2.0","id":null,"error":{"code":-32001,"message":"busy: full"}}\n'
BIG = b"x" * (8 << 20)  # past any socket buffer: the write is still under way at the close


def _daemon(tmp_path, said: bytes, read_first: bool = False) -> str:
    """A socket whose one connection is sent `said` and closed (after reading a line, where
    read_first)."""
    path = str(tmp_path / "d.sock")
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    srv.bind(path)
    srv.listen()

    def serve() -> None:
        c, _ = srv.accept()
        c.settimeout(10.0)
        if read_first:
            buf = b""
            while b"\n" not in buf:
                buf += c.recv(65536)
        c.sendall(said)
        c.close()
        srv.close()

    threading.Thread(target=serve, daemon=True).start()
    return path


def _connect(path: str, first: bytes, **kw):
    return asyncio.run(asyncio.wait_for(connect(path, first, **kw), 30.0))


@pytest.mark.parametrize("reply", [False, True])
def test_a_busy_answer_before_our_write_is_raised(tmp_path, reply):
    with pytest.raises(Refused) as told:
        _connect(_daemon(tmp_path, BUSY), BIG, reply=reply)
    assert str(told.value) == "busy: full" and told.value.line == BUSY
    assert told.value.reply["error"]["code"] == -32001


@pytest.mark.parametrize("said", [b"", b"not json\n", b"[" * 100_000 + b"\n"])
def test_a_close_that_says_nothing_useful_is_a_connection_error(tmp_path, said):
    with pytest.raises(ConnectionError):
        _connect(_daemon(tmp_path, said), BIG, reply=False)


def test_the_lines_after_hellos_reply_come_through_the_reader_in_order(tmp_path):
    lines = [b'{"jsonrpc":"2.0","id":1,"result":{"server":"rigd"}}\n',
             *(b'{"jsonrpc":"2.0","method":"sample","params":{"n":%d}}\n' % i for i in range(3))]
    path = _daemon(tmp_path, b"".join(lines), read_first=True)

    async def run() -> list[bytes]:
        r, w = await connect(path, b'{"jsonrpc":"2.0","id":1,"method":"hello"}\n')
        got = [await r.readline() for _ in range(3)]
        w.close()
        return got

    assert asyncio.run(asyncio.wait_for(run(), 30.0)) == lines[1:]
