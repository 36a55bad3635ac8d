"""The MCAP log of a run: complete, indexed, accepted by `rerun mcap check`, and replayed to the
run's own summary."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from rigd.config import load
from rigd.runtime.record import fields
from rigd.logs.recompute import summary_of
from rigd.run import execute
from rigd.sinks import encoding
from rigd.logs.parts import read_log
from rigd.sinks.rerun import rerun_binary
from rigd.summary import summarise
from support.logs import comparable

ROOT = Path(__file__).resolve().parents[2]
TABLE3 = ROOT / "config" / "paper-table3.toml"


def run(tmp_path, sets, name="run.mcap", config=None):
    path = tmp_path / name
    cfg = load(config, [*sets, f"log.path='{path}'"])
    _, res = execute(cfg, progress=False, handle_signals=False)
    return cfg, res, path


@pytest.fixture(scope="module")
def two_tank(tmp_path_factory):
    """The default job (both tanks, coupling, open loop then ABLSMC), 60 s at 100 Hz."""
    return run(tmp_path_factory.mktemp("log"), ["rig.duration_s=60"])


def test_indexed_reader_reads_one_sample_per_tick(two_tank):
    cfg, res, path = two_tank
    with open(path, "rb") as f:
        reader = make_reader(f)
        counts = {}
        for schema, channel, msg in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        summary = reader.get_summary()
    assert counts["/rig/sample"] == res.ticks == 6001
    assert counts["/rig/config"] == 1
    assert counts["/rig/event"] == len(res.events) > 0
    assert summary.statistics.channel_message_counts  # indexed: the summary section exists
    sch = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    assert sch["/rig/sample"].encoding == "ros2msg" and sch["/rig/sample"].name == "rigd/msg/Sample"


def test_rerun_mcap_check_accepts_the_log(two_tank):
    _, _, path = two_tank
    p = subprocess.run([rerun_binary(), "mcap", "check", str(path)], capture_output=True,
                       text=True, env={**os.environ, "RERUN_ANALYTICS": "off"})
    assert p.returncode == 0, p.stdout + p.stderr
    rows = [ln.split() for ln in p.stdout.splitlines() if "/rig/" in ln]
    assert {r[-2] for r in rows} == {"/rig/config", "/rig/sample", "/rig/event"}
    assert all(r[0] == "ok" for r in rows), p.stdout


def test_replay_recomputes_the_live_summary(two_tank):
    cfg, res, path = two_tank
    live = json.loads(json.dumps(summarise(cfg, res)))
    replayed = json.loads(json.dumps(summary_of(read_log(path))))
    assert replayed.keys() == live.keys() | {"log_losses", "log_skipped"}
    assert replayed["log_losses"] == [] and not any(replayed["log_skipped"].values())
    assert comparable(replayed) == comparable(live)
    assert replayed["phases_us"]["sink"]["n"] == live["phases_us"]["sink"]["n"] - 1


def test_samples_hold_what_the_loop_computed(two_tank):
    cfg, res, path = two_tank
    log = read_log(path)
    s = log.samples
    assert log.layout.names == fields(2)
    assert list(s["seq"]) == list(range(res.ticks))
    assert s["t"][-1] == pytest.approx(60.0) and s["t"][1] == pytest.approx(0.01)
    assert (s["u1"] >= 0).all() and (s["u1"] <= 12).all()  # saturated to the pump range
    assert s["closed_loop"][0] == 0 and s["closed_loop"][-1] == 1  # open loop until 40 s
    assert s["beta"][-1] > 0 and s["wall_ns"][-1] > s["wall_ns"][0]
    meta = log.meta
    assert meta["rigd_version"] and "[controller]" in meta["toml"]
    assert load(None).model_validate(meta["config"]) == cfg
    assert log.end["closed"] == "true" and int(log.end["samples"]) == res.ticks
    assert log.losses() == []


def test_table3_run_logs_every_tick_at_1khz(tmp_path):
    cfg, res, path = run(tmp_path, ["rig.duration_s=12"], config=TABLE3)
    log = read_log(path)
    assert len(log.samples) == res.ticks == 12001
    assert comparable(summary_of(log))["tanks"] == comparable(summarise(cfg, res))["tanks"]


def test_cdr_layout_aligns_each_field_to_its_size():
    lay = encoding.layout(["seq", "held", "t", "saturated", "closed_loop", "wall_ns"])
    assert lay.offsets == (0, 8, 16, 24, 25, 32) and lay.size == 40
    assert "uint64 seq\nbool held\nfloat64 t\n" in lay.schema_text()
    back = encoding.parse_schema(lay.schema_text())
    assert (back.names, back.types, back.offsets, back.struct.format) == (
        lay.names, lay.types, lay.offsets, lay.struct.format)
    assert lay.struct.unpack(lay.struct.pack(7, True, 0.5, 3, False, -2)) == (
        7, True, 0.5, 3, False, -2)


def test_event_payload_round_trips():
    data = encoding.encode_event(1.25, "warning", "overrun_skip", "3 tick(s) skipped: é")
    assert data[:4] == encoding.CDR_LE
    assert encoding.decode_event(data) == (1.25, "warning", "overrun_skip",
                                           "3 tick(s) skipped: é")


def test_cli_log_flags(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "RIGD_LOG_DIR"}  # conftest sets it
    env["PYTHONPATH"] = str(ROOT)
    base = [sys.executable, "-m", "rigd", "--config", str(TABLE3), "--duration", "0.5", "--json"]
    p = subprocess.run(base + ["--log", str(tmp_path / "a.mcap")], capture_output=True,
                       text=True, cwd=tmp_path, env=env)
    assert p.returncode == 0, p.stderr
    assert len(read_log(tmp_path / "a.mcap").samples) == json.loads(p.stdout)["ticks"] == 501
    p = subprocess.run(base + ["--no-log"], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert p.returncode == 0 and not (tmp_path / "runs").exists()
    p = subprocess.run(base, capture_output=True, text=True, cwd=tmp_path, env=env)
    made = list((tmp_path / "runs").glob("*-ablsmc.mcap"))
    assert p.returncode == 0 and len(made) == 1  # runs/<UTC timestamp>-<controller>.mcap
    p = subprocess.run(base, capture_output=True, text=True, cwd=tmp_path,
                       env={**env, "RIGD_LOG_DIR": str(tmp_path / "elsewhere")})
    assert p.returncode == 0 and len(list((tmp_path / "elsewhere").glob("*.mcap"))) == 1
    p = subprocess.run(base + ["--log", "/proc/nope/x.mcap"], capture_output=True, text=True,
                       cwd=tmp_path, env=env)
    assert p.returncode == 2 and "log: cannot create /proc/nope/x.mcap" in p.stderr
    p = subprocess.run(base + ["--rerun", "bogus"], capture_output=True, text=True,
                       cwd=tmp_path, env=env)
    assert p.returncode == 2 and "--rerun" in p.stderr and "serve[:PORT]" in p.stderr


@pytest.mark.parametrize("split", [False, True])
def test_a_log_writer_that_cannot_start_ends_the_run_at_start_and_leaves_nothing(
        split, tmp_path, monkeypatch):
    """The writer's interpreter cannot be run (EACCES, as for a user who may not run it):
    before, the start-up's way out started the failed sink again and ended in an internal
    error (EBADF). Now one safety stop (log_failed, exit 4) that names the cause, the pumps
    never driven, and no empty file or split directory left in the way of the next run."""
    fake = tmp_path / "python"
    fake.write_text("not an interpreter")  # mode 0644: exec is refused
    monkeypatch.setattr(sys, "executable", str(fake))
    path = tmp_path / "run.mcap"
    sets = ["rig.duration_s=2", f"log.path='{path}'"] + (["log.split_s=1"] if split else [])
    loop, res = execute(load(None, sets), progress=False, handle_signals=False)
    assert loop is None and res.exit_code == 4 and res.ticks == 0, res.stop_reason
    assert res.stop_reason == (f"safety trip (log_failed): at start: log: cannot start the log "
                               f"writer ({fake}): Permission denied")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["python"]
