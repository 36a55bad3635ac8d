"""The control endpoint's thread: asyncio serving JSON-RPC lines on the Unix socket; loopback
TCP with a token and the operator page, when configured, are the gateway process's
(rigd.api.gateway), which forwards only authenticated traffic to this socket.

The sockets are bound by open(), before the rig is touched (a bad socket directory is a config
error, exit 2); serving starts with start(controls). Nothing here blocks the loop: commands go
through Controls.submit (a deque append) and come back through call_soon_threadsafe; queries
read what the loop publishes, and a query's answer and a stream's samples are built in the
tick's slack (gate.TickGate). Every client is bounded: a line over 64 KiB is refused and the
connection cut, requests beyond api.rate_per_s get an error and a sustained flood is cut off, a
client that does not read loses its stream samples and is cut off when even a reply cannot be
buffered.

What a client takes before it is authenticated is the gateway's: a TCP connection that has
not said hello holds one of its api.max_pending slots, and the daemon's Python sees the
connection only after hello with the token, when it takes one of api.max_clients (the
authenticated: the Unix socket's and TCP's after hello). A connection from the gateway begins
with a header line naming the peer behind it. The owner (the daemon's uid, or root, from
another process that is not the gateway) has OWNER_SLOTS more on the Unix socket that nobody
else can take, so its status, hold and stop always find a slot. An error on the endpoint's event
loop (an accept that finds no file descriptor: EMFILE) is counted and said once, never a
traceback. A churn of connections keeps the tick's slack too: the event loop's selector is gated
(gate.GatedSelector) and the listener accepts ACCEPTS connections a round.
"""

from __future__ import annotations

import asyncio
import json
import os
import secrets
import socket
import struct
import threading
import time
from pathlib import Path
from typing import Any

from ..console import say, shown
from . import protocol as rpc
from .commands import Busy, Controls
from .gate import GatedSelector, TickGate
from .faults import Faults
from .gateway import Gateway
from .methods import METHODS, Invalid, parse
from .paths import (QUEUE, EndpointError, default_socket, group_id, listen_loopback,
                    listen_unix, private_dir, read_token, service_dir, service_group)

APPLY_TIMEOUT_S = 5.0  # a command the loop has not taken by then is dropped, and said so
HEADER_TIMEOUT_S = 5.0  # the gateway's header line, from its connect
OWNER_SLOTS = 2
FD_BASE = 128  # the daemon's file descriptors besides its clients' (log, driver, pipes, Python)
NAME_CHARS = 100  # a client's name as the log and the terminals show it (hello)
STREAM_BUFFER = 64 * 1024  # a subscriber with this much unsent loses samples (counted)
MAX_BUFFER = 1024 * 1024  # a client with this much unsent is cut off
FLOOD = 3.0  # over-rate requests in a row, in seconds of the allowed rate, before the cut
ACCEPTS = 2  # connections the listener accepts per round of the loop (asyncio's: its backlog,
# 100): a churn of connects is taken a few at a time, between the ticks (gate.GatedSelector)


def fds_needed(api) -> int:
    """File descriptors a daemon or its gateway (which inherits the limit) with these [api]
    budgets may hold: each budget full, and the rest of the daemon
    (config/systemd/rigd.service's LimitNOFILE has room for the most)."""
    # a page's connection, and its end of the daemon's socket for the live view
    web = 2 * api.web_max_connections if api.web_port is not None else 0
    return FD_BASE + 2 * api.max_clients + OWNER_SLOTS + api.max_pending + web


def fd_room(api) -> None:
    """RLIMIT_NOFILE raised to fds_needed() where the hard limit allows; EndpointError where
    it does not: a daemon that runs out of fds with its budgets full could not accept the
    owner's stop."""
    import resource

    need = fds_needed(api)
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft != resource.RLIM_INFINITY and soft < need:
        if hard != resource.RLIM_INFINITY and hard < need:
            raise EndpointError(f"api: the budgets (max_clients, max_pending, "
                                f"web_max_connections) need {need} file descriptors; the "
                                f"limit is {hard} (ulimit -n, systemd LimitNOFILE)")
        resource.setrlimit(resource.RLIMIT_NOFILE, (need, hard))


def need_web() -> None:
    """The page needs aiohttp (the `web` extra); without it, a config error before the rig."""
    import importlib.util

    if importlib.util.find_spec("aiohttp") is None:
        raise EndpointError("api.web_port: the operator page needs aiohttp (pip install "
                            "'rigd[web]')")


