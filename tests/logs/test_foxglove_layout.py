"""config/foxglove-layout.json, the Foxglove layout for rigd's logs, against a real log: it is
strict JSON in Foxglove's layout shape (a split tree whose leaves are exactly the panels
configured), and every message path in it names a topic the log has messages on and a field
of that topic's schema, of a type its panel can draw; the plots cover every tank of the log."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "config" / "foxglove-layout.json"
NUMERIC = {"float64", "float32", "int64", "uint64", "int32", "uint32", "int16", "uint16",
           "int8", "uint8", "bool"}
TRANSITIONABLE = (NUMERIC - {"float64", "float32"}) | {"string"}  # Foxglove's State Transitions
PATH = re.compile(r"(/[A-Za-z0-9_/]+)(?:\.([A-Za-z_][A-Za-z0-9_]*))?")  # /topic or /topic.field


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> dict[str, dict[str, str]]:
    """Topic -> {field: type} of the channels with messages in a 5 s virtual-clock run."""
    tmp = tmp_path_factory.mktemp("fox")
    out = tmp / "run.mcap"
    r = subprocess.run([sys.executable, "-m", "rigd", "run", "--config",
                        str(ROOT / "config" / "sim.toml"), "--duration", "5", "--log", str(out)],
                       cwd=tmp, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    with open(out, "rb") as f:
        summary = make_reader(f).get_summary()
    counts = summary.statistics.channel_message_counts
    topics = {}
    for cid, ch in summary.channels.items():
        if counts.get(cid, 0) == 0:
            continue
        schema = summary.schemas[ch.schema_id]
        fields = {}
        if schema.encoding == "ros2msg":
            for line in schema.data.decode().splitlines():
                typ, _, name = line.split("#", 1)[0].strip().partition(" ")
                if name:
                    fields[name.strip()] = typ
        topics[ch.topic] = fields
    assert {"/rig/sample", "/rig/event"} <= set(topics), topics.keys()
    return topics


def layout() -> dict:
    def no_constant(name: str):
        raise ValueError(f"{name} is not JSON")

    return json.loads(LAYOUT.read_text(), parse_constant=no_constant)


def leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) <= {"direction", "first", "second", "splitPercentage"}, node
    assert node["direction"] in ("row", "column")
    assert 0 < node.get("splitPercentage", 50) < 100
    return leaves(node["first"]) + leaves(node["second"])


def paths(panel_id: str, cfg: dict) -> list[str]:
    kind = panel_id.split("!", 1)[0]
    if kind == "RawMessages":
        return [cfg["topicPath"]]
    assert all(p.get("timestampMethod") == "receiveTime" for p in cfg["paths"])  # no header
    return [p["value"] for p in cfg["paths"]]


def test_the_layout_is_a_split_tree_of_exactly_its_panels():
    doc = layout()
    assert set(doc) == {"configById", "globalVariables", "userNodes", "playbackConfig", "layout"}
    shown = leaves(doc["layout"])
    assert sorted(shown) == sorted(doc["configById"]) and len(set(shown)) == len(shown)
    assert {i.split("!", 1)[0] for i in shown} == {"Plot", "StateTransitions", "RawMessages"}


def test_every_message_path_names_a_topic_and_field_the_log_has(log):
    drawable = {"Plot": NUMERIC, "StateTransitions": TRANSITIONABLE}
    seen = set()
    for panel_id, cfg in layout()["configById"].items():
        for value in paths(panel_id, cfg):
            m = PATH.fullmatch(value)
            assert m, f"{panel_id}: {value!r} is not /topic or /topic.field"
            topic, field = m.groups()
            assert topic in log, f"{panel_id}: no messages on {topic} in the log"
            kind = panel_id.split("!", 1)[0]
            if kind == "RawMessages":
                assert field is None, value
                continue
            assert field in log[topic], f"{panel_id}: {topic} has no field {field!r}"
            assert log[topic][field] in drawable[kind], (value, log[topic][field])
            seen.add(value)
    assert {"/rig/event.code", "/rig/event.severity"} <= seen


def test_the_plots_cover_every_tank_of_the_log(log):
    tanks = sorted(int(n[1:]) for n in log["/rig/sample"] if re.fullmatch(r"y\d+", n))
    assert tanks == [1, 2]
    plotted = {p["value"] for i, cfg in layout()["configById"].items() if i.startswith("Plot!")
               for p in cfg["paths"]}
    want = {f"/rig/sample.{f}{i}" for f in ("y", "yr", "u", "dhat") for i in tanks}
    assert want <= plotted, sorted(want - plotted)
