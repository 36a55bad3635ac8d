"""What a client takes before it is authenticated has its own budget (rigd.api.server): uid
65534 (setpriv) holding idle connections to the TCP port and the page, past every limit, and
churning them, leaves the owner's status, hold and stop on the Unix socket working, the
daemon's file descriptors bounded, and its stderr without a traceback. Outcomes are asserted,
never timings."""

import os
import re
import socket
import subprocess
import time

import pytest

from rigd.api.client import Client
from rigd.logs.parts import read_log

from support.api_daemon import NOBODY, Daemon, fds, hostile
from support.procs import reaped

TOKEN = "s3cret-token-for-budgets-0123456789"
BUDGETS = ("api.max_clients=4", "api.max_pending=4", "api.web_max_connections=8")


def _daemon(tmp_path, *sets: str) -> Daemon:
    tok = tmp_path / "token"
    tok.write_text(TOKEN + "\n")
    tok.chmod(0o600)
    return Daemon(tmp_path, "loop.progress_s=0", "api.tcp_port=0", f"api.token_file='{tok}'",
                  "api.web_port=0", *BUDGETS, *sets, duration=120.0).wait_ready()


def _ports(d: Daemon) -> tuple[int, int]:
    with d.client() as c:
        st = c.call("status")
    return st["endpoint"]["tcp_port"], int(re.search(r":(\d+)/", st["page"]).group(1))


def _held(p: subprocess.Popen) -> str:
    line = p.stdout.readline()  # bounded: its connects time out after 1 s each
    assert line.startswith("held "), (line, p.stderr.read() if p.poll() is not None else "")
    return line


def _release(p: subprocess.Popen) -> None:
    p.stdin.close()
    p.wait(timeout=30)


def _ended_clean(d: Daemon) -> None:
    assert d.wait(60) == 0, d.err[-3000:]
    assert "Traceback" not in d.err, d.err[-3000:]
    assert len(d.err) < 4000, d.err[-3000:]  # no flood: each kind of error said once


def test_nobody_holding_tcp_and_page_connections_leaves_the_owner_in_control(tmp_path):
    with _daemon(tmp_path) as d:
        tcp, web = _ports(d)
        nobody = hostile(tcp, web, 40, churn_ms=1500)  # 40 idle to each: 10x every budget
        try:
            _held(nobody)
            with d.client() as c:  # the owner, on the Unix socket, while they are held
                end = time.monotonic() + 30  # the gateway reports its counts 5 times a second
                while True:
                    ep = c.call("status")["endpoint"]
                    assert ep["pending"] <= 4, ep
                    if ep["turned_away"] > 0 or time.monotonic() > end:
                        break
                    time.sleep(0.2)
                assert ep["turned_away"] > 0, ep
                assert c.call("hold", {"reason": "owner"})["mode"] == "hold"
                c.call("resume")
                c.call("mark", {"note": "owner still in"})
            assert fds(d.proc.pid) < 200  # 80 held, each budget full: bounded
            r = d.ctl("stop", "--reason", "owner's stop")
            assert r.returncode == 0, r.stderr
            _ended_clean(d)
        finally:
            _release(nobody)


def test_a_tcp_client_that_trickles_blank_lines_is_cut_at_the_hello_deadline(tmp_path):
    with _daemon(tmp_path) as d:
        tcp, _ = _ports(d)
        s = socket.create_connection(("127.0.0.1", tcp), timeout=0.5)
        got, closed = b"", False
        for _ in range(60):  # 30 s of a blank line each 0.5 s: the deadline is 5 s from connect
            try:
                s.sendall(b"\n")
                chunk = s.recv(4096)
            except socket.timeout:
                continue
            except (BrokenPipeError, ConnectionResetError):
                closed = True
                break
            got += chunk
            if not chunk:
                closed = True
                break
        assert closed and b"no hello" in got, got  # cut while it still trickled
        d.stop()
        _ended_clean(d)


