"""Closed loops on the simulated rig, through the daemon's own loop on the virtual clock."""

from pathlib import Path

import pytest

from rigd import build
from rigd.config import load
from rigd.loop import Loop
from rigd.run import execute
from rigd.summary import summarise

ROOT = Path(__file__).resolve().parents[1]
TABLE3 = ROOT / "config" / "paper-table3.toml"
KINDS = ["ablsmc", "asmc", "dobsmc35", "dobsmc36", "ndosmc"]


@pytest.mark.parametrize("kind", KINDS)
def test_each_controller_tracks_the_table3_scenario(kind):
    """Stated bound: ss_eRMS over 10-150 s below 0.15 cm (the paper reports 0.069-0.077 cm)."""
    cfg = load(TABLE3, [f"controller.kind={kind}", "loop.rate_hz=200"])
    _, res = execute(cfg, progress=False, handle_signals=False)
    s = summarise(cfg, res)
    assert s["ticks"] == 150 * 200 + 1 and res.exit_code == 0
    t = s["tanks"][0]
    assert t["ss_erms"] < 0.15
    assert 150.0 < t["u_norm2"] < 1000.0 and t["samples"] == 1501


def test_plant_and_model_coincide_in_the_simulation_scenario():
    """(77): plant = nominal model, so xhat = x and dhat estimates d1 of (79) alone."""
    cfg = load(TABLE3, ["rig.duration_s=80"])
    drv, law = build.driver(cfg), build.law(cfg)
    drv.open()
    loop = Loop(drv, law, build.references(cfg), build.clock(cfg), cfg.rig.duration_s,
                1.0 / cfg.loop.rate_hz, build.tank_stats(cfg))
    loop.run()
    plant = drv.plant
    # law.xhat is xhat(t_k) at the last tick; the plant stands at the same instant
    assert law.xhat[0] == pytest.approx(plant.h[0], abs=1e-9)
    d1 = plant.true_output(plant.t)[0] - plant.h[0]
    assert d1 != 0.0 and law.dhat[0] == pytest.approx(d1, abs=0.01)


def test_two_tanks_with_a_physical_orifice_track_both_references():
    """Stated bound: real-time scenario (80)-(81), orifice coupling: tank 1 ss_eRMS < 0.8 cm
    (square-wave steps saturate the pumps), tank 2 < 0.2 cm, both over 40-900 s."""
    cfg = load(None, ["driver.coupling.mode=orifice"])
    _, res = execute(cfg, progress=False, handle_signals=False)
    t1, t2 = summarise(cfg, res)["tanks"]
    assert t1["ss_erms"] < 0.8 and t2["ss_erms"] < 0.2


def test_paper_paths_make_tank2_reference_unreachable():
    """With (75)-(76) as output disturbances, d2 -> 2.47 u1 ~ 7 cm > yr2 = 5 cm once tank 1 is
    at 10 cm: pump 2 can only sit at 0 V. This is the model's, not the controller's, limit."""
    cfg = load(None, ["rig.duration_s=400"])
    drv, law = build.driver(cfg), build.law(cfg)
    drv.open()
    loop = Loop(drv, law, build.references(cfg), build.clock(cfg), cfg.rig.duration_s,
                1.0 / cfg.loop.rate_hz, build.tank_stats(cfg))
    loop.run()
    assert drv.plant.c[1] > 5.0 and law.u[1] == 0.0


def test_simulation_is_deterministic_for_a_seed():
    sets = ["rig.duration_s=60", "driver.tanks=[{noise_std=0.05}, {noise_std=0.05}]"]
    a = summarise(load(None, sets), execute(load(None, sets), progress=False,
                                            handle_signals=False)[1])
    b = summarise(load(None, sets), execute(load(None, sets), progress=False,
                                            handle_signals=False)[1])
    c_sets = sets + ["driver.seed=7"]
    c = summarise(load(None, c_sets), execute(load(None, c_sets), progress=False,
                                              handle_signals=False)[1])
    assert a["tanks"] == b["tanks"]
    assert a["tanks"] != c["tanks"]
