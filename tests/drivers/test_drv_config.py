"""Driver selection and config: kinds, shipped configs, clear errors, lazy heavy imports,
third-party drivers by entry point, `rigd emulate` refusals."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rigd.drivers import driver_class
from rigd.cli import main
from rigd.config import ConfigError, load

from support.fakes import echo_driver, plugin_dist

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["hil-serial", "hil-modbus-tcp", "hil-modbus-rtu", "hil-can",
                                  "lab"])
def test_shipped_configs_validate(name):
    fill = ['driver.host="127.0.0.1"'] if name == "lab" else []  # the template's one blank
    cfg = load(ROOT / "config" / f"{name}.toml", fill)
    assert driver_class(cfg.driver.kind).kind == cfg.driver.kind


def test_lab_config_is_a_complete_modbus_example():
    cfg = load(ROOT / "config" / "lab.toml", ['driver.host="127.0.0.1"'])
    d = cfg.driver
    assert d.kind == "modbus" and d.transport == "tcp" and d.port == 502
    assert [(p.fc, p.address) for p in d.levels] == [(3, 0), (3, 1)]  # 40001, 40002
    assert [(p.fc, p.address) for p in d.pumps] == [(16, 10), (16, 11)]  # 40011, 40012
    assert all(p.hi <= 12.0 for p in d.pumps)
    text = (ROOT / "config" / "lab.toml").read_text()
    assert "ADAM-6024" in text


def test_too_few_channels_is_a_config_error_naming_the_file(tmp_path):
    f = tmp_path / "one.toml"
    f.write_text('[driver]\nkind = "serial"\nport = "/dev/null"\nlevels = [{ gain = 0.1 }]\n')
    with pytest.raises(ConfigError, match=r"one.toml: .*1 level and 2 pump channel\(s\), "
                                          r"rig.tanks is 2"):
        load(f)


def test_bad_point_names_its_path(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[driver]\nkind = "modbus"\nhost = "127.0.0.1"\n'
                 'levels = [{ address = 0 }, { address = 1, type = "int64" }]\n')
    with pytest.raises(ConfigError, match=r"bad.toml: driver.levels\[1\].type"):
        load(f)


def test_help_and_check_do_not_import_the_protocol_libraries():
    code = ("import sys; from rigd.cli import main; "
            "main(['check', '--config', 'config/hil-modbus-tcp.toml']); "
            "main(['check', '--config', 'config/hil-can.toml']); "
            "print(sorted(m for m in ('serial', 'pymodbus', 'can') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.stdout.strip().endswith("[]"), out.stdout + out.stderr


def test_unknown_driver_kind_lists_the_known_ones():
    from rigd.drivers.base import DriverError

    with pytest.raises(DriverError, match="can, modbus, serial, sim"):
        driver_class("nope")


def test_third_party_driver_found_by_entry_point(tmp_path):
    """A real installed-style distribution (dist-info with entry_points.txt) on sys.path of a
    child process: nothing is installed into the venv."""
    plugin_dist(tmp_path, "rigd_fake_daq", "FakeDaq", """
        from rigd.drivers.base import Driver, Reading
        class FakeDaq(Driver):
            kind = "fake_daq"
            def __init__(self, config, n_tanks): self.n = n_tanks
            def read(self, t): return Reading(t, [1.0] * self.n)
            def write(self, t, u): pass
            def safe_state(self): pass
    """)
    code = ("from rigd.drivers import driver_class; d = driver_class('fake_daq')(None, 2); "
            "d.open(); print(type(d).__name__, d.read(0.5).levels)")
    env = {"PYTHONPATH": f"{tmp_path}:{ROOT}", "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.stdout.strip() == "FakeDaq [1.0, 1.0]", out.stderr
    assert "fake_daq" not in [e.name for e in __import__("importlib.metadata").metadata
                              .entry_points(group="rigd.drivers")]  # not installed here


def test_emulate_refuses_what_it_cannot_serve(capsys):
    assert main(["emulate", "--config", "config/hil-can.toml"]) == 2
    assert "in_process" in capsys.readouterr().err
    assert main(["emulate", "--config", "config/sim.toml"]) == 2
    assert "no device emulator" in capsys.readouterr().err


def test_third_party_driver_config_is_validated_by_its_own_model(tmp_path):
    """A plugin kind in [driver] resolves through its entry point; its keys are checked by the
    plugin's config_model before anything runs, and the daemon runs against it."""
    echo_driver(tmp_path)
    good = tmp_path / "good.toml"
    good.write_text('[rig]\ntanks = 1\n[open_loop]\nuntil_s = 0\nu = [0]\n'
                    '[driver]\nkind = "echo_daq"\nlevel_cm = 4.0\n')
    bad = tmp_path / "bad.toml"
    bad.write_text('[driver]\nkind = "echo_daq"\nlevel_cm = "high"\n')
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}:{ROOT}"}
    run = [sys.executable, "-m", "rigd", "--duration", "1", "--json", "--no-log", "--config"]
    ok = subprocess.run(run + [str(good)], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["ticks"] == 101
    ko = subprocess.run(run + [str(bad)], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert ko.returncode == 2 and "driver.level_cm" in ko.stderr and "Traceback" not in ko.stderr
