"""rigd replay LOG --as KIND: the plant identified from an ABLSMC log of the simulated rig and
the disturbance reconstructed from it; ASMC and PI against them come within 5 % of direct runs
on the same plant with the same disturbance, and the logged law against them reproduces the
log. Real processes, a real MCAP log."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RUN = ["--config", str(ROOT / "config" / "sim.toml"), "--duration", "300",
       "--set", "metrics.window_s=[40.0, 300.0]"]


def _rigd(args, cwd):
    p = subprocess.run([sys.executable, "-m", "rigd", *args], capture_output=True, text=True,
                       cwd=cwd, timeout=300, env=os.environ)
    assert p.returncode == 0, p.stderr
    return p


@pytest.fixture(scope="module")
def ablsmc_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("cf")
    _rigd([*RUN, "--log", str(d / "ablsmc.mcap"), "--json"], d)
    return d / "ablsmc.mcap"


@pytest.mark.parametrize("kind", ["asmc", "pi"])
def test_replay_as_comes_within_5_percent_of_a_direct_run(ablsmc_log, kind):
    cf = json.loads(_rigd(["replay", str(ablsmc_log), "--as", kind, "--json"],
                          ablsmc_log.parent).stdout)
    direct = json.loads(_rigd([*RUN, "--set", f"controller.kind={kind}", "--no-log", "--json"],
                              ablsmc_log.parent).stdout)
    assert cf["counterfactual"]["controller"] == kind and cf["logged"]["controller"] == "ablsmc"
    assert cf["plant"]["window_s"] == [0.0, 179.0]  # before the simulated valve opens
    for k, true in zip(cf["plant"]["k_odd"] + cf["plant"]["k_even"], [-0.1795] * 2 + [0.1944] * 2):
        assert abs(k / true - 1) < 0.01  # identified, not read from the config
    for got, want in zip(cf["counterfactual"]["tanks"], direct["tanks"]):
        for m in ("u_norm2", "ss_erms"):
            assert abs(got[m] / want[m] - 1) < 0.05, (kind, m, got[m], want[m])
    for got, want in zip(cf["check"]["tanks"], cf["logged"]["tanks"]):  # the reconstruction
        for m in ("u_norm2", "ss_erms"):
            assert abs(got[m] / want[m] - 1) < 1e-6


def test_replay_as_prints_both_runs_side_by_side_and_refuses_misuse(ablsmc_log):
    p = _rigd(["replay", str(ablsmc_log), "--as", "asmc", "--disturbance", "dhat"],
              ablsmc_log.parent)
    rows = [ln for ln in p.stdout.splitlines() if ln.startswith("| ")]
    assert [r.split(" | ")[1] for r in rows[1:]] == ["ablsmc", "ablsmc", "asmc"]
    assert "d = the logged DO estimate dhat" in p.stdout and "the log's nominal model" in p.stdout
    for args, says in ((["--as", "open_loop"], "not a closed-loop law"),
                       (["--as", "asmc", "--set", "controller.asmc.C=-1"], "controller.asmc.C"),
                       (["--as", "asmc", "--fit-window", "5", "1"], "T0 < T1"),
                       (["--as", "asmc", "--fit-window", "0", "0.05"], "too few")):
        bad = subprocess.run([sys.executable, "-m", "rigd", "replay", str(ablsmc_log), *args],
                             capture_output=True, text=True, timeout=300)
        assert bad.returncode == 2 and says in bad.stderr and "Traceback" not in bad.stderr, \
            bad.stderr
