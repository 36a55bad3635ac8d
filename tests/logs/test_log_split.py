"""Split logs: a run's log rolled by rig time or size into self-contained, indexed files, replayed
together to the unsplit run's summary; retention; the wall-clock timeline (log_time); the
config record's JSON Schema; the free-space guard."""

import json
import os
import struct

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from rigd.config import load
from rigd.logs.recompute import summary_of
from rigd.run import execute
from rigd.runtime.record import fields
from rigd.sinks.encoding import layout
from rigd.logs.parts import read_logs
from rigd.logs.parts import read_log
from rigd.summary import summarise

# what two runs of one scenario share (timings describe each run's process)
T_OFFSET = layout(fields(2)).offsets[fields(2).index("t")]
SAME = ("controller", "ticks", "skipped_ticks", "tanks", "rig_time_s", "stop_reason",
        "exit_code", "ss_window_s", "norm_sample_s")


def run(path, sets):
    cfg = load(None, [*sets, f"log.path='{path}'"])
    _, res = execute(cfg, progress=False, handle_signals=False)
    return cfg, res


def same(a, b):
    return {k: a[k] for k in SAME} == {k: b[k] for k in SAME}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The default job for 60 s: unsplit, split every 20 s of rig time, and split by size."""
    d = tmp_path_factory.mktemp("split")
    out = {}
    for name, sets in (("whole", []), ("by_time", ["log.split_s=20"]),
                       ("by_size", ["log.split_mb=0.2"])):
        out[name] = (*run(d / f"{name}.mcap", ["rig.duration_s=60", *sets]), d / name)
    return out


def test_time_split_files_sort_and_each_is_indexed_with_its_config(runs):
    cfg, res, d = runs["by_time"]
    files = sorted(d.glob("*.mcap"))
    assert [f.name for f in files] == [f"by_time-{i:05d}.mcap" for i in range(4)]  # t = 60: 4th
    index = json.loads((d / "index.json").read_text())
    assert index["complete"] and [e["file"] for e in index["files"]] == [f.name for f in files]
    seqs = []
    for i, f in enumerate(files):
        with open(f, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()  # indexed: a summary section with chunk indexes
            assert summary is not None and summary.chunk_indexes
            cfgs = [json.loads(m.data) for _, _, m in reader.iter_messages(["/rig/config"])]
            s = [m.sequence for _, _, m in reader.iter_messages(["/rig/sample"])]
        assert len(cfgs) == 1 and cfgs[0]["part"] == i and cfgs[0]["config"]["log"]["split_s"] == 20
        log = read_log(f)
        assert log.end is not None and not log.losses(), log.losses()
        t = log.samples["t"]
        assert t[0] >= 20 * i - 1e-9 and t[-1] < 20 * (i + 1) - 1e-9  # the boundary sample opens
        seqs += s
    assert seqs == list(range(res.ticks))  # no sample lost or repeated at a boundary


def test_split_runs_replay_together_to_the_unsplit_summary(runs):
    cfg, res, whole = runs["whole"]
    unsplit = json.loads(json.dumps(summary_of(read_log(whole.with_suffix(".mcap")))))
    for name in ("by_time", "by_size"):
        scfg, sres, d = runs[name]
        assert len(list(d.glob("*.mcap"))) > 1
        for args in ([str(d)], [str(f) for f in sorted(d.glob("*.mcap"))]):
            (log,) = read_logs(args)
            assert not log.losses(), log.losses()
            replayed = json.loads(json.dumps(summary_of(log)))
            assert same(replayed, unsplit), name
            live = json.loads(json.dumps(summarise(scfg, sres)))
            assert same(replayed, live) and replayed["events"] == live["events"]


def test_cli_replay_takes_a_directory(runs, tmp_path):
    import subprocess
    import sys

    _, _, d = runs["by_time"]
    p = subprocess.run([sys.executable, "-m", "rigd", "replay", str(d), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["ticks"] == 6001


def test_virtual_clock_log_time_is_start_epoch_plus_rig_time(runs):
    _, _, d = runs["by_time"]
    f = d / "by_time-00001.mcap"
    with open(f, "rb") as fh:
        reader = make_reader(fh)
        (meta,) = [json.loads(m.data) for _, _, m in reader.iter_messages(["/rig/config"])]
        times = [m.log_time for _, _, m in reader.iter_messages(["/rig/sample"])]
    t = read_log(f).samples["t"]
    assert np.array_equal(np.array(times), meta["start_epoch_ns"] + np.rint(t * 1e9).astype(int))
    assert times[0] > 1.7e18  # after 2023: not 1970


def test_config_record_validates_against_its_own_schema(runs):
    _, _, d = runs["by_time"]
    with open(d / "by_time-00002.mcap", "rb") as fh:
        ((schema, _, msg),) = list(make_reader(fh).iter_messages(["/rig/config"]))
    assert schema.encoding == "jsonschema"
    spec = json.loads(schema.data)
    record = json.loads(msg.data)
    jsonschema.Draft202012Validator.check_schema(spec)
    jsonschema.Draft202012Validator(spec).validate(record)
    record["config"]["loop"]["rate_hz"] = "fast"  # the schema checks something
    record["config"]["rig"]["tanks"] = 3
    errors = {e.json_path for e in jsonschema.Draft202012Validator(spec).iter_errors(record)}
    assert errors == {"$.config.loop.rate_hz", "$.config.rig.tanks"}


def test_retention_keeps_the_configured_number_of_files(tmp_path):
    d = tmp_path / "kept"
    cfg, res = run(d.with_suffix(".mcap"), ["rig.duration_s=100", "log.split_s=10",
                                             "log.keep_files=3"])
    files = sorted(d.glob("*.mcap"))
    assert [f.name for f in files] == [f"kept-{i:05d}.mcap" for i in (8, 9, 10)]
    index = json.loads((d / "index.json").read_text())
    assert [e["part"] for e in index["deleted"]] == list(range(8))
    assert [e["file"] for e in index["files"]] == [f.name for f in files]
    (log,) = read_logs([str(d)])
    # each deletion is an event in the file open then: those of the files kept are here
    deleted = [e[3] for e in log.events if e[2] == "log_deleted"]
    assert deleted == [f"retention (keep_files): deleted kept-{i:05d}.mcap" for i in (5, 6, 7)]
    assert log.samples["seq"][0] == 8000 and np.all(np.diff(log.samples["seq"]) == 1)
    assert any("deleted" in x for x in log.losses())  # the replay says the start is gone
    assert int(log.end["samples"]) == len(log.samples)  # what is left is all there


def test_free_space_guard_stops_safely_before_the_disk_is_full(tmp_path):
    """The guard against the file system's real free space, with a stop mark above it. Two
    queued batches make the virtual-clock loop wait for the log's worker (back-pressure), so
    the guard's first look comes mid-run however fast the loop is."""
    import os

    st = os.statvfs(tmp_path)
    free_mb = st.f_bavail * st.f_frsize / 1e6
    path = tmp_path / "guard.mcap"
    cfg, res = run(path, ["rig.duration_s=300", "log.queue_mb=0.5",
                          f"log.warn_free_mb={free_mb * 4:.0f}",
                          f"log.stop_free_mb={free_mb * 2:.0f}"])
    assert res.exit_code == 4 and "disk_low" in res.stop_reason
    assert "disk_low" in [e.code for e in res.events]  # the guard's own event
    log = read_log(path)
    codes = [e[2] for e in log.events]
    assert "safety_disk_low" in codes
    assert log.end is not None and log.end["closed"] == "true"
    assert log.samples["u1"][-1] == 0.0 and log.samples["u2"][-1] == 0.0