def test_out_of_file_descriptors_is_said_once_and_the_owner_stops_it(tmp_path):
    with _daemon(tmp_path) as d:
        tcp, web = _ports(d)
        with d.client() as c:  # the gateway holds the strangers' connections, not the daemon
            gw = c.call("status")["endpoint"]["gateway"]["pid"]
        n = fds(gw) + 6  # a few to spare: the budgets do not fit
        subprocess.run(["prlimit", f"--pid={gw}", f"--nofile={n}:{n}"], check=True,
                       timeout=30)
        nobody = hostile(tcp, web, 30, churn_ms=2000)
        try:
            _held(nobody)
            end = time.monotonic() + 30  # a loaded machine: the gateway may be slow to take them
            while fds(gw) < n and time.monotonic() < end:
                time.sleep(0.1)
            time.sleep(2.0)  # at the limit: asyncio retries a failed accept each second
        finally:
            _release(nobody)
        end = time.monotonic() + 60  # the daemon lets go of what it held (hello, idle bound)
        while True:
            try:
                with Client(d.socket, timeout_s=10) as c:
                    c.call("stop", {"reason": "after the flood"})
                break
            except (OSError, ConnectionError):
                assert time.monotonic() < end, "the owner never got in again"
                time.sleep(0.5)
        _ended_clean(d)
        said = [ln for ln in d.err.splitlines() if "accept" in ln]
        assert 1 <= len(said) <= 3, d.err[-3000:]  # once per listening socket at most


UNIX = r"""
import socket, sys
s = socket.socket(socket.AF_UNIX)
try:
    s.connect(sys.argv[1])
except OSError as exc:
    print("refused", exc.errno, flush=True)
else:
    print("connected", flush=True)
"""


@pytest.mark.skipif(os.getuid() != 0, reason="setpriv to uid 65534 needs root")
def test_a_second_local_user_cannot_reach_the_owners_socket(tmp_path):
    with _daemon(tmp_path) as d:
        tcp, web = _ports(d)
        nobody = hostile(tcp, web, 20, churn_ms=1000)
        try:
            _held(nobody)
            r = subprocess.run([*NOBODY, "/usr/bin/python3", "-I", "-c", UNIX, str(d.socket)],
                               capture_output=True, text=True, timeout=30)
            assert r.stdout.startswith("refused 13"), (r.stdout, r.stderr)  # EACCES
            with d.client() as c:
                assert c.call("hold", {"reason": "owner"})["mode"] == "hold"
                assert c.call("status")["mode"] == "hold"
            assert d.ctl("stop", "--reason", "owner's stop").returncode == 0
            _ended_clean(d)
        finally:
            _release(nobody)


FLOOD = r"""
import socket, sys, time
tcp, web, ms = (int(a) for a in sys.argv[1:4])
stop = b'{"jsonrpc":"2.0","id":1,"method":"stop","params":{"reason":"nobody"}}\n'
http = (b'POST /rpc HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n'
        b'Content-Length: 30\r\n\r\n{"method":"stop","params":{}}\n')
end, n, answers = time.monotonic() + ms / 1000.0, 0, set()
while time.monotonic() < end:  # each a new connection: a stop without the token, then gone
    for port, req in ((tcp, stop), (web, http)):
        s = socket.socket()
        s.settimeout(1.0)
        try:
            s.connect(("127.0.0.1", port))
            s.sendall(req)
            answers.add(s.recv(200)[:12])
        except OSError:
            pass
        s.close()
        n += 1
print(f"sent {n}", sorted(answers), flush=True)
"""


@pytest.mark.skipif(os.getuid() != 0, reason="setpriv to uid 65534 needs root")
def test_a_second_users_flood_of_stops_without_the_token_stops_nothing(tmp_path):
    """uid 65534 sends stop over new TCP and page connections as fast as it can, never with
    the token: none is applied, and the owner's status, hold and stop work throughout."""
    with _daemon(tmp_path) as d:
        tcp, web = _ports(d)
        nobody = subprocess.Popen([*NOBODY, "/usr/bin/python3", "-I", "-c", FLOOD, str(tcp),
                                   str(web), "6000"], stdout=subprocess.PIPE, text=True)
        with reaped(nobody):
            for _ in range(3):
                with d.client() as c:
                    assert c.call("status")["state"] == "running"
                    assert c.call("hold", {"reason": "owner"})["mode"] == "hold"
                    c.call("resume")
                time.sleep(1.0)
            out = nobody.communicate(timeout=60)[0]
        assert out.startswith("sent "), out
        assert "HTTP/1.1 401" in out or "HTTP/1.1 503" in out, out  # the page refused them
        with d.client() as c:
            st = c.call("status")
        assert st["state"] == "running" and st["commands"]["rejected"] > 0, st["commands"]
        assert d.ctl("stop", "--reason", "owner's stop").returncode == 0
        _ended_clean(d)
    stops = [e for e in read_log(d.log).events if e[2] == "cmd_stop"]
    assert len(stops) == 1 and "owner's stop" in stops[0][3], stops
