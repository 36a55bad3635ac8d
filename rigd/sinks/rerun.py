"""The Rerun viewer sink: a decimated live stream, sent as columns off the control tick.

Measured with rerun-sdk 0.41 here: rr.log of one Scalars ~45 us, send_columns batched per 100
ticks ~8 us/tick; so the control thread only keeps every `every`-th record (viewer rate,
default 50 Hz; MCAP keeps the full rate) and the worker sends ~0.1 s batches as columns.
A spawned viewer or served proxy starts before the first tick; connect_grpc, sending and
flushing run on the worker, never on the control path; and a missing viewer is probed first (an HTTP/2 handshake, see probe): connect_grpc to nobody
blocks ~5 s and then drops the data, so rigd warns, drops the viewer stream (counted) and
probes again every few seconds instead.
Serving: serve_grpc listens on all interfaces and has no host parameter, so `serve` starts the
bundled `rerun` binary itself (not the console-script wrapper, which would not pass signals)
bound to `rerun.bind` (127.0.0.1 by default) and streams into it; viewers connect to
rerun+http://HOST:PORT/proxy. `spawn` starts the bundled viewer the same way (rr.spawn looks
for `rerun` on PATH and connects before the viewer listens), then connects like `connect`.
"""

from __future__ import annotations

import os
import socket
import subprocess
import time
from typing import Any
from urllib.parse import urlparse

from .base import QueueSink
from .rerun_mode import DEFAULT_PORT, Mode, local_url

PROBE_EVERY_S = 3.0
LOOPBACK = ("127.0.0.1", "::1", "localhost")
# entity path -> record field (per tank fields get the tank number appended)
PER_TANK = {"tank{i}/level": "y{i}", "tank{i}/reference": "yr{i}", "pumps/u{i}": "u{i}",
            "pumps/u_raw{i}": "u_raw{i}", "observer/dhat{i}": "dhat{i}"}
SCALARS = {"gains/beta": "beta", "gains/kappa": "kappa", "timing/lateness_us": "lateness_us",
           "timing/compute_us": "compute_us"}


def series(n_tanks: int) -> dict[str, str]:
    """Entity path -> record field name, for n tanks."""
    out = {p.format(i=i): f.format(i=i) for i in range(1, n_tanks + 1) for p, f in PER_TANK.items()}
    return {**out, **SCALARS}


def blueprint(n_tanks: int):
    """One panel per tank (level vs reference), pumps, observer, gains and timing."""
    import rerun.blueprint as rrb

    tanks = [rrb.TimeSeriesView(origin=f"/tank{i}", name=f"Tank {i}: level vs reference [cm]")
             for i in range(1, n_tanks + 1)]
    return rrb.Blueprint(rrb.Vertical(
        rrb.Horizontal(*tanks),
        rrb.Horizontal(rrb.TimeSeriesView(origin="/pumps", name="Pumps [V]"),
                       rrb.TimeSeriesView(origin="/observer", name="Observer dhat [cm]")),
        rrb.Horizontal(rrb.TimeSeriesView(origin="/gains", name="Adaptive gains"),
                       rrb.TimeSeriesView(origin="/timing", name="Loop timing [us]"))),
        collapse_panels=True)


def send_columns(rec, names: tuple[str, ...], cols: dict[str, Any], n_tanks: int) -> None:
    """Send columns (field name -> 1-D array, all the same length) on timelines rig_time and
    tick. Shared by the live sink and `rigd replay --rerun`."""
    import numpy as np
    import rerun as rr

    t = np.asarray(cols["t"], dtype=np.float64)
    idx = [rr.TimeColumn("rig_time", duration=t),
           rr.TimeColumn("tick", sequence=np.asarray(cols["seq"], dtype=np.int64))]
    for path, f in series(n_tanks).items():
        if f in names:
            rec.send_columns(path, indexes=idx, columns=rr.Scalars.columns(
                scalars=np.asarray(cols[f], dtype=np.float64)))


def new_stream(n_tanks: int, app: str = "rigd"):
    """A fresh RecordingStream (its own recording id) and the blueprint for n tanks."""
    import uuid

    import rerun as rr

    return rr.RecordingStream(app, recording_id=uuid.uuid4()), blueprint(n_tanks)


