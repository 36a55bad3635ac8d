"""A switch from ABLSMC to PI and back in the middle of a run keeps the pump command continuous
within the stated bound (rigd/api/transfer.py, docs/operation.md), checked against the MCAP log:

- at the switch tick the command is the last applied one (step 0);
- on each tick of the blend, the step of u exceeds the laws' own largest step elsewhere in the
  run by at most (u_max - u_min) dt / blend_s.

The same run with blend_s = 0 (a hard switch) steps by volts where PI hands back to ABLSMC
while tank 1 tracks a sine: the bound is not met by accident."""

import numpy as np
import pytest

from rigd.config import load
from rigd.run import execute
from rigd.logs.parts import read_log

from support.api_daemon import at

RUN = """
[rig]
duration_s = 120.0
[reference]
tank1 = { kind = "sine", offset = 10.0, amplitude = 2.0, omega = 0.2 }
tank2 = { kind = "constant", value = 8.0 }
[open_loop]
until_s = 0.0
[[commands]]
at_s = 60.0
method = "switch_controller"
params = { kind = "pi" }
[[commands]]
at_s = 90.0
method = "switch_controller"
params = { kind = "ablsmc" }
"""
BLEND_S, DT, SPAN_V = 2.0, 0.01, 12.0  # [api] blend_s, 100 Hz, pumps 0..12 V


def _log(tmp_path, blend_s):
    cfg = tmp_path / "switch.toml"
    cfg.write_text(RUN)
    path = tmp_path / f"blend{blend_s}.mcap"
    _, res = execute(load(cfg, [f"log.path='{path}'", f"api.blend_s={blend_s}"]),
                     progress=False, handle_signals=False)
    assert res.exit_code == 0, res.stop_reason
    return read_log(path)


def _switch_ticks(log):
    return [at(log, e[0]) for e in log.events if e[2] == "cmd_switch_controller"]


def _own_steps(log, ticks, tank):
    """|du| per tick after the start-up transient, outside the switch windows and the run's
    last tick (the loop's own 0 V)."""
    s = log.samples
    du = np.abs(np.diff(s[f"u{tank}"]))  # du[i - 1] is the step into tick i
    keep = s["t"][1:] >= 20.0
    assert s[f"u{tank}"][-1] == 0.0
    keep[-1] = False
    for i in ticks:
        keep[i - 1:i + int(BLEND_S / DT) + 1] = False
    return du, du[keep].max()


@pytest.fixture(scope="module")
def blended(tmp_path_factory):
    return _log(tmp_path_factory.mktemp("blend"), BLEND_S)


@pytest.mark.parametrize("tank", [1, 2])
def test_switches_both_ways_keep_u_within_the_bound(blended, tank):
    log = blended
    ticks = _switch_ticks(log)
    assert len(ticks) == 2 and [log.samples["t"][i] for i in ticks] == pytest.approx([60, 90])
    assert np.isfinite(log.samples["integral1"][ticks[0]])  # PI ran between them
    assert np.isfinite(log.samples["beta"][ticks[1]])
    du, own = _own_steps(log, ticks, tank)
    bound = own + SPAN_V * DT / BLEND_S
    for i in ticks:
        assert du[i - 1] < 1e-9  # the switch tick: the last applied command
        window = du[i - 1:i + int(BLEND_S / DT) + 1]
        assert window.max() <= bound, (tank, log.samples["t"][i], window.max(), bound)


def test_a_hard_switch_breaks_the_bound(blended, tmp_path):
    hard = _log(tmp_path, 0.0)
    ticks = _switch_ticks(hard)
    du, _ = _own_steps(hard, ticks, 1)
    _, own = _own_steps(blended, _switch_ticks(blended), 1)
    assert du[ticks[1] - 1] > 10 * (own + SPAN_V * DT / BLEND_S)  # PI -> ABLSMC: volts


def test_the_laws_state_is_kept_across_the_round_trip(blended):
    """ABLSMC comes back with the beta it had learnt, not beta0 (it paused while PI ran)."""
    s = blended.samples
    first, back = _switch_ticks(blended)
    assert s["beta"][back] == pytest.approx(s["beta"][first - 1], rel=1e-6)
    assert s["beta"][first - 1] != 0.5