class Endpoint:
    """The daemon's control endpoint (module docstring)."""

    def __init__(self, api) -> None:
        self.cfg = api
        if api.web_port is not None:
            need_web()
        fd_room(api)
        gid = group_id(api.group) if api.group else None
        if api.socket or service_dir() is None:
            self.path = Path(api.socket) if api.socket else default_socket()
            private_dir(self.path.parent, gid)
        else:  # under systemd: the fixed path rigd ctl finds (paths.SERVICE_SOCKET)
            self.path = service_dir() / "rigd.sock"
            gid = service_group(self.path.parent, gid)
        self.token = read_token(api.token_file) if api.token_file else None
        us, self._inode = listen_unix(self.path, 0o660 if gid is not None else 0o600, gid, QUEUE)
        us.setblocking(False)
        self._unix = us
        self._tcp = self._web = None
        try:
            if api.tcp_port is not None:
                self._tcp = listen_loopback(api.tcp_port)
            if api.web_port is not None:
                self._web = listen_loopback(api.web_port)
        except EndpointError:
            self._close_listeners()
            self._unlink()
            raise
        self.web_token = self.token or secrets.token_urlsafe(24)
        self.tcp_port = self._tcp.getsockname()[1] if self._tcp is not None else None
        self.web_port = self._web.getsockname()[1] if self._web is not None else None
        self.gateway: Gateway | None = None
        self.controls: Controls | None = None
        self.clients = 0  # authenticated connections (api.max_clients, OWNER_SLOTS)
        self.turned_away = 0  # connections closed at once: their budget was full
        self.faults: dict[str, int] = {}  # the event loop's errors by kind (Faults)
        self.refused = 0  # requests refused here (malformed, invalid, busy, too large)
        self.cut = 0  # connections cut off (too large, flood, slow)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._tasks: set[asyncio.Task] = set()

    # ---- the daemon's side ---------------------------------------------------------------

    def start(self, controls: Controls, timeout_s: float = 10.0) -> None:
        self.controls = controls
        self.gate = TickGate(controls.loop.clock)
        controls.endpoint = {"socket": str(self.path), "tcp_port": self.tcp_port}
        self._thread = threading.Thread(target=self._run, name="rigd-api", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s) or self._error is not None:
            self.close()
            raise EndpointError(f"api: the endpoint did not start: {self._error}")
        if self._tcp is not None or self._web is not None:
            self._start_gateway()

    def _start_gateway(self) -> None:
        """The gateway takes the TCP and page listeners (the daemon keeps no copy)."""
        cfg = self.cfg
        try:
            self.gateway = Gateway(self.path, {
                "token": self.token, "web_token": self.web_token,
                "max_pending": cfg.max_pending, "web_max_connections": cfg.web_max_connections,
            }, self._tcp, self._web, self._gateway_died)
        finally:
            self._close_listeners()
        if self.web_port is not None:
            self.controls.page_url = (f"http://127.0.0.1:{self.web_port}/"
                                      f"?token={self.web_token}")

    def _gateway_died(self, why: str) -> None:
        """On the gateway's watcher thread: said now, and an event in the log."""
        say(f"rigd: api: {why}")
        try:
            self.controls.notice("error", "api_gateway_died", why)
        except Busy:
            pass  # the command queue is full: stderr has it

    def _close_listeners(self) -> None:
        for s in (self._tcp, self._web):
            if s is not None:
                s.close()

    def describe(self) -> str:
        out = f"control socket {self.path}"
        if self.tcp_port is not None:
            out += f", tcp 127.0.0.1:{self.tcp_port} (token)"
        if self.web_port is not None:
            out += f", operator page http://127.0.0.1:{self.web_port}/ (token)"
        if self.gateway is not None:
            out += f" (gateway pid {self.gateway.pid})"
        return out

    def totals(self) -> dict[str, int]:
        """The endpoint's counts with its gateway's: what status and the last event say."""
        g = self.gateway.counts if self.gateway is not None else {}
        return {"clients": self.clients, "pending": g.get("pending", 0),
                "turned_away": (self.turned_away + g.get("turned_away", 0)
                                + g.get("page_turned_away", 0)),
                "cut": self.cut + g.get("cut", 0), "refused": self.refused + g.get("refused", 0),
                "loop_errors": sum(self.faults.values()) + g.get("loop_errors", 0)}

    def counts(self) -> str:
        c = self.controls
        applied, rejected = (c.applied, c.rejected) if c is not None else (0, 0)
        n = self.totals()
        return (f"endpoint closed: {applied} command(s) applied, {rejected + n['refused']} "
                f"request(s) rejected, {n['cut']} connection(s) cut off, {n['turned_away']} "
                f"turned away (budget full)")

    def close(self, timeout_s: float = 3.0) -> None:
        """Remove the socket file, then stop serving (clients are disconnected): while the
        file is there a connect succeeds."""
        self._unlink()
        if self.gateway is not None:
            self.gateway.close()
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None:
            try:
                loop.call_soon_threadsafe(stop.set)
            except RuntimeError:
                pass  # already closed
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._unix.close()
        self._close_listeners()

    def _unlink(self) -> None:
        try:
            if os.stat(self.path).st_ino == self._inode:
                os.unlink(self.path)
        except (OSError, AttributeError):
            pass

    # ---- the endpoint's thread -----------------------------------------------------------

    def _run(self) -> None:
        below_the_tick()
        loop = self._loop = asyncio.SelectorEventLoop(GatedSelector(self.gate))
        loop.set_exception_handler(Faults(self.faults))
        try:
            loop.run_until_complete(self._main())
        except BaseException as exc:  # noqa: BLE001 - start() reports it
            self._error = exc
            self._ready.set()
        finally:
            loop.close()

    async def _main(self) -> None:
        self._stop = asyncio.Event()
        server = await asyncio.start_unix_server(self._client, sock=self._unix,
                                                 limit=rpc.MAX_LINE + 1, backlog=ACCEPTS)
        self._unix.listen(QUEUE)
        keeper = asyncio.get_running_loop().create_task(self._keep_recent())
        self._ready.set()
        await self._stop.wait()
        keeper.cancel()
        server.close()
        for t in list(self._tasks):
            t.cancel()
        if self._tasks:
            await asyncio.wait(self._tasks, timeout=1.0)

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        self._tasks.add(task)
        conn = _Conn(self, reader, writer)
        try:
            if conn.via_gateway and not await conn.peer():
                return
            why = self.admit(conn)
            if why is None:
                await conn.serve()
            else:
                conn.send(rpc.error(None, rpc.BUSY, why))
        except (asyncio.CancelledError, ConnectionError):
            pass
        finally:
            conn.close()
            self.release(conn)
            self._tasks.discard(task)

    async def _keep_recent(self) -> None:
        """The recent samples for `recent` (Controls.keep_recent), off the tick's thread."""
        from .commands import HISTORY_HZ

        while True:
            await asyncio.sleep(1.0 / HISTORY_HZ)
            self.controls.keep_recent()

    def admit(self, conn: "_Conn") -> str | None:
        """A slot for conn in api.max_clients (module doc), or why there is none."""
        cap = self.cfg.max_clients + (OWNER_SLOTS if conn.owner else 0)
        if self.clients >= cap:
            self.turned_away += 1
            return f"{self.clients} clients connected (api.max_clients): try again later"
        self.clients += 1
        conn.slot = True
        return None

    def release(self, conn: "_Conn") -> None:
        if conn.slot:
            self.clients -= 1
        conn.slot = False


