"""The protocol fuzzed against a live daemon (hypothesis): random bytes, random JSON, and
JSON-RPC requests with the real method names and their real field names holding random values.
Every line gets well-formed JSON-RPC replies (or none, for a notification), the daemon keeps
ticking, and it ends cleanly with no traceback. The loop's timing under fuzz is printed here
and compared by `python -m benchmarks api` (a test does not assert wall-clock figures)."""

import json
import socket

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from rigd.api.methods import METHODS

from support.api_daemon import Daemon

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=False,
                                                                       allow_infinity=False)
    | st.text(max_size=20),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids,
                                                              max_size=4),
    max_leaves=12)
NAMES = [m for m in METHODS if m != "stop"]  # a stop would end the run under test


def _params(name: str):
    keys = list(METHODS[name].params.model_fields) + ["bogus"]
    return st.dictionaries(st.sampled_from(keys), json_values, max_size=len(keys))


requests = st.one_of(
    st.sampled_from(NAMES).flatmap(lambda m: st.fixed_dictionaries(
        {"jsonrpc": st.just("2.0"), "method": st.just(m), "params": _params(m)},
        optional={"id": st.integers(0, 10**6) | st.text(max_size=10)})),
    st.fixed_dictionaries({"jsonrpc": st.sampled_from(["2.0", "1.0", None]),
                           "method": st.text(max_size=12).filter(lambda m: m != "stop")},
                          optional={"id": json_values, "params": json_values,
                                    "extra": json_values}),
)
lines = st.one_of(
    requests.map(lambda r: json.dumps(r).encode()),
    st.lists(requests, min_size=1, max_size=4).map(lambda r: json.dumps(r).encode()),
    json_values.map(lambda v: json.dumps(v).encode()),
    st.binary(max_size=200).map(lambda b: b.replace(b"\n", b" ")),
)


class Link:
    """A connection that re-opens when the daemon cuts it (as it may, by design)."""

    def __init__(self, path) -> None:
        self.path, self.sock, self.buf, self.n = path, None, b"", 0

    def _open(self) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.settimeout(30.0)
        self.sock.connect(str(self.path))
        self.buf = b""

    def exchange(self, line: bytes) -> list:
        """Send line and a sentinel status; every reply up to the sentinel's."""
        if self.sock is None:
            self._open()
        self.n += 1
        sentinel = f"sentinel-{self.n}"
        self.sock.sendall(line + b"\n" + json.dumps(
            {"jsonrpc": "2.0", "id": sentinel, "method": "status"}).encode() + b"\n")
        out = []
        while True:
            while b"\n" not in self.buf:
                chunk = self.sock.recv(1 << 16)
                if not chunk:
                    self.sock = None
                    return out
                self.buf += chunk
            raw, self.buf = self.buf.split(b"\n", 1)
            msg = json.loads(raw)
            if isinstance(msg, dict) and msg.get("id") == sentinel:
                if msg.get("error", {}).get("code") == -32001:  # busy: ask again
                    return out
                assert msg["result"]["state"] in ("running", "stopping")
                return out
            out.append(msg)


def _well_formed(msg) -> None:
    if isinstance(msg, list):
        assert msg
        for m in msg:
            _well_formed(m)
        return
    assert isinstance(msg, dict) and msg["jsonrpc"] == "2.0", msg
    if "method" in msg and "id" not in msg:  # a stream notification
        assert msg["method"] in ("sample", "event")
        return
    assert ("result" in msg) != ("error" in msg), msg
    if "error" in msg:
        assert isinstance(msg["error"]["code"], int) and msg["error"]["message"]


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    d = Daemon(tmp_path_factory.mktemp("fuzz"), "loop.progress_s=0", "api.rate_per_s=100000",
               "loop.rate_hz=200", duration=600.0)
    try:
        yield d.wait_ready()
    finally:
        with d.client() as c:
            st_ = c.call("status")
        print(f"\nfuzz: {st_['loop']['ticks']} ticks, {st_['loop']['late_ticks']} late, lateness "
              f"{st_['loop']['lateness_us']}, commands {st_['commands']}")
        assert d.stop() == 0, d.err[-3000:]
        assert "Traceback" not in d.err and "Traceback" not in d.out, d.err[-3000:]


@settings(max_examples=400, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(line=lines)
def test_every_line_gets_a_well_formed_answer(daemon, line):
    link = _LINKS.setdefault(id(daemon), Link(daemon.socket))
    for msg in link.exchange(line):
        _well_formed(msg)


_LINKS: dict[int, Link] = {}
