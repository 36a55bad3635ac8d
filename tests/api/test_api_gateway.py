"""The API gateway process (rigd.api.gateway): it holds the TCP port and the page, below the
tick's priority; the daemon sees only what passed hello with the token; the gateway dying is an
event in the log and the owner's socket serves on; the daemon killed takes the gateway with it;
no other process can pose as the gateway. Outcomes are asserted, never timings."""

import json
import os
import re
import signal
import socket
import time

from rigd.api.client import Client
from rigd.logs.parts import read_log

from support.api_daemon import Daemon, command_events, fds

TOKEN = "s3cret-token-for-the-gateway-0123456789"


def _daemon(tmp_path, duration: float = 120.0) -> Daemon:
    tok = tmp_path / "token"
    tok.write_text(TOKEN + "\n")
    tok.chmod(0o600)
    return Daemon(tmp_path, "loop.progress_s=0", "api.tcp_port=0", f"api.token_file='{tok}'",
                  "api.web_port=0", duration=duration).wait_ready()


def _status(d: Daemon) -> dict:
    with d.client() as c:
        return c.call("status")


def _up(d: Daemon) -> dict:
    """status once the gateway has said it serves (it is spawned, not waited for)."""
    end = time.monotonic() + 60
    while not (st := _status(d))["endpoint"]["gateway"]["alive"]:
        assert time.monotonic() < end, st["endpoint"]
        time.sleep(0.2)
    return st


