"""The operator page: an aiohttp app on 127.0.0.1, a client of the daemon's control socket.

The daemon's gateway process serves it ([api] web_port: rigd.api.gateway_main), or `rigd ctl
serve` from outside; either way every request goes through the socket as any client's, named
"operator page" in the log. Access: the page's URL carries a token once (?token=...), which
becomes an HttpOnly, SameSite=Strict cookie; every other request needs that cookie, a Host of
127.0.0.1 or localhost (against DNS rebinding) and, for the RPC and the live socket, an Origin
of the page itself.
Bounded: at most [api] web_max_connections connections at once (one more is answered 503 and
closed before aiohttp sees it), and one that sends no request is closed after IDLE_S.
Plots: uPlot (static/uPlot.iife.min.js, MIT, vendored: the machines reach no CDN).
"""

from __future__ import annotations

import asyncio
import hmac
import itertools
import json
import secrets
import socket
import sys
from pathlib import Path
from typing import Any

from aiohttp import WSMsgType, web

from ..handshake import Refused, connect
from ..protocol import reply

STATIC = Path(__file__).with_name("static")
COOKIE = "rigd_token"
CALL_TIMEOUT_S = 10.0
LIVE_HZ = 10.0
LOCAL = ("127.0.0.1", "localhost")
IDLE_S = 10.0  # a connection with no request under way is closed after this long
FULL = (b"HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain\r\nConnection: close"
        b"\r\nContent-Length: 46\r\n\r\nrigd: the page has all the connections it takes")


class Daemon:
    """One JSON-RPC connection to the daemon's socket per user (calls in order)."""

    def __init__(self, path: Path, name: str = "operator page", header: bytes = b"") -> None:
        self.path, self.name, self.header = path, name, header
        self._lock = asyncio.Lock()
        self._rw: tuple[asyncio.StreamReader, asyncio.StreamWriter] | None = None
        self._ids = itertools.count(1)

    async def _open(self) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
        rid = next(self._ids)
        hello = json.dumps({"jsonrpc": "2.0", "id": rid, "method": "hello",
                            "params": {"client": self.name}}).encode() + b"\n"
        return await asyncio.wait_for(connect(self.path, self.header + hello), CALL_TIMEOUT_S)

    async def _roundtrip(self, r, w, method: str, params: Any) -> dict:
        rid = next(self._ids)
        w.write(json.dumps({"jsonrpc": "2.0", "id": rid, "method": method,
                            "params": params or {}}).encode() + b"\n")
        while True:
            msg = reply(await asyncio.wait_for(r.readline(), CALL_TIMEOUT_S) or b"null")
            if msg is None:
                raise ConnectionError("the daemon closed the connection")
            if isinstance(msg, dict) and msg.get("id") in (rid, None) and "method" not in msg:
                return msg

    async def call(self, method: str, params: Any) -> dict:
        """The daemon's JSON-RPC reply object (result or error: a refused hello's, busy)."""
        async with self._lock:
            for attempt in (0, 1):  # one reconnect: the daemon's side may have cut an idle link
                try:
                    if self._rw is None:
                        self._rw = await self._open()
                    return await self._roundtrip(*self._rw, method, params)
                except Refused as exc:
                    return exc.reply
                except (OSError, ConnectionError, asyncio.TimeoutError, ValueError):
                    self.close()
                    if attempt:
                        raise
        raise ConnectionError("unreachable")

    def close(self) -> None:
        if self._rw is not None:
            self._rw[1].close()
            self._rw = None


def _allowed_host(request: web.Request) -> bool:
    host = (request.host or "").rsplit(":", 1)[0]
    return host in LOCAL


def _same_origin(request: web.Request) -> bool:
    origin = request.headers.get("Origin")
    return origin is None or origin == f"http://{request.host}"