def below_the_tick() -> None:
    """Under SCHED_FIFO (rigd.runtime.rt: every thread at the tick's priority) this thread goes one
    below: a tick that wakes on the CPU where a busy endpoint runs takes the CPU at once, where
    an equal FIFO priority would make it wait for the endpoint to block."""
    if os.sched_getscheduler(0) == os.SCHED_FIFO:
        prio = os.sched_getparam(0).sched_priority
        if prio > 1:
            os.sched_setparam(0, os.sched_param(prio - 1))


class _Conn:
    """One client connection: reads lines, answers each in order, runs its stream."""

    def __init__(self, ep: Endpoint, reader, writer) -> None:
        self.ep, self.reader, self.writer = ep, reader, writer
        # the socket's mode is the check; the gateway has checked the token of what it forwards
        self.owner = False  # the daemon's uid (or root) from another process (OWNER_SLOTS)
        self.via_gateway = False  # from the gateway process: a header line names the peer
        self.slot = False  # holds one of max_clients (admit)
        self.who = self._identify()
        self.name = ""
        rate = ep.cfg.rate_per_s
        self.rate, self.tokens, self.t_fill = rate, rate, time.monotonic()
        self.over = 0  # refusals since the bucket was last full (FLOOD)
        self.stream: asyncio.Task | None = None
        self.dropped = 0
        self.closed = False

    def _identify(self) -> str:
        sock = self.writer.get_extra_info("socket")
        gw = self.ep.gateway
        try:
            pid, uid, _ = struct.unpack("3i", sock.getsockopt(
                socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i")))
        except (OSError, AttributeError):
            return "unix client"
        self.via_gateway = gw is not None and pid == gw.pid and uid == os.getuid()
        self.owner = uid in (os.getuid(), 0) and pid != os.getpid() and not self.via_gateway
        return f"uid {uid} pid {pid}"

    async def peer(self) -> bool:
        """The gateway's header line: who is behind this connection (False: none came)."""
        try:
            data = await asyncio.wait_for(self.reader.readuntil(b"\n"), HEADER_TIMEOUT_S)
            peer = json.loads(data)["gateway"]
        except (asyncio.TimeoutError, asyncio.IncompleteReadError, asyncio.LimitOverrunError,
                ValueError, KeyError, TypeError):
            return False
        self.who = f"{shown(peer, NAME_CHARS)} via the gateway"
        return True

    @property
    def by(self) -> str:
        return f"{self.who} ({self.name})" if self.name else self.who

    def send(self, obj: Any, sample: bool = False) -> bool:
        """Buffer one line for the client; False when it was not (a stream sample to a slow
        client is dropped; a client that cannot take even a reply is cut off)."""
        tr = self.writer.transport
        if self.closed or tr.is_closing():
            return False
        size = tr.get_write_buffer_size()
        if sample and size > STREAM_BUFFER:
            self.dropped += 1
            return False
        if size > MAX_BUFFER:
            self.ep.cut += 1
            self.close()
            return False
        self.writer.write(rpc.line(obj))
        return True

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            if self.stream is not None:
                self.stream.cancel()
            self.writer.transport.abort()

    def _allow(self) -> bool:
        """The token bucket: rate per second, a burst of one second's worth. Refusals count
        towards the cut (FLOOD) until the bucket is full again: a flood the endpoint reads
        slower than it comes (a loaded machine) still lets a request through now and then,
        and that must not forgive it."""
        now = time.monotonic()
        self.tokens = min(self.rate, self.tokens + (now - self.t_fill) * self.rate)
        self.t_fill = now
        if self.tokens >= self.rate:
            self.over = 0
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        self.over += 1
        return False

    async def serve(self) -> None:
        while not self.closed:
            try:
                data = await self.reader.readuntil(b"\n")
            except asyncio.IncompleteReadError as exc:  # the client closed
                if exc.partial.strip():
                    await self.handle(exc.partial)
                return
            except asyncio.LimitOverrunError:
                self.ep.refused += 1
                self.ep.cut += 1
                self.send(rpc.error(None, rpc.TOO_LARGE, f"request over {rpc.MAX_LINE} bytes: "
                                    f"connection closed"))
                return
            if len(data) > rpc.MAX_LINE + 1:
                self.ep.refused += 1
                self.send(rpc.error(None, rpc.TOO_LARGE, f"request over {rpc.MAX_LINE} bytes: "
                                    f"connection closed"))
                return
            if not data.strip():
                continue
            await self.handle(data)

    async def handle(self, data: bytes) -> None:
        try:
            obj = rpc.decode(data)
        except rpc.RpcError as exc:
            self.ep.refused += 1
            self.send(rpc.error(None, exc.code, exc.message))
            return
        if isinstance(obj, list):
            if not obj or len(obj) > rpc.MAX_BATCH:
                self.ep.refused += 1
                self.send(rpc.error(None, rpc.INVALID_REQUEST, f"invalid request: a batch "
                                    f"holds 1 to {rpc.MAX_BATCH} requests"))
                return
            replies = [r for r in await asyncio.gather(*(self.one(o) for o in obj)) if r]
            if replies:
                self.send(replies)
            return
        reply = await self.one(obj)
        if reply is not None:
            self.send(reply)

    async def one(self, obj: Any) -> dict | None:
        """The reply to one request object (None for a notification)."""
        rid, note = None, False
        try:
            rid, method, params, note = rpc.request(obj)
            if not self._allow():
                if self.over > FLOOD * self.rate:
                    self.ep.cut += 1
                    asyncio.get_running_loop().call_soon(self.close)
                raise rpc.RpcError(rpc.BUSY, f"too many requests: at most "
                                   f"{self.rate:g} per second (api.rate_per_s)")
            value = await self.call(method, params)
        except rpc.RpcError as exc:
            self.ep.refused += 1
            return None if note else rpc.error(exc.id if exc.id is not None else rid,
                                               exc.code, exc.message, exc.data)
        except Invalid as exc:
            self.ep.refused += not getattr(exc, "counted", False)
            code = rpc.INVALID_PARAMS if exc.fields else rpc.REFUSED
            return None if note else rpc.error(rid, code, str(exc), exc.fields or None)
        except Busy as exc:
            self.ep.refused += 1
            return None if note else rpc.error(rid, rpc.BUSY, f"busy: {exc}")
        except Exception as exc:  # noqa: BLE001 - a defect answers, it does not kill the link
            self.ep.refused += not getattr(exc, "counted", False)
            return None if note else rpc.error(rid, rpc.INTERNAL_ERROR,
                                               f"internal error: {type(exc).__name__}: {exc}")
        return None if note else rpc.result(rid, value)

    async def call(self, method: str, params: Any) -> Any:
        m = METHODS.get(method)
        if m is None:
            raise rpc.RpcError(rpc.METHOD_NOT_FOUND, f"method not found: {method[:100]!r}; "
                               f"known: {', '.join(METHODS)}")
        c = self.ep.controls
        if m.kind == "command":  # light (validated, queued): the spin window absorbs it
            return await self.command(method, params)
        if m.kind == "query":  # build, encode and send the answer in the tick's slack
            self.ep.gate()
        p = parse(method, params)
        if method == "hello":
            self.name = shown(p.client, NAME_CHARS)
            return {"server": "rigd", "pid": os.getpid(), "methods": list(METHODS)}
        if method == "status":
            st = c.status()
            ep = self.ep
            n = ep.totals()
            st["commands"]["rejected"] += n.pop("refused")
            st["endpoint"] = {**st["endpoint"], "gate_waits": ep.gate.waits, **n,
                              "gateway": ep.gateway.status() if ep.gateway else None}
            return st
        if method == "summary":
            return c.summary()
        if method == "recent":
            return c.recent(p.seconds)
        if self.stream is not None:  # subscribe: one stream per connection, the latest asked
            self.stream.cancel()
        self.stream = asyncio.get_running_loop().create_task(self.run_stream(p))
        return {"rate_hz": p.rate_hz, "fields": list(c.fields)}

    async def command(self, method: str, params: Any) -> Any:
        aloop = asyncio.get_running_loop()
        fut = aloop.create_future()

        def settle(res: Any, err: Exception | None) -> None:
            if not fut.done():
                if err is None:
                    fut.set_result(res)
                else:
                    err.counted = True  # Controls counted it
                    fut.set_exception(err)

        def reply(res: Any, err: Exception | None) -> None:  # on the loop's thread
            try:
                aloop.call_soon_threadsafe(settle, res, err)
            except RuntimeError:
                pass  # the endpoint is gone: nobody to tell

        pending = self.ep.controls.submit(method, params, self.by, reply)
        try:
            return await asyncio.wait_for(asyncio.shield(fut), APPLY_TIMEOUT_S)
        except asyncio.TimeoutError:
            if pending.cancel():
                raise rpc.RpcError(rpc.TIMEOUT, f"{method}: the loop did not take it within "
                                   f"{APPLY_TIMEOUT_S:g} s: dropped, not applied") from None
        try:  # taken: it is being applied now
            return await asyncio.wait_for(fut, APPLY_TIMEOUT_S)
        except asyncio.TimeoutError:
            raise rpc.RpcError(rpc.TIMEOUT, f"{method}: taken by the loop but no result "
                               f"within {APPLY_TIMEOUT_S:g} s") from None
        except RuntimeError as exc:
            raise rpc.RpcError(rpc.INTERNAL_ERROR, str(exc)) from None

    async def run_stream(self, p) -> None:
        """Sample and event notifications at p.rate_hz of wall time: the newest sample at each
        (decimated), every event since the last."""
        c = self.ep.controls
        tap = c.tap
        seq = tap.events[-1][0] + 1 if tap.events else 0
        last = None
        period = 1.0 / p.rate_hz
        while not self.closed:
            await asyncio.sleep(period)
            self.ep.gate()
            if p.events and tap.events and tap.events[-1][0] >= seq:
                for n, t, sev, code, msg in list(tap.events):
                    if n >= seq:
                        self.send(rpc.notification("event", {"t": t, "severity": sev,
                                                             "code": code, "message": msg}),
                                  sample=True)
                        seq = n + 1
            rec = tap.last
            if p.samples and rec is not None and rec is not last:
                last = rec
                self.send(rpc.notification("sample", c.sample(rec)), sample=True)
