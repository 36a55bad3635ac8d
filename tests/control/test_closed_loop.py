"""Closed loops on the simulated rig, through the daemon's own loop on the virtual clock."""

from pathlib import Path

import pytest

from rigd.config import load
from rigd.control import controllers
from rigd.run import execute
from rigd.summary import summarise

ROOT = Path(__file__).resolve().parents[2]
TABLE3 = ROOT / "config" / "paper-table3.toml"
KINDS = controllers.tracking()


@pytest.mark.parametrize("kind", KINDS)
def test_each_controller_tracks_the_table3_scenario(kind):
    """Stated bound: ss_eRMS over 10-150 s below 0.15 cm (the paper reports 0.069-0.077 cm);
    0.3 cm for PI, which has no disturbance feed-forward to meet (79)'s steps with."""
    cfg = load(TABLE3, [f"controller.kind={kind}", "loop.rate_hz=200", "log.enabled=false"])
    _, res = execute(cfg, progress=False, handle_signals=False)
    s = summarise(cfg, res)
    assert s["ticks"] == 150 * 200 + 1 and res.exit_code == 0
    t = s["tanks"][0]
    assert t["ss_erms"] < (0.3 if kind == "pi" else 0.15)
    assert 100.0 < t["u_norm2"] < 1000.0 and t["samples"] == 1501


def _summary(sets):
    """The run's live summary; no log (what is tested here is the loop, not its log, and on a
    loaded machine the log's writer process would set the pace of a virtual-clock run)."""
    cfg = load(None, [*sets, "log.enabled=false"])
    return summarise(cfg, execute(cfg, progress=False, handle_signals=False)[1])


def test_plant_and_model_coincide_in_the_simulation_scenario(make_loop):
    """(77): plant = nominal model, so xhat = x and dhat estimates d1 of (79) alone."""
    loop = make_loop(load(TABLE3, ["rig.duration_s=80"]))
    loop.run()
    plant, law = loop.driver.plant, loop.law
    # law.xhat is xhat(t_k) at the last tick; the plant stands at the same instant
    assert law.xhat[0] == pytest.approx(plant.h[0], abs=1e-9)
    d1 = plant.true_output(plant.t)[0] - plant.h[0]
    assert d1 != 0.0 and law.dhat[0] == pytest.approx(d1, abs=0.01)


@pytest.mark.parametrize("kind", KINDS)
def test_the_default_job_tracks_both_tanks(kind):
    """Stated bounds, the default job (80)-(81) on the calibrated orifice, over 40-900 s: tank 1
    ss_eRMS < 0.8 cm (square-wave steps saturate the pumps); tank 2 < 0.25 cm for the default
    law (ABLSMC), and for every law, PI included, < 0.3 cm (the paper's real rig: 0.16-0.36)."""
    t1, t2 = _summary([f"controller.kind={kind}"])["tanks"]
    assert t1["ss_erms"] < 0.8 and t2["ss_erms"] < (0.25 if kind == "ablsmc" else 0.3)


def test_paper_paths_make_tank2_reference_unreachable(make_loop):
    """With (75)-(76) as output disturbances, d2 -> 2.47 u1 ~ 7 cm > yr2 = 5 cm once tank 1 is
    at 10 cm: pump 2 can only sit at 0 V. This is the model's, not the controller's, limit."""
    loop = make_loop(load(ROOT / "config" / "sim-paths.toml", ["rig.duration_s=400"]))
    loop.run()
    assert loop.driver.plant.c[1] > 5.0 and loop.law.u[1] == 0.0


def test_simulation_is_deterministic_for_a_seed():
    sets = ["rig.duration_s=60", "driver.tanks=[{noise_std=0.05}, {noise_std=0.05}]"]
    a, b, c = _summary(sets), _summary(sets), _summary(sets + ["driver.seed=7"])
    assert a["tanks"] == b["tanks"]
    assert a["tanks"] != c["tanks"]
