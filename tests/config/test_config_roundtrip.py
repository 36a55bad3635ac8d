"""Every config rigd prints loads back to an equal config: `rigd check`'s output, and both forms
of the /rig/config record of a real MCAP log (its `config`, JSON, and its `toml`), for every
file in config/. Hardware configs were the ones that did not (an emulator default of inf)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from rigd import build, cli
from rigd.config import from_log, load
from rigd.logs.parts import read_log

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = sorted(p.name for p in (ROOT / "config").glob("*.toml"))
FILL = {name: ['driver.host="127.0.0.1"']  # the template's address, filled in
        for name in ("lab.toml", "lab-step.toml", "lab-identify.toml")}


def test_every_shipped_config_is_covered():
    assert {"sim.toml", "lab.toml", "hil-serial.toml", "hil-can.toml"} <= set(CONFIGS)


@pytest.mark.parametrize("name", CONFIGS)
def test_what_rigd_check_prints_loads_back_equal(name, tmp_path, capsys):
    src = str(ROOT / "config" / name)
    args = ["check", "--config", src, *(a for s in FILL.get(name, []) for a in ("--set", s))]
    assert cli.main(args) == 0
    printed = capsys.readouterr().out
    again = tmp_path / "resolved.toml"
    again.write_text(printed)
    assert load(again) == load(src, FILL.get(name))
    assert cli.main(["check", "--config", str(again)]) == 0
    assert capsys.readouterr().out == printed  # a fixed point


@pytest.mark.parametrize("name", CONFIGS)
def test_the_log_record_loads_back_equal(name, tmp_path):
    """The record as build.sinks writes it, through a real MCAP file and the log reader."""
    path = tmp_path / "run.mcap"
    cfg = load(ROOT / "config" / name, [*FILL.get(name, []), f"log.path='{path}'"])
    sinks = build.sinks(cfg)
    for s in sinks:
        s.start(None)
    for s in sinks:
        s.close()
    meta = read_log(sinks[0].path).meta  # a split log's (lab.toml's) first file
    assert from_log(meta["config"]) == cfg
    stored = tmp_path / "stored.toml"
    stored.write_text(meta["toml"])
    assert load(stored) == cfg


def test_a_log_written_with_inf_for_no_end_or_no_limit_still_loads():
    """Logs of hardware runs written before "no end" / "no limit" became None held inf for the
    emulator's fault.duration_s and for a channel's lo / hi (JSON Infinity)."""
    cfg = load(ROOT / "config" / "hil-serial.toml", ["driver.levels[0]={ gain = 0.01 }"])
    assert cfg.driver.levels[0].lo is None and cfg.driver.emulator.fault.duration_s is None
    stored = json.loads(json.dumps(cfg.model_dump(mode="json", by_alias=True)))
    stored["driver"]["emulator"]["fault"]["duration_s"] = math.inf
    stored["driver"]["levels"][0].update(lo=-math.inf, hi=math.inf)
    assert from_log(json.loads(json.dumps(stored))) == cfg


def test_a_run_without_the_supervisor_replays_without_the_flag():
    cfg = load(ROOT / "config" / "hil-serial.toml", ["safety.enabled=false"],
               unsupervised_ok=True)
    assert from_log(cfg.model_dump(mode="json", by_alias=True)) == cfg
