"""Config: every error names the file, the field path and what was expected; no driver touched."""

import subprocess
import sys
from pathlib import Path

import pytest

from rigd.config import ConfigError, dump, load

ROOT = Path(__file__).resolve().parents[1]


def _err(tmp_path, text, sets=None):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as ei:
        load(p, sets)
    return str(ei.value)


def test_shipped_configs_validate_and_sim_toml_is_the_default():
    for name in ("sim.toml", "paper-table3.toml", "lab.toml"):
        load(ROOT / "config" / name)
    assert dump(load(ROOT / "config" / "sim.toml")) == dump(load(None))


def test_unknown_key_is_named_with_its_path(tmp_path):
    msg = _err(tmp_path, "[loop]\nrate_hz = 100\nrat_hz = 5\n")
    assert "bad.toml" in msg and "loop.rat_hz" in msg and "unknown key" in msg


def test_wrong_type_and_range(tmp_path):
    msg = _err(tmp_path, '[loop]\nrate_hz = "fast"\n')
    assert "loop.rate_hz" in msg and "'fast'" in msg
    msg = _err(tmp_path, "[controller]\nkind = \"asmc\"\n[controller.asmc]\nC = -1\n")
    assert "controller.asmc.C" in msg and "greater than 0" in msg


def test_a_flat_gain_says_where_gains_go(tmp_path):
    msg = _err(tmp_path, "[controller]\nkind = \"asmc\"\nC = 1\n")
    assert "controller.C" in msg and "[controller.asmc] C = ..." in msg


def test_unknown_controller_kind_lists_the_known_ones(tmp_path):
    msg = _err(tmp_path, '[controller]\nkind = "pid"\n')
    assert "controller" in msg and "'pid'" in msg and "ablsmc" in msg and "ndosmc" in msg


def test_toml_syntax_error_names_file_and_line(tmp_path):
    msg = _err(tmp_path, "[loop\nrate_hz = 1\n")
    assert "bad.toml" in msg and "not valid TOML" in msg and "line 1" in msg


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load(tmp_path / "nope.toml")


def test_cross_field_checks(tmp_path):
    assert "u_min" in _err(tmp_path, "[pumps]\nu_min = 5\nu_max = 1\n")
    assert "open_loop.u" in _err(tmp_path, "[open_loop]\nu = [1.0]\n")
    assert "window_s" in _err(tmp_path, "[metrics]\nwindow_s = [5.0, 1.0]\n")


def test_set_overrides_are_validated_like_the_file(tmp_path):
    cfg = load(None, ["loop.rate_hz=1000", "controller.kind=dobsmc36", "loop.clock=wall"])
    assert cfg.loop.rate_hz == 1000 and cfg.controller.kind == "dobsmc36"
    assert cfg.controller.gains().lambda_ == 0.9 and cfg.loop.clock == "wall"  # Table 2
    with pytest.raises(ConfigError) as ei:
        load(None, ["loop.rate_hz=-3"])
    assert "--set loop.rate_hz=-3" in str(ei.value) and "loop.rate_hz" in str(ei.value)
    with pytest.raises(ConfigError, match="KEY.PATH=VALUE"):
        load(None, ["loop.rate_hz"])


def test_switching_controller_kind_takes_that_laws_own_gains(tmp_path):
    """A gain two laws share by name (C, w) never moves across: each law has its own table."""
    p = tmp_path / "c.toml"
    p.write_text('[controller]\nkind = "ablsmc"\n[controller.ablsmc]\nC = 12.0\nw = 0.3\n'
                 '[controller.dobsmc35]\nomega = 3.0\n')
    asmc = load(p, ["controller.kind=asmc"]).controller.gains()
    assert (asmc.C, asmc.w) == (0.1, 1.1)  # Table 2's ASMC, not ABLSMC's 12.0 / 0.3
    assert load(p, ["controller.kind=dobsmc35"]).controller.gains().omega == 3.0  # the file's
    assert load(p).controller.gains().C == 12.0


def test_bad_config_gives_exit_2_no_traceback_and_touches_no_driver(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[controller]\nkind = "ablsmc"\n[controller.ablsmc]\nrho1 = -1\n'
                 '[loop]\nclock = "wall"\n')
    r = subprocess.run([sys.executable, "-m", "rigd", "--config", str(p), "--json"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "controller.ablsmc.rho1" in r.stderr and "Traceback" not in r.stderr
    assert r.stdout == ""


def test_a_log_written_before_per_law_tables_still_loads():
    """Older logs kept the active law's gains flat in [controller]; replay migrates them."""
    from rigd.config import from_log

    stored = load(None).model_dump(mode="json", by_alias=True)
    stored["controller"] = {"kind": "asmc", "C": 0.2, "w": 1.1, "delta": 10.15, "beta0": 0.5,
                            "beta_max": 1000.0, "per_tank": False}
    c = from_log(stored).controller
    assert c.kind == "asmc" and c.gains().C == 0.2
