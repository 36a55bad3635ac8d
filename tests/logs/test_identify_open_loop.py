"""A step test or an identification run is one config: config/sim-identify.toml drives both
pumps with seeded PRBS voltages (the open_loop law), and `rigd identify` on its log recovers
the simulated rig's k within 1 %."""

import json
from pathlib import Path

import pytest

from rigd.cli import main

ROOT = Path(__file__).resolve().parents[2]
TRUTH = {"k1": -0.16, "k2": 0.21, "k3": -0.19, "k4": 0.18}  # the sim's, not the model's


def test_a_prbs_run_identifies_the_sims_k_within_one_percent(tmp_path, capsys):
    log = tmp_path / "id.mcap"
    sets = ["driver.tanks=[{k_odd=-0.16, k_even=0.21}, {k_odd=-0.19, k_even=0.18}]",
            "rig.duration_s=300"]
    args = ["--config", str(ROOT / "config" / "sim-identify.toml"), "--log", str(log), "--json"]
    assert main([*args, *[a for s in sets for a in ("--set", s)]]) == 0
    run = json.loads(capsys.readouterr().out)
    assert run["controller"] == "open_loop" and run["exit_code"] == 0
    assert main(["identify", str(log), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    for t, (odd, even) in zip(r["tanks"], (("k1", "k2"), ("k3", "k4"))):
        for fit in (t["estimator"]["k"], t["least_squares"]["k"]):
            assert fit == pytest.approx([TRUTH[odd], TRUTH[even]], rel=0.01)
        assert t["estimator"]["converged"]
