"""The Rerun sink: a saved .rrd that `rerun rrd verify` accepts and that holds the series; a
missing viewer neither stalls nor crashes a run; serving stays on loopback."""

import os
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from rigd.drivers.emulators.process import free_port
from rigd.config import load
from rigd.logs.replay import to_rerun
from rigd.run import execute
from rigd.logs.parts import read_log
from rigd.sinks.rerun import probe, rerun_binary, series, start_server
from rigd.sinks.rerun_mode import parse

ENV = {**os.environ, "RERUN_ANALYTICS": "off"}


def rrd_series(path: Path) -> dict[str, np.ndarray]:
    """Entity path -> the logged scalar values, read back with rerun's own RRD reader."""
    import rerun as rr

    out: dict[str, list] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        col = [n for n in batch.schema.names if n.endswith("Scalars:scalars")]
        if col:
            vals = batch.column(col[0]).to_pylist()
            out.setdefault(chunk.entity_path, []).extend(v[0] for v in vals)
    return {k: np.array(v) for k, v in out.items()}


def verify(path: Path) -> None:
    p = subprocess.run([rerun_binary(), "rrd", "verify", str(path)], capture_output=True,
                       text=True, env=ENV)
    assert p.returncode == 0, p.stdout + p.stderr


def test_save_writes_a_verified_rrd_with_levels_references_and_pumps(tmp_path):
    rrd, log = tmp_path / "run.rrd", tmp_path / "run.mcap"
    cfg = load(None, ["rig.duration_s=20", f"log.path='{log}'", f"rerun.mode='save:{rrd}'"])
    _, res = execute(cfg, progress=False, handle_signals=False)
    assert res.exit_code == 0
    verify(rrd)
    got = rrd_series(rrd)
    s = read_log(log).samples[::2]  # 100 Hz loop, 50 Hz viewer stream
    for entity, field in (("/tank1/level", "y1"), ("/tank2/reference", "yr2"),
                          ("/pumps/u1", "u1"), ("/pumps/u2", "u2")):
        np.testing.assert_allclose(np.sort(got[entity]), np.sort(s[field]), err_msg=entity)
    assert len(read_log(log).samples) == res.ticks == 2001  # MCAP keeps the full rate


def test_connect_to_a_missing_viewer_warns_and_loses_nothing_in_mcap(tmp_path):
    port = free_port()  # a port nobody listens on
    log = tmp_path / "run.mcap"
    cfg = load(None, ["rig.duration_s=2", "loop.clock=wall", f"log.path='{log}'",
                      f"rerun.mode='connect:rerun+http://127.0.0.1:{port}/proxy'"])
    t0 = time.monotonic()
    _, res = execute(cfg, progress=False, handle_signals=False)
    elapsed = time.monotonic() - t0
    codes = [e.code for e in res.events]
    assert res.exit_code == 0 and res.ticks == 201 and res.stop_reason == "completed"
    assert "rerun_no_viewer" in codes
    assert [e.severity for e in res.events if e.code == "rerun_no_viewer"] == ["warning"]
    assert len(read_log(log).samples) == 201
    assert "rerun_no_viewer" in [e[2] for e in read_log(log).events]
    # a blocked connect_grpc would add ~5 s; a coarse functional bound, not a timing target
    assert elapsed < 2.0 + 4.0


def test_serve_listens_on_loopback_only():
    port = free_port()
    proc, url = start_server("127.0.0.1", port)
    try:
        assert url == f"rerun+http://127.0.0.1:{port}/proxy"
        listening = [ln.split()[1] for p in ("/proc/net/tcp", "/proc/net/tcp6")
                     if Path(p).exists() for ln in Path(p).read_text().splitlines()[1:]
                     if ln.split()[3] == "0A"]  # state LISTEN
        mine = [a for a in listening if int(a.rsplit(":", 1)[1], 16) == port]
        assert mine == ["0100007F:%04X" % port]  # 127.0.0.1, nothing else
        assert probe(url)  # it speaks HTTP/2
        with pytest.raises(RuntimeError, match="in use"):
            start_server("127.0.0.1", port)
    finally:
        proc.terminate()
        proc.wait(10)
    assert proc.returncode is not None


def test_a_port_held_by_something_else_is_no_viewer():
    """A plain TCP listener would take a gRPC stream (and rerun's exit hook) hostage."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        assert not probe(f"rerun+http://127.0.0.1:{s.getsockname()[1]}/proxy", 0.3)


def test_replay_sends_a_log_to_an_rrd(tmp_path):
    log, rrd = tmp_path / "run.mcap", tmp_path / "replay.rrd"
    execute(load(None, ["rig.duration_s=10", f"log.path='{log}'"]), progress=False,
            handle_signals=False)
    to_rerun(read_log(log), f"save:{rrd}")
    verify(rrd)
    got = rrd_series(rrd)
    assert set(series(2)) <= {k.lstrip("/") for k in got}
    assert len(got["/tank1/level"]) == 501


def test_mode_parsing():
    assert parse("off").kind == "off" and parse("spawn").kind == "spawn"
    assert parse("save:x.rrd").arg == "x.rrd"
    assert parse("connect").arg == "rerun+http://127.0.0.1:9876/proxy"
    assert parse("connect:9000").arg == "rerun+http://127.0.0.1:9000/proxy"
    assert parse("serve").arg == "9876" and parse("serve:9100").arg == "9100"
    for bad in ("save:", "serve:x", "connect:http://h/proxy", "viewer"):
        with pytest.raises(ValueError):
            parse(bad)
