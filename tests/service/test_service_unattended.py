"""An unattended run on the simulated rig on the wall clock (RIGD_UNATTENDED_S, 125 s in CI:
every check below is driven off this one run, so nothing else timing-sensitive runs beside it).

The run's own log splits every 20 s with retention keep_files = 4; two more logs of the same
records ride along: one split without retention, one unsplit. Then:
- the split files, replayed together, give the unsplit log's summary, exactly (same records);
- retention kept 4 files, and seq has no gap across them (nor across the full split log);
- every kept file holds exactly the unsplit log's records for its seq range;
- Foxglove's timeline: each sample's MCAP log_time lies within 1 s of its wall_ns (read with
  the mcap package's own reader), and the config record validates against its own schema.
"""

import json
import os
import struct

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from rigd import build
from rigd.config import load
from rigd.logs.recompute import summary_of
from rigd.run import execute
from rigd.sinks import close_all
from rigd.sinks.encoding import parse_schema
from rigd.sinks.mcap import McapSink, Split
from rigd.logs.parts import read_logs
from rigd.logs.parts import read_log
from rigd.summary import summarise

RUN_S = float(os.environ.get("RIGD_UNATTENDED_S", "125"))
SPLIT_S, KEEP = 20.0, 4
# the summary keys replay recomputes from the samples (test_log_mcap.RECOMPUTED)
RECOMPUTED = ("controller", "ticks", "late_ticks", "skipped_ticks", "lateness_us",
              "compute_us", "phases_us", "tanks", "rate_hz", "clock", "rig_time_s",
              "ss_window_s", "norm_sample_s", "stop_reason", "exit_code", "events",
              "events_omitted")


@pytest.fixture(scope="module")
def day(tmp_path_factory):
    d = tmp_path_factory.mktemp("unattended")
    cfg = load(None, [f"rig.duration_s={RUN_S}", "loop.clock='wall'", "loop.progress_s=0",
                      f"log.path='{d / 'own.mcap'}'", f"log.split_s={SPLIT_S}",
                      f"log.keep_files={KEEP}", "open_loop.until_s=10"])
    meta = build.log_meta(cfg)
    extra = [McapSink(d / "whole.mcap", cfg.rig.tanks, False, meta),
             McapSink(d / "split.mcap", cfg.rig.tanks, False, meta, split=Split(SPLIT_S))]
    for s in extra:
        s.start(None)
    try:
        _, res = execute(cfg, sinks=extra, progress=False, handle_signals=False)
    finally:
        close_all(extra)
    assert res.exit_code == 0, res.stop_reason
    return d, cfg, res


def rows(log):
    return {n: log.samples[n] for n in log.layout.names}


def test_split_files_replayed_together_give_the_unsplit_summary(day):
    d, cfg, res = day
    whole = read_log(d / "whole.mcap")
    (split,) = read_logs([str(d / "split")])
    n_files = len(list((d / "split").glob("*.mcap")))
    assert n_files == int(RUN_S // SPLIT_S) + 1
    a = json.loads(json.dumps(summary_of(whole)))
    b = json.loads(json.dumps(summary_of(split)))
    assert {k: a[k] for k in RECOMPUTED} == {k: b[k] for k in RECOMPUTED}
    assert not split.losses() and not whole.losses()
    assert np.all(np.diff(split.samples["seq"]) == 1) and split.samples["seq"][0] == 0
    live = json.loads(json.dumps(summarise(cfg, res)))
    assert a["tanks"] == live["tanks"] and a["ticks"] == live["ticks"] == len(whole.samples)


def test_retention_kept_the_configured_number_and_seq_has_no_gap(day):
    d, _, _ = day
    own = d / "own"
    files = sorted(own.glob("*.mcap"))
    total = int(RUN_S // SPLIT_S) + 1
    assert [f.name for f in files] == [f"own-{i:05d}.mcap" for i in range(total - KEEP, total)]
    index = json.loads((own / "index.json").read_text())
    assert [e["part"] for e in index["deleted"]] == list(range(total - KEEP))
    (kept,) = read_logs([str(own)])
    seq = kept.samples["seq"]
    assert np.all(np.diff(seq) == 1)  # no gap across the kept files
    whole = read_log(d / "whole.mcap")
    w = whole.samples[whole.samples["seq"] >= seq[0]]
    for name in kept.layout.names:  # the kept files hold exactly those records
        assert np.array_equal(kept.samples[name], w[name], equal_nan=True), name
    assert any(e[2] == "log_deleted" for e in kept.events)
    for i, f in enumerate(files, total - KEEP):  # each file starts at its 20 s boundary
        t = read_log(f).samples["t"]
        assert t[0] >= SPLIT_S * i and (i == 0 or t[0] - SPLIT_S * i < 0.5)


def test_log_time_is_the_wall_clock_and_the_config_validates(day):
    d, _, _ = day
    for f in sorted((d / "own").glob("*.mcap")):
        with open(f, "rb") as fh:
            reader = make_reader(fh)
            offs = None
            worst = 0
            for schema, channel, msg in reader.iter_messages():
                if channel.topic == "/rig/config":
                    spec, record = json.loads(schema.data), json.loads(msg.data)
                    jsonschema.Draft202012Validator(spec).validate(record)
                elif channel.topic == "/rig/sample":
                    if offs is None:
                        lay = parse_schema(schema.data.decode())
                        offs = 4 + lay.offsets[lay.names.index("wall_ns")]  # after CDR header
                    (wall_ns,) = struct.unpack_from("<q", msg.data, offs)
                    worst = max(worst, abs(msg.log_time - wall_ns))
        assert worst < 1_000_000_000, (f, worst)
        assert record["config"]["log"]["split_s"] == SPLIT_S