def test_logs_written_before_the_wall_clock_timeline_still_replay(runs, tmp_path):
    """A log as rigd wrote them before: log_time = rig time from 0, a config channel whose schema
    checks nothing, no start_epoch_ns. Replay gives the same summary, recover and identify
    read it."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    from rigd.logs.identify import identify
    from rigd.logs.recover import recover

    src = runs["whole"][2].with_suffix(".mcap")
    epoch = meta_epoch(src)
    old = tmp_path / "old.mcap"
    with open(src, "rb") as f, open(old, "wb") as out:
        w = Writer(out)
        w.start(profile="", library="rigd")
        ids: dict[int, int] = {}
        for schema, channel, msg in make_reader(f).iter_messages(log_time_order=False):
            if channel.id not in ids:
                data = (b'{"type": "object", "title": "rigd config"}'
                        if channel.topic == "/rig/config" else schema.data)
                sid = w.register_schema(schema.name, schema.encoding, data)
                ids[channel.id] = w.register_channel(channel.topic, channel.message_encoding,
                                                     sid)
            body = msg.data
            if channel.topic == "/rig/config":
                meta = json.loads(body)
                meta.pop("start_epoch_ns")
                body = json.dumps(meta).encode()
            if channel.topic == "/rig/sample":  # then: rig time since the start
                t_ns = int(round(struct.unpack_from("<d", body, 4 + T_OFFSET)[0] * 1e9))
            else:  # the config at 0, events at their rig time (now: the start epoch + it)
                t_ns = 0 if channel.topic == "/rig/config" else msg.log_time - epoch
            w.add_message(ids[channel.id], t_ns, body, msg.publish_time, msg.sequence)
        for rec in make_reader(open(src, "rb")).iter_metadata():
            w.add_metadata(rec.name, dict(rec.metadata))
        w.finish()
    a, b = ({k: v for k, v in summary_of(read_log(f)).items() if k != "log"}  # its name
            for f in (src, old))
    assert json.loads(json.dumps(a)) == json.loads(json.dumps(b))
    counts = recover(old, tmp_path / "copy.mcap")
    assert counts["stopped"] is None and counts["messages"] > len(read_log(old).samples)
    from rigd.summary import to_json

    ident = [json.loads(to_json(identify(read_log(f)))) for f in (old, src)]
    assert ident[0]["tanks"] == ident[1]["tanks"]


def meta_epoch(path) -> int:
    with open(path, "rb") as f:
        for _, _, m in make_reader(f).iter_messages(["/rig/config"]):
            return json.loads(m.data)["start_epoch_ns"]
    raise AssertionError("no config record")


def test_free_space_guard_on_a_small_file_system_stops_before_it_is_full(small_fs):
    """A real 8 MB file system (tmpfs): the run stops on the guard (stop at 4 MB free), the log
    is sealed and whole, and the writer never met ENOSPC."""
    d = small_fs("8m")
    path = d / "run.mcap"
    cfg, res = run(path, ["rig.duration_s=20000", "log.queue_mb=0.5",
                          "log.warn_free_mb=6", "log.stop_free_mb=4"])
    assert res.exit_code == 4 and "disk_low" in res.stop_reason, res.stop_reason
    codes = [e.code for e in res.events]
    assert "mcap_failed" not in codes  # stopped before the disk was full
    assert codes.index("disk_low") < codes.index("safety_disk_low")
    log = read_log(path)
    assert log.end is not None and log.end["closed"] == "true" and not log.losses()
    assert len(log.samples) == res.ticks < 2_000_001
    st = os.statvfs(d)
    assert st.f_bavail * st.f_frsize > 1e6  # room was left


def test_recover_keeps_the_wall_clock_timeline(runs, tmp_path):
    """A recovered copy's log_time is the original's, on the wall-clock timeline."""
    from rigd.logs.recover import recover

    src = runs["by_time"][2] / "by_time-00001.mcap"
    recover(src, tmp_path / "copy.mcap")

    def times(path):
        with open(path, "rb") as f:
            return [m.log_time for _, _, m in make_reader(f).iter_messages(["/rig/sample"])]
    assert times(tmp_path / "copy.mcap") == times(src) and times(src)[0] > 1.7e18
