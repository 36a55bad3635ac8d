"""One record schema, declared once (rigd/runtime/record.py): what the loop packs, what the MCAP log's
schema states and what docs/logging.md's table lists are the same, for every law; a log written
with an older field list still replays, exports to Rerun and identifies."""

import json
import math
from pathlib import Path

import pytest
from mcap.reader import make_reader

from rigd.runtime import record
from rigd.config import load
from rigd.control import controllers
from rigd.logs.identify import identify
from rigd.logs.recompute import summary_of
from rigd.run import execute
from rigd.sinks import encoding
from rigd.logs.parts import read_log

from support.fakes import Keep

ROOT = Path(__file__).resolve().parents[2]
PY_TYPES = {"uint64": int, "int64": int, "uint8": int, "bool": bool, "float64": float}


def test_the_docs_table_is_the_declared_schema():
    page = (ROOT / "docs" / "logging.md").read_text()
    assert record.table() in page
    rows = [ln for ln in page.splitlines() if ln.startswith("| `seq` |")]
    assert len(rows) == 1  # one table of the fields, not a stale second copy


@pytest.mark.parametrize("kind", controllers.kinds())
def test_the_loop_packs_the_declared_schema_for_every_law(kind, make_loop):
    """Every law's record has every declared field, of its declared type; the law fields are
    the law's own where it has them and NaN elsewhere."""
    sink = Keep()
    cfg = load(None, [f"controller.kind={kind}", "rig.duration_s=45"])
    make_loop(cfg, sinks=[sink]).run()
    names, types = record.fields(2), record.types(2)
    assert len(sink.records) == 4501
    for rec in (sink.records[0], sink.records[-1]):
        assert len(rec) == len(names)
        for v, t, name in zip(rec, types, names):
            assert type(v) is PY_TYPES[t], (name, v)
    last = dict(zip(names, sink.records[-1]))
    own = set(controllers.law(kind).fields(2))
    for f in controllers.record_fields():
        for name in f.names(2):
            assert math.isnan(last[name]) != (name in own), name
    encoding.layout(names).struct.pack(*sink.records[-1])  # packs as the log's schema says


def test_the_log_states_the_declared_schema(tmp_path):
    path = tmp_path / "run.mcap"
    execute(load(None, ["rig.duration_s=1", f"log.path='{path}'"]), progress=False,
            handle_signals=False)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    text = next(s.data.decode() for s in summary.schemas.values()
                if s.name == encoding.SAMPLE_SCHEMA)
    assert text == "".join(f"{t} {n}\n" for n, t in record.schema(2))


def test_the_schema_is_the_same_whichever_law_runs():
    """A live switch between any two laws keeps the log's schema: the fields do not depend on
    the active law, and each law's own fields are in the union."""
    union = {name for f in controllers.record_fields() for name in f.names(2)}
    for kind in controllers.kinds():
        assert set(controllers.law(kind).fields(2)) <= union
    assert {"beta", "kappa"} <= set(record.fields(2))  # old logs' names, kept


OLD_FIELDS = (  # the record before the law fields were declared by the laws (rigd 0.1.0)
    "seq k t wall_ns lateness_us compute_us read_us update_us write_us sink_us "
    "y1 y2 yr1 yr2 yr_dot1 yr_dot2 u_raw1 u_raw2 u1 u2 xhat1 xhat2 dhat1 dhat2 dhat_dot1 "
    "dhat_dot2 sigma1 sigma2 beta kappa saturated held closed_loop").split()


def test_a_log_with_the_old_field_list_replays_exports_and_identifies(tmp_path):
    """A log whose schema has the old trailer (beta, kappa, no law fields after them), written
    by the real writer: replay decodes it by its own schema text, the Rerun export finds
    beta and kappa, identify reads y and u."""
    from rigd.sinks.mcap_writer import LogWriter

    cfg = load(None, ["rig.duration_s=30", "driver.coupling.mode=off", "open_loop.until_s=30",
                      "open_loop.u=[{kind='prbs', low=1.0, high=4.0, bit_s=2.0}, 2.0]"])
    sink = Keep()
    _, res = execute(cfg, sinks=[sink], progress=False, handle_signals=False)
    now = dict(zip(record.fields(2), zip(*sink.records)))
    now["beta"] = now["kappa"] = [0.5] * len(sink.records)
    lay = encoding.layout(OLD_FIELDS)
    path = tmp_path / "old.mcap"
    with open(path, "wb") as out:
        w = LogWriter(out, "zstd", 0.5, 1 << 20)
        meta = {"config": cfg.model_dump(mode="json", by_alias=True), "toml": "",
                "rigd_version": "0.1.0", "fields": OLD_FIELDS}
        w.config(meta)
        w.samples_frame(b"".join(lay.struct.pack(*row) for row in zip(*(now[n] for n in
                                                                          OLD_FIELDS))))
        w.finish({"closed": "true", "samples": len(sink.records)})
    log = read_log(path)
    assert log.layout.names == tuple(OLD_FIELDS) and len(log.samples) == res.ticks
    assert list(log.samples["beta"][:3]) == [0.5, 0.5, 0.5]
    s = summary_of(log)
    assert [t["u_norm2"] for t in s["tanks"]] == [t.result()["u_norm2"] for t in res.tanks]
    r = identify(log)
    assert len(r["tanks"]) == 2 and r["tanks"][0]["least_squares"]["r2"] > 0.99
    rrd = tmp_path / "old.rrd"
    from rigd.logs.replay import to_rerun

    to_rerun(log, f"save:{rrd}")
    assert rrd.stat().st_size > 1000
    json.dumps(s)  # the summary of an old log is still plain JSON