def make_app(daemon_socket: Path, token: str, header: bytes = b"") -> web.Application:
    """header: the first line of each connection to the daemon (the gateway's: who it is)."""
    daemon = Daemon(daemon_socket, header=header)
    sockets: set[web.WebSocketResponse] = set()  # closed on shutdown: none holds it open

    def authed(request: web.Request) -> bool:
        return hmac.compare_digest(request.cookies.get(COOKIE, "").encode(), token.encode())

    @web.middleware
    async def guard(request: web.Request, handler):
        if not _allowed_host(request):
            return web.Response(status=421, text="rigd: the operator page answers only to "
                                "127.0.0.1 or localhost")
        if request.path == "/" and "token" in request.query:
            if not hmac.compare_digest(request.query["token"].encode(), token.encode()):
                return web.Response(status=403, text="rigd: wrong token")
            resp = web.HTTPFound("/")
            resp.set_cookie(COOKIE, token, httponly=True, samesite="Strict", path="/")
            return resp
        if not authed(request):
            return web.Response(status=401, text="rigd: open the page's URL with its token "
                                "(printed by rigd ctl serve; rigd ctl status shows the "
                                "daemon's own)")
        if request.method != "GET" or request.path == "/live":
            if not _same_origin(request):
                return web.Response(status=403, text="rigd: cross-origin request refused")
        return await handler(request)

    async def index(request: web.Request) -> web.FileResponse:
        return web.FileResponse(STATIC / "index.html")

    async def rpc(request: web.Request) -> web.Response:
        try:
            body = await request.json()
            method, params = body["method"], body.get("params") or {}
            if not isinstance(method, str) or method in ("hello", "subscribe"):
                raise ValueError(method)
        except (ValueError, KeyError, TypeError):
            return web.json_response({"error": {"code": -32600, "message": "expected "
                                                "{method, params}"}}, status=400)
        try:
            reply = await daemon.call(method, params)
        except (OSError, ConnectionError, asyncio.TimeoutError) as exc:
            return web.json_response({"error": {"code": -32099, "message": f"daemon "
                                                f"unreachable: {exc}"}}, status=502)
        return web.json_response(reply)

    async def live(request: web.Request) -> web.WebSocketResponse:
        """The daemon's sample and event notifications, relayed (its own connection)."""
        ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=4096)
        await ws.prepare(request)
        sockets.add(ws)
        try:
            r, w = await asyncio.wait_for(connect(daemon_socket, header + (
                b'{"jsonrpc":"2.0","id":1,"method":"hello","params":{"client":'
                b'"operator page (live)"}}\n{"jsonrpc":"2.0","id":2,"method":"subscribe",'
                b'"params":' + json.dumps({"rate_hz": LIVE_HZ}).encode() + b"}\n")),
                CALL_TIMEOUT_S)
        except Refused as exc:  # busy: the page's status call says why
            await ws.close(message=str(exc).encode()[:120])
            return ws
        except (OSError, asyncio.TimeoutError) as exc:
            await ws.close(message=f"daemon unreachable: {exc}".encode()[:120])
            return ws

        async def relay() -> None:
            while True:
                data = await r.readline()
                if not data:
                    break
                if ws.closed:
                    break
                # a slow browser holds this await: the daemon then drops samples for this
                # connection (its stream buffer), nothing waits on the daemon's side
                await ws.send_str(data.decode().rstrip("\n"))

        task = asyncio.get_running_loop().create_task(relay())
        try:
            async for msg in ws:  # the browser sends nothing we act on; this waits for close
                if msg.type == WSMsgType.ERROR:
                    break
        finally:
            sockets.discard(ws)
            task.cancel()
            w.close()
        return ws

    async def shutdown(_: web.Application) -> None:
        for ws in list(sockets):
            await ws.close(code=1001, message=b"rigd: the page server stops")

    app = web.Application(middlewares=[guard], client_max_size=64 * 1024)
    app.router.add_get("/", index)
    app.router.add_post("/rpc", rpc)
    app.router.add_get("/live", live)
    app.router.add_static("/static/", STATIC)
    app.on_shutdown.append(shutdown)
    app.on_cleanup.append(lambda _: _close(daemon))
    return app


async def _close(daemon: Daemon) -> None:
    daemon.close()


class _Full(asyncio.Protocol):
    """A connection past the bound: told so and closed, nothing parsed."""

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        transport.write(FULL)  # type: ignore[attr-defined]
        transport.close()


class Page:
    """The page served on a bound socket: aiohttp's request handling behind an accept of our
    own that counts the connections (aiohttp's sites have no bound)."""

    def __init__(self, runner: web.AppRunner, limit: int, accepts: int) -> None:
        self.runner, self.limit, self.accepts = runner, limit, accepts
        self.turned_away = 0
        self._server: asyncio.AbstractServer | None = None

    def _protocol(self) -> asyncio.Protocol:
        handler = self.runner.server
        if len(handler.connections) >= self.limit:
            self.turned_away += 1
            return _Full()
        return handler()

    async def start(self, sock: socket.socket) -> None:
        self._server = await asyncio.get_running_loop().create_server(
            self._protocol, sock=sock, backlog=self.accepts)

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
        await self.runner.cleanup()


async def start_site(sock: socket.socket, daemon_socket: Path, token: str,
                     limit: int = 32, accepts: int = 100, header: bytes = b"") -> Page:
    """Serve the page on an already bound loopback socket, in the running event loop;
    accepts: connections taken per round of the loop."""
    runner = web.AppRunner(make_app(daemon_socket, token, header), access_log=None,
                           handle_signals=False, keepalive_timeout=IDLE_S,
                           shutdown_timeout=2.0)
    await runner.setup()
    page = Page(runner, limit, accepts)
    await page.start(sock)
    return page


def serve(args) -> int:
    """`rigd ctl serve`: the page for the daemon `args` names, until Ctrl-C or SIGTERM."""
    from ..paths import find
    from ..paths import listen_loopback

    path = Path(args.socket) if args.socket else find(args.pid)
    sock = listen_loopback(args.port)
    token = secrets.token_urlsafe(24)
    port = sock.getsockname()[1]

    async def main() -> None:
        from ..faults import Faults

        asyncio.get_running_loop().set_exception_handler(Faults({}, "rigd ctl serve"))
        page = await start_site(sock, path, token)
        print(f"rigd ctl: operator page for {path} at http://127.0.0.1:{port}/?token={token}",
              flush=True)
        stop = asyncio.Event()
        import signal

        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        await stop.wait()
        await page.close()

    asyncio.run(main())
    print("rigd ctl: operator page closed", file=sys.stderr)
    return 0
