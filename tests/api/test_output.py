"""Output to people: a string from outside (a client's name, a note, a stop reason) reaches a
terminal through `rigd ctl watch`, the daemon's own lines, its summary and `rigd replay`
escaped (\\x1b), never as the escape sequence itself; and every command whose reader leaves
(`| head -1`: here a pipe whose read end is already closed, the same EPIPE every time) ends
quietly, exit 0, no traceback."""

import json
import os
import socket
import subprocess

import pytest

from support.api_daemon import RIGD, ROOT, Daemon

EVIL = "\x1b]0;owned\x07\x1b[2J\u202eevil"  # a title, a screen clear, a bidi override


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    d = Daemon(tmp_path_factory.mktemp("out"), "loop.progress_s=0", duration=120.0)
    try:
        yield d.wait_ready()
    finally:
        d.kill()


def _closed_stdout(argv, env=None, timeout=60) -> subprocess.CompletedProcess:
    """argv with a stdout whose reader has gone (what `| head -1` leaves once it has its line)."""
    r, w = os.pipe()
    os.close(r)
    try:
        return subprocess.run(argv, cwd=ROOT, env=env, stdout=w, stderr=subprocess.PIPE,
                              text=True, timeout=timeout)
    finally:
        os.close(w)


def _raw(d, *requests: dict) -> list[dict]:
    s = socket.socket(socket.AF_UNIX)
    s.settimeout(20)
    s.connect(str(d.socket))
    buf = b""
    for i, (method, params) in enumerate(requests):
        s.sendall(json.dumps({"jsonrpc": "2.0", "id": i, "method": method,
                              "params": params}).encode() + b"\n")
        while buf.count(b"\n") <= i:
            buf += s.recv(65536)
    s.close()
    return [json.loads(x) for x in buf.splitlines()]


@pytest.mark.parametrize("args", [("status",), ("status", "--json"), ("watch", "--count", "50")],
                         ids=["status", "json", "watch"])
def test_ctl_to_a_reader_that_left_ends_quietly(daemon, args):
    j = ["--json"] if "--json" in args else []
    r = _closed_stdout([*RIGD, "ctl", *j, *[a for a in args if a != "--json"]], daemon.env)
    assert r.returncode == 0 and "Traceback" not in r.stderr and not r.stderr.strip(), r.stderr


def test_outside_strings_reach_terminals_escaped(daemon):
    watch = subprocess.Popen([*RIGD, "ctl", "watch", "--rate", "20"], cwd=ROOT,
                             env=daemon.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    try:
        assert watch.stdout.readline()  # subscribed: the events below reach it
        replies = _raw(daemon, ("hello", {"client": EVIL}), ("mark", {"note": EVIL}))
        assert all("result" in x for x in replies), replies
        seen = []
        while not any("cmd_mark" in x for x in seen):  # bounded: the daemon stops at 120 s
            seen.append(watch.stdout.readline())
            assert seen[-1], seen
        replies = _raw(daemon, ("hello", {"client": EVIL}), ("stop", {"reason": EVIL}))
        assert all("result" in x for x in replies), replies
        out, err = watch.communicate(timeout=60)  # the daemon stops: watch ends
        out = "".join(seen) + out
    finally:
        watch.kill()
    daemon.wait(60)
    rp = subprocess.run([*RIGD, "replay", str(daemon.log)], cwd=ROOT, capture_output=True,
                        text=True, timeout=120)
    assert rp.returncode == 0, rp.stderr
    for text in (out, err, daemon.out, daemon.err, rp.stdout, rp.stderr):
        assert "\x1b" not in text and "\x07" not in text and "\u202e" not in text, text[-2000:]
    assert "\\x1b]0;owned\\x07" in out  # watch's event line, escaped
    assert "\\x1b[2J\\u202eevil" in daemon.out and "\\x1b[2J" in rp.stdout  # the summaries
    r = _closed_stdout([*RIGD, "replay", str(daemon.log)])  # `rigd replay LOG | head -1`
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
