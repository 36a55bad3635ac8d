"""The API gateway process: the daemon's TCP listener and the operator page, served outside
the daemon's interpreter (rigd.api.gateway spawns it).

A stranger's connection costs Python (accept, a transport, a task, a close: up to 1 ms each
under a churn), and in the daemon that Python holds the GIL the tick waits for. Here it costs
this process alone, niced and never SCHED_FIFO. A TCP connection holds one of max_pending
slots until it says hello with the token within HELLO_TIMEOUT_S of its connect; only then is
a connection to the daemon's Unix socket opened, its first line a header naming the peer, and
the bytes spliced both ways: the daemon sees authenticated traffic alone. The page is
rigd.api.web.app, a client of the same socket. The daemon's side:

    python -m rigd.api.gateway_main SOCKET   stdin: one JSON line (the settings, the tokens,
    the listening sockets' fds), then held open: its end is the daemon gone or closing the
    endpoint, and this exits (SIGINT and SIGTERM are ignored).
    stdout: JSON lines, {"ready": true} and then the counts whenever they change.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import os
import signal
import socket
import sys
import time
from pathlib import Path

from . import protocol as rpc
from .faults import Faults
from .handshake import Refused, connect
from .refused import Hello, Invalid, validate

HELLO_TIMEOUT_S = 5.0  # from connect, however the client spends it
NICE = 10  # below the daemon's threads at normal scheduling
REPORT_S = 0.2  # how often changed counts go to the daemon
CHUNK = 64 * 1024


def header(peer: str) -> bytes:
    """The first line of a connection the gateway opens to the daemon: who is behind it."""
    return json.dumps({"gateway": peer}).encode() + b"\n"


def below_the_daemon() -> None:
    """Normal scheduling, niced: a SCHED_FIFO daemon's policy is inherited across exec."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        pass
    try:
        os.nice(NICE)
    except OSError:
        pass


