"""The endpoint against hostile and careless clients, on a live daemon: the socket is the
owner's alone, TCP needs the token, a line over 64 KiB, malformed JSON, a flood, a client that
never reads and one that vanishes each get an error or are cut off, and none of them stops the
loop or puts a traceback on its stderr."""

import json
import os
import socket
import stat
import subprocess
import time

import pytest

from rigd.api.client import Client, RpcFailed
from rigd.api.config import ApiConfig
from rigd.api.paths import EndpointError
from rigd.api.protocol import MAX_LINE
from rigd.api.server import Endpoint

from support.api_daemon import RIGD, ROOT, Daemon

TOKEN = "s3cret-token-for-tests-0123456789"


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sec")
    tok = tmp / "token"
    tok.write_text(TOKEN + "\n")
    tok.chmod(0o600)
    d = Daemon(tmp, "loop.progress_s=0", "api.tcp_port=0", f"api.token_file='{tok}'",
               "api.rate_per_s=50", "api.max_clients=8", duration=120.0)
    try:
        yield d.wait_ready()
    finally:
        d.stop()
        assert d.proc.returncode == 0, d.err[-3000:]
        assert "Traceback" not in d.err, d.err[-3000:]


def _raw(d) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(20.0)
    s.connect(str(d.socket))
    return s


def _reply(s: socket.socket) -> dict | list:
    buf = b""
    while not buf.endswith(b"\n"):
        chunk = s.recv(65536)
        if not chunk:
            raise ConnectionError(f"closed after {buf!r}")
        buf += chunk
    return json.loads(buf.split(b"\n")[0])


def _closed(s: socket.socket) -> bool:
    """The daemon closed this connection (EOF or reset) within the socket's timeout."""
    try:
        while s.recv(65536):
            pass
        return True
    except (ConnectionResetError, BrokenPipeError):
        return True
    except socket.timeout:
        return False


def _alive(d) -> int:
    """The loop still ticks: status answers, with more ticks a moment later."""
    with d.client() as c:
        a = b = c.call("status")["loop"]["ticks"]
        end = time.monotonic() + 10.0  # a loaded machine may stall the loop for a while
        while b <= a and time.monotonic() < end:
            time.sleep(0.1)
            b = c.call("status")["loop"]["ticks"]
    assert b > a
    return b


def test_the_socket_is_the_owners_alone(daemon):
    st, dst = os.stat(daemon.socket), os.stat(daemon.socket.parent)
    assert stat.S_ISSOCK(st.st_mode) and stat.S_IMODE(st.st_mode) == 0o600
    assert stat.S_IMODE(dst.st_mode) == 0o700 and st.st_uid == dst.st_uid == os.getuid()


def test_a_group_opens_it_to_that_group_only(tmp_path):
    import grp

    name = grp.getgrgid(os.getgid()).gr_name
    ep = Endpoint(ApiConfig(socket=str(tmp_path / "g" / "d.sock"), group=name))
    try:
        st, dst = os.stat(ep.path), os.stat(ep.path.parent)
        assert stat.S_IMODE(st.st_mode) == 0o660 and stat.S_IMODE(dst.st_mode) == 0o750
        assert st.st_gid == dst.st_gid == os.getgid()
    finally:
        ep.close()
    assert not ep.path.exists()  # closing removes it