# the HTTP/2 client preface and an empty SETTINGS frame (length 0, type 4, flags 0, stream 0)
H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def probe(url: str, timeout_s: float = 0.5) -> bool:
    """Does a gRPC (HTTP/2) server answer at the URL's host:port? Sends the HTTP/2 preface and
    waits for the server's SETTINGS frame: a port held by anything else (which would leave a
    gRPC stream, and rerun's exit hook, waiting forever) does not count."""
    u = urlparse(url.replace("rerun+", "", 1).replace("rerun://", "http://", 1))
    try:
        with socket.create_connection((u.hostname or "127.0.0.1", u.port or DEFAULT_PORT),
                                      timeout_s) as s:
            s.sendall(H2_PREFACE)
            head = b""
            while len(head) < 9:
                part = s.recv(9 - len(head))
                if not part:
                    return False
                head += part
            return head[3] == 0x04  # frame type SETTINGS
    except OSError:
        return False


def rerun_binary() -> str:
    """The bundled viewer/server binary (the `rerun` console script only wraps it)."""
    import rerun_cli

    return os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")


def _start(args: list[str], url: str, what: str, wait_s: float) -> subprocess.Popen:
    """Start the bundled binary with args in its own session (a Ctrl-C for the daemon must not
    kill it mid-stream) and wait until url's port answers; RuntimeError if it exits first."""
    proc = subprocess.Popen([rerun_binary(), *args], stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and proc.poll() is None and not probe(url, 0.2):
        time.sleep(0.05)
    if proc.poll() is not None:
        raise RuntimeError(f"the {what} exited with code {proc.returncode} ({url})")
    return proc


def start_server(bind: str, port: int, wait_s: float = 10.0) -> tuple[subprocess.Popen, str]:
    """The bundled binary as a gRPC proxy on bind:port (serve_grpc has no host parameter and
    listens on all interfaces); returns it and the URL to stream into and view from."""
    host = "127.0.0.1" if bind in ("0.0.0.0", "::") else bind
    url = f"rerun+http://{host}:{port}/proxy"
    if probe(url, 0.2):
        raise RuntimeError(f"port {port} is in use by another program ({url})")
    proc = _start(["--serve-grpc", "--bind", bind, "--port", str(port)], url,
                  "rerun server (port in use?)", wait_s)
    return proc, url


def spawn_viewer(port: int = DEFAULT_PORT, wait_s: float = 10.0) -> str:
    """A local viewer listening on 127.0.0.1:port (an already running one is reused); returns
    its URL. The viewer outlives the run, so the user keeps the plots."""
    url = local_url(port)
    if not probe(url, 0.2):
        proc = _start(["--port", str(port)], url, "rerun viewer", wait_s)
        time.sleep(1.0)  # without a display it binds its port first, then exits
        if proc.poll() is not None:
            raise RuntimeError(f"the rerun viewer exited with code {proc.returncode} (no "
                               f"display?); `--rerun save:PATH.rrd` records for later")
    return url


def decimation(cfg: Any) -> int:
    """Every how many ticks the viewer gets one: loop rate / [rerun] rate_hz, at least 1."""
    return max(1, int(round(cfg.loop.rate_hz / cfg.rerun.rate_hz)))


class RerunSink(QueueSink):
    name = "rerun"

    def __init__(self, mode: Mode, n_tanks: int, virtual: bool, every: int,
                 bind: str = "127.0.0.1") -> None:
        super().__init__(n_tanks, virtual)
        self.mode, self.n, self.every, self.bind = mode, n_tanks, every, bind
        self.rec = None
        self._bp = None
        self._url: str | None = None
        self._live = False  # connect/serve: a viewer endpoint answered
        self._next_probe = 0.0
        self._server: subprocess.Popen | None = None
        self.missed = 0  # decimated records not sent because no viewer was there

    def start(self, report) -> None:
        """Before the first tick: imports (on the worker they would hold the GIL for ~0.3 s)
        and the viewer or server process (its start-up would compete with ticks)."""
        import numpy  # noqa: F401
        import rerun  # noqa: F401

        self._report = report
        m = self.mode
        if m.kind == "serve":
            try:
                self._serve(int(m.arg))
            except (OSError, RuntimeError) as exc:
                self._fail(exc)  # reported; the run goes on without a viewer stream
        elif m.kind == "spawn":
            try:
                self._url = spawn_viewer()
            except RuntimeError as exc:
                self.say("warning", "rerun_no_viewer", str(exc))
        elif m.kind == "connect":
            self._url = m.arg
        super().start(report)

    def submit(self, record: tuple) -> None:
        if record[0] % self.every:  # decimate to the viewer rate (seq is field 0)
            return
        QueueSink.submit(self, record)

    # ---- worker thread -------------------------------------------------------------------
    def open_worker(self) -> None:
        m = self.mode
        if self.failed is not None:
            return
        self.rec, self._bp = new_stream(self.n)
        if m.kind == "save":
            self.rec.save(m.arg, default_blueprint=self._bp)
            self._live = True
            return
        if self._url is None:  # spawn failed (reported): keep probing its port
            self._url = local_url()
            self._next_probe = time.monotonic() + PROBE_EVERY_S
            return
        self._try_connect(first=True)

    def _serve(self, port: int) -> None:
        if self.bind not in LOOPBACK:
            self.say("warning", "rerun_serve_exposed", f"rerun server listens on {self.bind}:"
                     f"{port}: the live stream is reachable from the network (rerun.bind)")
        self._server, self._url = start_server(self.bind, port)
        self.say("info", "rerun_serving", f"viewers connect with: rerun {self._url}")

    def _try_connect(self, first: bool = False) -> None:
        self._next_probe = time.monotonic() + PROBE_EVERY_S
        if probe(self._url):
            self.rec.connect_grpc(self._url, default_blueprint=self._bp)
            self._live = True
            if not first:
                self.say("info", "rerun_connected", f"viewer at {self._url} connected")
        elif first:
            self.say("warning", "rerun_no_viewer", f"no Rerun viewer at {self._url}: the live "
                     f"stream is dropped until one answers (probed every {PROBE_EVERY_S:g} s); "
                     f"MCAP logging is unaffected")

    def write_samples(self, batch: list[tuple]) -> None:
        if not self._live:
            if time.monotonic() >= self._next_probe:
                self._try_connect()
            if not self._live:
                self.missed += len(batch)
                return
        cols = dict(zip(self.fields, zip(*batch)))
        send_columns(self.rec, self.fields, cols, self.n)

    def close(self, timeout_s: float = 30.0, abort=None) -> bool:
        """QueueSink.close; a worker abandoned (stuck in a send) leaves no exit hook behind
        that would wait for its stream, nor a server process."""
        if super().close(timeout_s, abort):
            return True
        self._let_go()
        return False

    def _let_go(self) -> None:
        """rerun's exit hook would wait for a stuck stream forever: the run must end."""
        import atexit

        import rerun as rr

        atexit.unregister(rr.rerun_shutdown)
        if self._server is not None:
            self._server.kill()

    def close_worker(self) -> None:
        # a viewer stream may be stuck on a dead peer: 2 s at most; a file is written whole
        # (its footer last) within the close's own bound, however loaded the machine
        left = self._deadline - time.monotonic() - 0.5
        flush_s = max(0.1, left if self.mode.kind == "save" else min(2.0, left))
        if self.rec is not None:
            try:
                if self._live:
                    self.rec.flush(timeout_sec=flush_s)
                self.rec.disconnect()
            except Exception as exc:  # noqa: BLE001 - a stuck viewer stream
                self._let_go()
                self.say("warning", "rerun_stuck", f"viewer stream did not flush within "
                         f"{flush_s:.1f} s ({type(exc).__name__}); its unsent data is dropped")
        if self._server is not None:
            self._server.terminate()  # the binary itself, not a wrapper
            try:
                self._server.wait(1.0)
            except subprocess.TimeoutExpired:
                self._server.kill()
                self._server.wait(1.0)
        if self.missed:
            self.say("warning", "rerun_missed",
                     f"{self.missed} viewer samples not sent: no viewer was connected")