class Gate:
    """The TCP side: hello and the token checked here, then spliced to the daemon."""

    def __init__(self, cfg: dict, daemon: Path) -> None:
        self.token: str | None = cfg["token"]
        self.max_pending: int = cfg["max_pending"]
        self.daemon = daemon
        self.counts = {"pending": 0, "turned_away": 0, "cut": 0, "refused": 0, "forwarded": 0}

    async def client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        c = self.counts
        peer = writer.get_extra_info("peername")
        who = f"tcp {peer[0]}:{peer[1]}" if peer else "tcp client"
        if c["pending"] >= self.max_pending:
            c["turned_away"] += 1
            writer.write(rpc.line(rpc.error(None, rpc.BUSY, f"{c['pending']} connections "
                                            f"waiting for hello (api.max_pending): try "
                                            f"again later")))
            writer.close()
            return
        c["pending"] += 1
        hello: bytes | None = None
        try:
            hello = await self.hello(reader, writer)
        except (ConnectionError, OSError):
            pass
        finally:
            c["pending"] -= 1
        if hello is None:
            writer.close()
            return
        await self.splice(reader, writer, hello, who)

    def _send(self, writer: asyncio.StreamWriter, obj) -> None:
        if not writer.transport.is_closing():
            writer.write(rpc.line(obj))

    async def hello(self, reader: asyncio.StreamReader, writer) -> bytes | None:
        """The hello line with the right token, or None (the client told why, as the daemon
        tells it: the same codes and messages)."""
        deadline = time.monotonic() + HELLO_TIMEOUT_S
        c = self.counts
        while True:
            try:
                data = await asyncio.wait_for(reader.readuntil(b"\n"),
                                              max(deadline - time.monotonic(), 0.0))
            except asyncio.IncompleteReadError as exc:
                data = exc.partial
                if not data.strip():
                    return None
            except asyncio.LimitOverrunError:
                c["refused"] += 1
                c["cut"] += 1
                self._send(writer, rpc.error(None, rpc.TOO_LARGE, f"request over "
                                             f"{rpc.MAX_LINE} bytes: connection closed"))
                return None
            except asyncio.TimeoutError:
                c["cut"] += 1
                self._send(writer, rpc.error(None, rpc.UNAUTHORIZED, f"no hello with the token "
                                             f"within {HELLO_TIMEOUT_S:g} s: connection closed"))
                return None
            if not data.strip():
                continue
            rid, note = None, False
            try:
                obj = rpc.decode(data)
                if isinstance(obj, list):
                    if not obj or len(obj) > rpc.MAX_BATCH:
                        raise rpc.RpcError(rpc.INVALID_REQUEST, f"invalid request: a batch "
                                           f"holds 1 to {rpc.MAX_BATCH} requests")
                    raise rpc.RpcError(rpc.UNAUTHORIZED, "unauthorized: hello with the token "
                                       "first (alone, not in a batch)")
                rid, method, params, note = rpc.request(obj)
                if method != "hello":
                    raise rpc.RpcError(rpc.UNAUTHORIZED,
                                       "unauthorized: hello with the token first")
                p = validate(method, Hello, params)  # methods.parse("hello"), light
            except rpc.RpcError as exc:
                c["refused"] += 1
                if not note:
                    self._send(writer, rpc.error(exc.id if exc.id is not None else rid,
                                                 exc.code, exc.message, exc.data))
                if exc.code == rpc.UNAUTHORIZED:
                    return None
                continue
            except Invalid as exc:
                c["refused"] += 1
                if not note:
                    code = rpc.INVALID_PARAMS if exc.fields else rpc.REFUSED
                    self._send(writer, rpc.error(rid, code, str(exc), exc.fields or None))
                continue
            tok = self.token
            if tok is None or not hmac.compare_digest(p.token.encode(), tok.encode()):
                c["refused"] += 1
                if not note:
                    self._send(writer, rpc.error(rid, rpc.UNAUTHORIZED,
                                                 "unauthorized: wrong token"))
                return None
            return data if data.endswith(b"\n") else data + b"\n"

    async def splice(self, reader, writer, hello: bytes, who: str) -> None:
        """The authenticated client and a connection of its own to the daemon, byte for byte
        both ways until either end closes."""
        try:  # the hello on the plain socket: a busy daemon's answer is forwarded (handshake)
            dr, dw = await asyncio.wait_for(connect(self.daemon, header(who) + hello,
                                                    reply=False, limit=CHUNK), HELLO_TIMEOUT_S)
        except Refused as exc:
            writer.write(exc.line)
            writer.close()
            return
        except (OSError, asyncio.TimeoutError) as exc:
            self._send(writer, rpc.error(None, rpc.BUSY, f"the daemon's socket is unreachable "
                                         f"from the gateway: {exc}"))
            writer.close()
            return
        self.counts["forwarded"] += 1

        async def pump(src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
            try:
                while data := await src.read(CHUNK):
                    dst.write(data)
                    await dst.drain()
            except (ConnectionError, OSError):
                pass
            finally:
                dst.transport.abort()

        await asyncio.gather(pump(reader, dw), pump(dr, writer))


async def serve(cfg: dict, daemon: Path) -> None:
    loop = asyncio.get_running_loop()
    counts: dict[str, int] = {}
    loop.set_exception_handler(Faults(counts, "rigd: api gateway"))
    stop = asyncio.Event()
    loop.add_reader(sys.stdin.fileno(), stop.set)  # readable: EOF, the daemon is gone
    gate = Gate(cfg, daemon)
    servers, page = [], None
    if cfg.get("tcp_fd") is not None:
        sock = socket.socket(fileno=cfg["tcp_fd"])
        servers.append(await asyncio.start_server(gate.client, sock=sock,
                                                  limit=rpc.MAX_LINE + 1))
    if cfg.get("web_fd") is not None:
        from .web.app import start_site

        page = await start_site(socket.socket(fileno=cfg["web_fd"]), daemon, cfg["web_token"],
                                cfg["web_max_connections"], header=header("page"))
    out = sys.stdout
    out.write('{"ready": true}\n')
    out.flush()
    said = None
    while not stop.is_set():
        now = {**gate.counts, "page_turned_away": page.turned_away if page else 0,
               "loop_errors": sum(counts.values())}
        if now != said:
            try:
                out.write(json.dumps(now) + "\n")
                out.flush()
            except (OSError, ValueError):
                break  # the daemon's end is gone
            said = now
        try:
            await asyncio.wait_for(stop.wait(), REPORT_S)
        except asyncio.TimeoutError:
            pass
    for srv in servers:
        srv.close()
    if page is not None:
        await page.close()


def main(argv: list[str]) -> int:
    below_the_daemon()
    # the daemon stops it (its stdin's end): a SIGTERM to the whole service (systemd's stop)
    # must not end it first, which the daemon would report as the gateway's death
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    try:
        cfg = json.loads(sys.stdin.readline() or "null")
        if not isinstance(cfg, dict) or len(argv) != 1:
            raise ValueError("expected the settings on stdin and the daemon's socket")
        asyncio.run(serve(cfg, Path(argv[0])))
    except (ValueError, OSError) as exc:
        print(f"rigd: api gateway: {exc}", file=sys.stderr, flush=True)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