@pytest.mark.parametrize("mode", [0o777, 0o755, 0o701])
def test_a_directory_others_can_enter_is_refused_before_the_rig(tmp_path, mode):
    d = tmp_path / "open"
    d.mkdir()
    d.chmod(mode)
    log = tmp_path / "never.mcap"
    r = subprocess.run([*RIGD, "run", "--set", "loop.clock=wall", "--set",
                        f"api.socket='{d / 'x.sock'}'", "--log", str(log)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "others could reach the control socket" in r.stderr
    assert not log.exists() and not (d / "x.sock").exists()


def test_a_symlinked_directory_is_refused(tmp_path):
    real = tmp_path / "real"
    real.mkdir(mode=0o700)
    (tmp_path / "link").symlink_to(real)
    with pytest.raises(EndpointError, match="not a directory"):
        Endpoint(ApiConfig(socket=str(tmp_path / "link" / "d.sock")))


def test_a_token_others_can_read_is_refused(tmp_path):
    tok = tmp_path / "token"
    tok.write_text(TOKEN)
    tok.chmod(0o644)
    r = subprocess.run([*RIGD, "run", "--set", "loop.clock=wall", "--set", "api.tcp_port=0",
                        "--set", f"api.token_file='{tok}'", "--no-log"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "others can read the token" in r.stderr


def test_a_stale_socket_is_replaced_and_a_live_one_refused(tmp_path):
    path = tmp_path / "s" / "d.sock"
    path.parent.mkdir(mode=0o700)
    old = socket.socket(socket.AF_UNIX)
    old.bind(str(path))  # bound, never listening: a daemon that was killed
    first = Endpoint(ApiConfig(socket=str(path)))
    try:
        with pytest.raises(EndpointError, match="another daemon listens"):
            Endpoint(ApiConfig(socket=str(path)))
    finally:
        first.close()
        old.close()


def test_tcp_needs_the_token(daemon):
    with daemon.client() as c:
        port = c.call("status")["endpoint"]["tcp_port"]
    s = socket.create_connection(("127.0.0.1", port), timeout=20)
    s.sendall(b'{"jsonrpc":"2.0","id":1,"method":"status"}\n')
    assert _reply(s)["error"]["code"] == -32003 and _closed(s)
    s = socket.create_connection(("127.0.0.1", port), timeout=20)
    s.sendall(b'{"jsonrpc":"2.0","id":1,"method":"hello","params":{"token":"guess"}}\n')
    assert _reply(s)["error"]["message"] == "unauthorized: wrong token" and _closed(s)
    with Client(tcp=("127.0.0.1", port), token=TOKEN) as c:
        assert c.call("status")["state"] == "running"


def test_a_line_over_64_kib_is_refused_and_cut(daemon):
    s = _raw(daemon)
    s.sendall(b'{"jsonrpc":"2.0","id":1,"method":"mark","params":{"note":"'
              + b"x" * (MAX_LINE + 10) + b'"}}\n')
    r = _reply(s)
    assert r["error"]["code"] == -32002 and "65536 bytes" in r["error"]["message"]
    assert _closed(s)
    s = _raw(daemon)  # exactly 64 KiB (padded with spaces) is a request like any
    head = b'{"jsonrpc":"2.0","id":7,"method":"status"}'
    s.sendall(head + b" " * (MAX_LINE - len(head)) + b"\n")
    assert _reply(s)["id"] == 7
    _alive(daemon)


@pytest.mark.parametrize("line, code", [
    (b"{not json", -32700), (b'\xff\xfe"', -32700), (b'{"jsonrpc":"2.0","id":1,"method":'
                                                     b'"mark","params":{"note":NaN}}', -32700),
    (b"[]", -32600), (b'"status"', -32600), (b'{"jsonrpc":"1.0","id":1,"method":"status"}',
                                              -32600),
    (b'{"jsonrpc":"2.0","id":1,"method":"status","params":[1]}', -32602),
    (b'{"jsonrpc":"2.0","id":{"a":1},"method":"status"}', -32600),
    (b"[" * 5000 + b"]" * 5000, -32700),
])
def test_malformed_requests_get_an_error_and_the_link_stays(daemon, line, code):
    s = _raw(daemon)
    s.sendall(line + b"\n")
    r = _reply(s)
    assert r["error"]["code"] == code, r
    s.sendall(b'{"jsonrpc":"2.0","id":2,"method":"status"}\n')
    assert _reply(s)["id"] == 2


def test_batches_and_notifications(daemon):
    s = _raw(daemon)
    s.sendall(b'[{"jsonrpc":"2.0","id":1,"method":"status"},{"jsonrpc":"2.0","method":"mark",'
              b'"params":{"note":"a notification"}},{"jsonrpc":"2.0","id":3,"method":"nope"}]\n')
    r = _reply(s)
    assert [x["id"] for x in r] == [1, 3] and r[1]["error"]["code"] == -32601


def test_a_flood_gets_errors_then_is_cut_off(daemon):
    """Never served faster than api.rate_per_s (100/s, with a burst of a few seconds' worth);
    past it refused, then cut. (The endpoint takes requests as fast as it can: on a loaded
    machine it may take them slower than the rate, and then nothing is over it.)"""
    s = _raw(daemon)
    line = b'{"jsonrpc":"2.0","id":1,"method":"status"}\n'
    t0 = time.monotonic()
    try:
        for _ in range(2000):
            s.sendall(line)
    except (BrokenPipeError, ConnectionResetError):
        pass
    data = b""
    try:
        while True:
            chunk = s.recv(1 << 20)
            if not chunk:
                break
            data += chunk
    except (ConnectionResetError, socket.timeout):
        pass
    elapsed = time.monotonic() - t0
    codes = [json.loads(x).get("error", {}).get("code") for x in data.splitlines() if x]
    served = codes.count(None)
    assert served <= 100.0 * (elapsed + 5.0), (served, elapsed)  # the rate, and its burst
    if served < 2000:  # what was not served was refused, or the connection cut (a flood
        # that reads none of its replies is also a slow client, cut at its unsent bytes)
        assert -32001 in codes or len(codes) < 2000, (served, len(codes))
    _alive(daemon)


def test_a_client_that_never_reads_blocks_nothing(daemon):
    slow = _raw(daemon)
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    slow.sendall(b'{"jsonrpc":"2.0","id":1,"method":"subscribe","params":{"rate_hz":100}}\n')
    t0 = _alive(daemon)
    time.sleep(3.0)  # its buffers fill; the daemon drops its samples
    assert _alive(daemon) > t0
    with daemon.client() as c:
        c.call("mark", {"note": "while a client does not read"})
    slow.close()


def test_a_client_that_vanishes_mid_command_harms_nothing(daemon):
    for _ in range(20):
        s = _raw(daemon)
        try:
            s.sendall(b'{"jsonrpc":"2.0","id":1,"method":"mark","params":{"note":"gone"}}\n')
        except (BrokenPipeError, ConnectionResetError):
            pass  # over api.max_clients while the earlier ones linger: told busy and closed
        s.close()
    end = time.monotonic() + 20  # the daemon lets go of them as it finds them gone
    while time.monotonic() < end:
        try:
            _alive(daemon)
            return
        except RpcFailed as exc:
            assert exc.code == -32001  # busy: still too many
            time.sleep(0.2)
    raise AssertionError("the vanished clients were never let go")


def test_a_client_turned_away_is_told_busy_whether_its_hello_went_first_or_not(daemon):
    from rigd.api.server import OWNER_SLOTS

    with daemon.client() as c:
        tcp = ("127.0.0.1", c.call("status")["endpoint"]["tcp_port"])
    held = [_raw(daemon) for _ in range(8 + OWNER_SLOTS)]
    try:
        time.sleep(0.5)
        for _ in range(10):  # the busy line and the close race the client's hello: either way,
            for kw in ({"path": daemon.socket}, {"tcp": tcp, "token": TOKEN}):  # through the
                with pytest.raises(RpcFailed) as told:  # gateway's splice too
                    Client(**kw)
                assert told.value.code == -32001 and "max_clients" in told.value.message, kw
        r = daemon.ctl("status")  # as `rigd ctl` says it
        assert r.returncode == 1 and "try again later" in r.stderr, r.stderr
    finally:
        for s in held:
            s.close()
    time.sleep(0.5)
    _alive(daemon)


def _on_pair() -> tuple[Client, socket.socket]:
    """A Client on one end of a socket pair (no hello said), and the end that plays the
    daemon."""
    ours, theirs = socket.socketpair()
    ours.settimeout(10.0)
    c = Client.__new__(Client)
    c.sock, c._buf, c._ids, c._notes = ours, b"", iter(range(1, 9)), []
    return c, theirs


def _closed_peer(said: bytes) -> Client:
    """A Client whose daemon wrote `said` and closed before the client's first request."""
    c, theirs = _on_pair()
    theirs.sendall(said)
    theirs.close()
    return c


BUSY = b'{"jsonrpc":"2.0","id":null,"error":{"code":-32001,"message":"busy"}}\n'


def test_what_the_daemon_said_before_closing_is_raised_when_the_request_cannot_go():
    """The ordering the race above gives only sometimes, made certain on a socket pair: the
    daemon's lines were sent and the connection closed before the client's request."""
    c = _closed_peer(BUSY)
    with pytest.raises(RpcFailed) as told:
        c.call("hello", {"client": "t"})
    assert told.value.code == -32001
    note = b'{"jsonrpc":"2.0","method":"event","params":{"code":"x"}}\n'
    c = _closed_peer(note + BUSY)  # a notification on the way: kept, the error still raised
    with pytest.raises(RpcFailed):
        c.call("hello", {"client": "t"})
    assert c._notes == [json.loads(note)]
    for said in (b"",  # nothing: that it closed
                 b'{"jsonrpc":"2.0","id":7,"error":{"code":-32602,"message":"stale"}}\n',
                 b"[" * 100_000 + b"\n",  # nested past the parser's depth
                 b"not json\n"):
        with pytest.raises(ConnectionError, match="closed|not JSON"):
            _closed_peer(said).call("hello", {"client": "t"})


def test_a_reply_that_is_not_json_is_said_as_such():
    c, theirs = _on_pair()
    for said in (b"[" * 100_000 + b"\n", b"\xff\xfe garbage\n"):
        theirs.sendall(said)
        with pytest.raises(ConnectionError, match="not JSON"):
            c.call("status")
        theirs.recv(65536)  # the request
    c.close()
    theirs.close()


def test_more_clients_than_allowed_are_told(daemon):
    from rigd.api.server import OWNER_SLOTS

    held = [_raw(daemon) for _ in range(8 + OWNER_SLOTS)]  # the owner's: its reserve too
    try:
        time.sleep(0.5)
        extra = _raw(daemon)
        assert _reply(extra)["error"]["code"] == -32001 and _closed(extra)
    finally:
        for s in held:
            s.close()
    time.sleep(0.5)
    _alive(daemon)
