"""The state file across restarts: a SIGKILLed daemon resumed with --resume comes back in closed
loop with the gains it had learnt (checked against its last state file); a state file that is
corrupt, out of bounds or from another config is refused before the rig is touched, or, when
the config says so, the run starts fresh and says why."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rigd import build
from rigd.config import load
from rigd.run import execute
from rigd.service.state import _digest
from rigd.logs.parts import read_log

ROOT = Path(__file__).resolve().parents[2]


def sets_for(d: Path) -> list[str]:
    return [f"log.dir='{d}'", f"state.path='{d / 'state.json'}'", "state.every_s=0.5"]


def state_body(path: Path) -> dict:
    return json.loads(path.read_text())["body"]


def test_sigkill_then_resume_comes_back_in_closed_loop_with_the_learnt_gains(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    base = [sys.executable, "-m", "rigd", "--set", "loop.clock='wall'",
            "--set", "open_loop.until_s=1", *[a for s in sets_for(tmp_path) for a in ("--set", s)]]
    state = tmp_path / "state.json"
    p = subprocess.Popen([*base, "--duration", "forever"], env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # until the law has learnt for a few seconds
            if state.exists() and state_body(state)["rig_time_s"] > 5.0:
                break
            time.sleep(0.1)
        else:
            pytest.fail("no state file with rig_time_s > 5 s within 120 s")
    finally:
        p.send_signal(signal.SIGKILL)
        p.communicate(timeout=30)
    assert p.returncode == -signal.SIGKILL
    last = state_body(state)  # what the killed daemon wrote last
    g = load(None).controller.ablsmc
    beta0, kappa0 = g.beta0, g.kappa0  # the initial gains: learnt ones differ
    beta, kappa = last["controller"]["state"]["beta"][0], last["controller"]["state"]["kappa"][0]
    assert beta != beta0 and kappa != kappa0

    log2 = tmp_path / "resumed.mcap"
    r = subprocess.run([*base, "--resume", "--duration", "2", "--json", "--log", str(log2)],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    log = read_log(log2)
    s = log.samples
    # closed loop from the first tick (the first reading passed the supervisor's checks), with
    # the learnt gains: the first record's beta and kappa are the state file's
    assert bool(s["closed_loop"][0]) and s["closed_loop"].all()
    assert s["beta"][0] == beta and s["kappa"][0] == kappa
    # the references pick up where they were
    cfg = load(None, ["open_loop.until_s=1"])
    refs = build.references(cfg)
    assert s["yr1"][0] == refs[0](last["ref_time_s"] + s["t"][0])[0]
    codes = {e[2]: e[3] for e in log.events}
    assert "resumed" in codes and str(state) in codes["resumed"]
    assert "predecessor_crashed" in codes and "sealed by its writer" in codes["predecessor_crashed"]
    assert json.loads(r.stdout)["exit_code"] == 0


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A state file written at the stop of a 60 s run (closed loop from 40 s)."""
    d = tmp_path_factory.mktemp("state")
    cfg = load(None, ["rig.duration_s=60", *sets_for(d)])
    _, res = execute(cfg, progress=False, handle_signals=False)
    assert res.exit_code == 0
    return d, json.loads((d / "state.json").read_text())


def resume(d: Path, doc: dict | None, *sets: str):
    if doc is not None:
        (d / "state.json").write_text(json.dumps(doc))
    cfg = load(None, ["rig.duration_s=5", *sets_for(d), "state.resume=true", *sets])
    return execute(cfg, progress=False, handle_signals=False)[1]


def resealed(doc: dict, **changes) -> dict:
    body = {**doc["body"], **changes}
    return {"sha256": _digest(body), "body": body}


def test_resume_in_process_restores_the_law_state(saved):
    d, doc = saved
    res = resume(d, doc)
    assert res.exit_code == 0
    assert any(e.code == "resumed" for e in res.events)


@pytest.mark.parametrize("case, expect", [
    ("garbage", "corrupt (not valid JSON"),
    ("checksum", "corrupt (its checksum does not match)"),
    ("bounds", "out of bounds or malformed: ablsmc state: 'beta'"),
    ("other_config", "from another config (controller.kind: state has 'ablsmc', config has "
                     "'asmc')"),
    ("other_model", "from another config (model.k2: state has 0.1944, config has 0.2)"),
])
def test_a_bad_state_file_is_refused_before_the_rig_is_touched(saved, tmp_path, no_driver,
                                                                 case, expect):
    _, doc = saved
    sets = []
    if case == "garbage":
        (tmp_path / "state.json").write_bytes(b"\x00{not json")
        doc = None
    elif case == "checksum":
        doc = {**doc, "body": {**doc["body"], "ref_time_s": 1.0}}
    elif case == "bounds":
        doc = resealed(doc, controller={"kind": "ablsmc", "state": {"beta": [1e9],
                                                                      "kappa": [0.1]}})
    elif case == "other_config":
        sets = ["controller.kind='asmc'"]
    elif case == "other_model":
        sets = ["model.k2=0.2"]
    res = resume(tmp_path, doc, *sets)
    assert res.exit_code == 2 and res.ticks == 0
    assert expect in res.stop_reason and str(tmp_path / "state.json") in res.stop_reason


def test_on_invalid_fresh_starts_fresh_and_says_why(saved, tmp_path):
    _, doc = saved
    res = resume(tmp_path, {**doc, "sha256": "0" * 64}, "state.on_invalid='fresh'",
                 "open_loop.until_s=2")
    assert res.exit_code == 0 and res.ticks == 501
    (ev,) = [e for e in res.events if e.code == "state_refused"]
    assert "checksum" in ev.message and 'on_invalid = "fresh"' in ev.message
    assert not any(e.code == "resumed" for e in res.events)


def test_no_state_file_yet_is_a_fresh_start_said_in_an_event(tmp_path):
    """The service's first start: its unit passes --resume, and there is nothing to resume."""
    res = resume(tmp_path, None, "open_loop.until_s=2")
    assert res.exit_code == 0
    (ev,) = [e for e in res.events if e.code == "state_none"]
    assert ev.severity == "info" and "no such file" in ev.message and "starting fresh" in ev.message
