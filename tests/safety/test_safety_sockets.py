"""Every listening socket rigd opens (emulators, the Rerun serve mode) binds to loopback.

The sockets are read from the kernel (/proc/net/{tcp,tcp6,udp,udp6}) and matched to the
process tree by inode, so whatever opens them (pymodbus, the rerun binary) is covered.
"""

import ipaddress
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rigd.drivers.emulators.process import free_port

ROOT = Path(__file__).resolve().parents[2]


def _tree(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        kids = []
        for task in Path(f"/proc/{p}/task").glob("*"):  # a child belongs to the thread
            try:                                         # that spawned it
                kids += (task / "children").read_text().split()
            except OSError:
                pass
        todo += [int(k) for k in kids]
    return out


def _inodes(pids: list[int]) -> set[str]:
    out = set()
    for p in pids:
        try:
            for fd in os.listdir(f"/proc/{p}/fd"):
                try:
                    link = os.readlink(f"/proc/{p}/fd/{fd}")
                except OSError:
                    continue
                if link.startswith("socket:["):
                    out.add(link[8:-1])
        except OSError:
            pass
    return out


def _addr(hexaddr: str) -> str:
    ip, port = hexaddr.split(":")
    raw = bytes.fromhex(ip)
    if len(raw) == 4:
        a = ipaddress.IPv4Address(raw[::-1])
    else:  # /proc prints IPv6 as four little-endian 32-bit words
        a = ipaddress.IPv6Address(b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4)))
        if a.ipv4_mapped:
            a = a.ipv4_mapped
    return f"{a}:{int(port, 16)}"


def listening(pid: int) -> list[str]:
    """host:port of every TCP listener and bound UDP socket of pid and its children."""
    inodes = _inodes(_tree(pid))
    found = []
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        try:
            lines = Path(f"/proc/net/{proto}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            local, state, inode = f[1], f[3], f[9]
            if inode in inodes and (state == "0A" or proto.startswith("udp")):
                found.append(f"{proto} {_addr(local)}")
    return found


def _loopback(entry: str) -> bool:
    host = entry.split(" ", 1)[1].rsplit(":", 1)[0]
    return ipaddress.ip_address(host).is_loopback


def _watch(argv, want_listener: bool, settle_s: float = 2.0, timeout_s: float = 30.0):
    """Start argv, collect its sockets until it listens (or settle_s passes), stop it."""
    p = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    seen: set[str] = set()
    try:
        t_end = time.monotonic() + timeout_s
        t_settle = None
        while time.monotonic() < t_end and p.poll() is None:
            seen |= set(listening(p.pid))
            if want_listener and any(e.startswith("tcp") for e in seen):
                if t_settle is None:
                    t_settle = time.monotonic() + settle_s  # let late sockets show up too
            elif not want_listener and t_settle is None:
                t_settle = time.monotonic() + settle_s
            if t_settle is not None and time.monotonic() > t_settle:
                break
            time.sleep(0.1)
        alive = p.poll() is None
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        err = p.stderr.read()
    assert alive, f"{argv} exited early: {err[-800:]}"
    return seen


RIGD = [sys.executable, "-m", "rigd"]


def test_modbus_tcp_emulator_listens_on_loopback_only():
    port = free_port()
    seen = _watch([*RIGD, "emulate", "--config", "config/hil-modbus-tcp.toml",
                   "--set", f"driver.port={port}"], want_listener=True)
    assert any(e.endswith(f":{port}") for e in seen), seen
    assert all(_loopback(e) for e in seen), seen


@pytest.mark.parametrize("config", ["config/hil-serial.toml", "config/hil-modbus-rtu.toml"])
def test_pty_emulators_open_no_network_listener(config):
    seen = _watch([*RIGD, "emulate", "--config", config], want_listener=False)
    assert all(_loopback(e) for e in seen), seen


def test_rerun_serve_mode_listens_on_loopback_only(tmp_path):
    port = free_port()
    seen = _watch([*RIGD, "run", "--rerun", f"serve:{port}", "--set", "loop.clock=wall",
                   "--duration", "60", "--log", str(tmp_path / "r.mcap")], want_listener=True)
    assert any(e.endswith(f":{port}") for e in seen), seen
    assert all(_loopback(e) for e in seen), seen


def test_a_wider_bind_is_an_explicit_choice_and_is_seen(tmp_path):
    """rerun.bind = 0.0.0.0 is the config saying otherwise: the listener is on all interfaces
    (which this detector must see, or the tests above prove nothing)."""
    port = free_port()
    seen = _watch([*RIGD, "run", "--rerun", f"serve:{port}", "--set", "loop.clock=wall",
                   "--set", 'rerun.bind="0.0.0.0"', "--duration", "60",
                   "--log", str(tmp_path / "r.mcap")], want_listener=True)
    assert f"tcp 0.0.0.0:{port}" in seen, seen


def test_control_endpoint_and_operator_page_listen_on_loopback_only(tmp_path):
    """[api] tcp_port and web_port: loopback, and no setting widens them (rigd.api.server)."""
    tok = tmp_path / "token"
    tok.write_text("a-token-of-enough-length-0123")
    tok.chmod(0o600)
    seen = _watch([*RIGD, "run", "--set", "loop.clock=wall", "--duration", "60",
                   "--log", str(tmp_path / "r.mcap"), "--set", "api.tcp_port=0",
                   "--set", f"api.token_file='{tok}'", "--set", "api.web_port=0"],
                  want_listener=True)
    assert len([e for e in seen if e.startswith("tcp")]) >= 2, seen
    assert all(_loopback(e) for e in seen), seen


def test_rigd_ctl_serve_listens_on_loopback_only(tmp_path):
    from support.api_daemon import Daemon

    with Daemon(tmp_path, "loop.progress_s=0") as d:
        d.wait_ready()
        seen = _watch([*RIGD, "ctl", "--socket", str(d.socket), "serve", "--port", "0"],
                      want_listener=True)
        d.stop()
    assert any(e.startswith("tcp") for e in seen), seen
    assert all(_loopback(e) for e in seen), seen