def _gone(pid: int, timeout_s: float = 30.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            with open(f"/proc/{pid}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] == "Z":
                    return True  # a zombie: it has ended
        except FileNotFoundError:
            return True
        time.sleep(0.1)
    return False


def _sched(pid: int) -> tuple[int, int]:
    """(policy, nice) of a process, from /proc/pid/stat."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return int(fields[38]), int(fields[16])  # policy (field 41), nice (field 19)


def test_strangers_connections_are_the_gateways_and_it_runs_below_the_daemon(tmp_path):
    with _daemon(tmp_path) as d:
        st = _up(d)
        ep = st["endpoint"]
        gw = ep["gateway"]["pid"]
        assert gw != d.proc.pid
        policy, nice = _sched(gw)
        assert policy == 0 and nice > _sched(d.proc.pid)[1], (policy, nice)  # SCHED_OTHER
        web = int(re.search(r":(\d+)/", st["page"]).group(1))
        before = fds(d.proc.pid)
        held = [socket.create_connection(("127.0.0.1", p), timeout=10)
                for p in (ep["tcp_port"], web) for _ in range(4)]
        try:
            end = time.monotonic() + 30
            while _status(d)["endpoint"]["pending"] < 4 and time.monotonic() < end:
                time.sleep(0.2)
            assert _status(d)["endpoint"]["pending"] == 4  # counted by the gateway
            assert fds(d.proc.pid) <= before + 1  # none of them in the daemon (+ the status)
        finally:
            for s in held:
                s.close()
        with Client(tcp=("127.0.0.1", ep["tcp_port"]), token=TOKEN) as c:
            c.call("mark", {"note": "through the gateway"})
        assert d.ctl("stop").returncode == 0
        assert d.wait(60) == 0, d.err[-3000:]
        assert "Traceback" not in d.err, d.err[-3000:]
        marks = command_events(d.log, "mark")
        via = r"by tcp 127\.0\.0\.1:\d+ via the gateway"
        assert any(re.search(via, e[3]) for e in marks), marks
        assert _gone(gw)


def test_the_gateway_killed_is_an_event_and_the_owner_keeps_control(tmp_path):
    with _daemon(tmp_path) as d:
        st = _up(d)
        gw, tcp = st["endpoint"]["gateway"]["pid"], st["endpoint"]["tcp_port"]
        os.kill(gw, signal.SIGSTOP)  # stopped: the owner's socket does not notice
        try:
            with d.client() as c:
                assert c.call("mark", {"note": "gateway stopped"})["note"] == "gateway stopped"
        finally:
            os.kill(gw, signal.SIGCONT)
        os.kill(gw, signal.SIGKILL)
        end = time.monotonic() + 30
        while _status(d)["endpoint"]["gateway"]["alive"] and time.monotonic() < end:
            time.sleep(0.2)
        with d.client() as c:  # the owner's Unix socket, with the gateway gone
            assert c.call("hold", {"reason": "gateway gone"})["mode"] == "hold"
            c.call("mark", {"note": "still in control"})
        try:
            socket.create_connection(("127.0.0.1", tcp), timeout=5).close()
            reached = True
        except OSError:
            reached = False
        assert not reached  # nobody listens there now: refused, not a hang
        assert d.ctl("stop").returncode == 0
        assert d.wait(60) == 0, d.err[-3000:]
        assert "Traceback" not in d.err, d.err[-3000:]
        assert f"the API gateway (pid {gw}) ended (signal 9)" in d.err
    died = [e for e in read_log(d.log).events if e[2] == "api_gateway_died"]
    assert len(died) == 1 and died[0][1] == "error" and "control socket serves on" in died[0][3]


def test_the_daemon_killed_takes_the_gateway_with_it(tmp_path):
    d = _daemon(tmp_path)
    gw = _up(d)["endpoint"]["gateway"]["pid"]
    d.kill()  # SIGKILL to the daemon's group (the gateway has a group of its own)
    assert _gone(gw)


def test_no_other_process_can_pose_as_the_gateway(tmp_path):
    with _daemon(tmp_path) as d:
        s = socket.socket(socket.AF_UNIX)
        s.settimeout(20)
        s.connect(str(d.socket))
        s.sendall(json.dumps({"gateway": "tcp 10.0.0.1:1"}).encode() + b"\n")
        reply = json.loads(s.makefile().readline())
        s.close()
        assert reply["error"]["code"] == -32600, reply  # a malformed request, nothing more
        d.stop()
        assert d.proc.returncode == 0, d.err[-3000:]


def _line(r) -> dict:
    line = r.readline()
    assert line.endswith(b"\n"), line
    return json.loads(line)


def _closed(r) -> bool:
    try:
        return r.readline() == b""
    except (ConnectionResetError, BrokenPipeError):
        return True


def test_before_hello_the_gateway_answers_as_the_daemon_did(tmp_path):
    """Malformed and invalid lines get their JSON-RPC error and the link stays; a batch, another
    method, a wrong token or a line over 64 KiB ends it; then a right hello goes through."""
    with _daemon(tmp_path) as d:
        tcp = _up(d)["endpoint"]["tcp_port"]
        s = socket.create_connection(("127.0.0.1", tcp), timeout=20)
        r = s.makefile("rb")
        for line, code in ((b"{nope\n", -32700), (b"[]\n", -32600),
                           (b'{"jsonrpc":"2.0","id":1,"method":"hello","params":{"token":5}}\n',
                            -32602)):
            s.sendall(line)
            assert _line(r)["error"]["code"] == code, line
        s.sendall(b'{"jsonrpc":"2.0","id":2,"method":"hello","params":{"token":"%s",'
                  b'"client":"x\\u001b[2Jy"}}\n{"jsonrpc":"2.0","id":3,"method":"status"}\n'
                  % TOKEN.encode())
        assert _line(r)["result"]["server"] == "rigd"  # pipelined: the status after it too
        assert _line(r)["result"]["endpoint"]["clients"] >= 1
        s.close()
        for line, code in ((b'[{"jsonrpc":"2.0","id":1,"method":"hello","params":{}}]\n', -32003),
                           (b'{"jsonrpc":"2.0","id":1,"method":"stop"}\n', -32003),
                           (b'{"jsonrpc":"2.0","id":1,"method":"hello","params":{"token":"no"}}\n',
                            -32003),
                           (b"x" * (70 * 1024) + b"\n", -32002)):
            s = socket.create_connection(("127.0.0.1", tcp), timeout=20)
            r = s.makefile("rb")
            s.sendall(line)
            assert _line(r)["error"]["code"] == code, line[:80]
            assert _closed(r), line[:80]
            s.close()
        with d.client() as c:
            assert c.call("status")["mode"] == "auto"  # nothing reached the loop
        d.stop()
        assert d.proc.returncode == 0 and "Traceback" not in d.err, d.err[-3000:]
        assert "\x1b" not in d.err
    assert not command_events(d.log, "stop")
