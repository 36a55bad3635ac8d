"""Config: every error names the file, the field path and what was expected; no driver touched."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from rigd.config import ConfigError, dump, load

ROOT = Path(__file__).resolve().parents[2]


def _err(tmp_path, text, sets=None):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as ei:
        load(p, sets)
    return str(ei.value)


def test_shipped_configs_validate_and_sim_toml_is_the_default():
    for name in ("sim.toml", "paper-table3.toml"):
        load(ROOT / "config" / name)
    assert dump(load(ROOT / "config" / "sim.toml")) == dump(load(None))


def test_unknown_key_is_named_with_its_path(tmp_path):
    msg = _err(tmp_path, "[loop]\nrate_hz = 100\nrat_hz = 5\n")
    assert "bad.toml" in msg and "loop.rat_hz" in msg and "unknown key" in msg


def test_wrong_type_and_range(tmp_path):
    msg = _err(tmp_path, '[loop]\nrate_hz = "fast"\n')
    assert "loop.rate_hz" in msg and "'fast'" in msg
    msg = _err(tmp_path, "[controller]\nkind = \"asmc\"\n[controller.asmc]\nC = -1\n")
    assert "controller.asmc.C" in msg and "greater than or equal to 0.000001" in msg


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


# --- types: strict, so a bool is not a number and a float is not an int -----------------------

@pytest.mark.parametrize("assignment, field, got", [
    ("rig.tanks=true", "rig.tanks", "True"), ("rig.tanks=1.5", "rig.tanks", "1.5"),
    ("rig.tanks=1.0", "rig.tanks", "1.0"), ('rig.tanks="2"', "rig.tanks", "'2'"),
    ("loop.rate_hz=true", "loop.rate_hz", "True"), ('loop.rate_hz="100"', "loop.rate_hz", "'100'"),
    ("loop.priority=1.0", "loop.priority", "1.0"), ("log.queue_mb=false", "log.queue_mb",
                                                     "False"),
    ("loop.mlock=1", "loop.mlock", "1"), ("log.path=5", "log.path", "5"),
    ("metrics.window_s=[true, 5.0]", "metrics.window_s[0]", "True"),
    ("controller.ablsmc.per_tank=0", "controller.ablsmc.per_tank", "0"),
])
def test_a_value_of_the_wrong_type_is_an_error_naming_the_field(assignment, field, got):
    with pytest.raises(ConfigError) as ei:
        load(None, [assignment])
    assert str(ei.value).startswith(f"--set {assignment}: {field}: ")
    assert f"(got {got})" in str(ei.value)


def test_toml_integers_stay_valid_for_float_fields(tmp_path):
    p = tmp_path / "ints.toml"
    p.write_text("[rig]\nduration_s = 100\n[loop]\nrate_hz = 200\n[metrics]\n"
                 "window_s = [10, 90]\n")
    cfg = load(p)
    assert cfg.loop.rate_hz == 200.0 and type(cfg.loop.rate_hz) is float
    assert cfg.metrics.window_s == (10.0, 90.0) and cfg.rig.duration_s == 100.0


def test_driver_literal_ints_refuse_bools_and_floats(tmp_path):
    for bad in ("stopbits = true", "bytesize = 8.0"):
        msg = _err(tmp_path, f'[driver]\nkind = "modbus"\nhost = "127.0.0.1"\n{bad}\n')
        assert f"driver.{bad.split()[0]}: Input should be a valid integer" in msg
    msg = _err(tmp_path, '[driver]\nkind = "modbus"\nhost = "127.0.0.1"\n'
                         'levels = [{ address = 0, fc = true }, { address = 1 }]\n')
    assert "driver.levels[0].fc: Input should be a valid integer (got True)" in msg


# --- bounds: no value can stall the loop, exhaust memory or overflow ----------------------------

@pytest.mark.parametrize("assignment, field", [
    ("rig.duration_s=1e308", "rig.duration_s"), ("safety.ramp_down_s=1e6", "safety.ramp_down_s"),
    ("driver.max_step_s=1e-300", "driver.max_step_s"), ("loop.rate_hz=1e-300", "loop.rate_hz"),
    ("loop.speed=1e-300", "loop.speed"), ("loop.spin_us=1e300", "loop.spin_us"),
    ("loop.timer_slack_ns=1000000000000", "loop.timer_slack_ns"),
    ("loop.cpus=[100000]", "loop.cpus[0]"), ("loop.device_timeout_s=1e9", "loop.device_timeout_s"),
    ("log.queue_mb=1e9", "log.queue_mb"), ("rerun.rate_hz=1e-320", "rerun.rate_hz"),
    ("metrics.sample_s=1e-300", "metrics.sample_s"), ("open_loop.until_s=1e300", "open_loop.until_s"),
    ("safety.watchdog_s=1e300", "safety.watchdog_s"), ("safety.bad_samples=10000000", "safety.bad_samples"),
    ('reference.tank1={kind="sine", amplitude=1.0, omega=1e308}', "reference.tank1.omega"),
    ('reference.tank1={kind="constant", value=1e300}', "reference.tank1.value"),
    ('driver.faults=[{target="sensor1", kind="delayed", at_s=1.0, delay_s=1e9}]',
     "driver.faults[0].delay_s"),
    ("controller.ablsmc.beta_max=1e300", "controller.ablsmc.beta_max"),
    ("driver.seed=-1", "driver.seed"),
])
def test_an_unbounded_value_is_refused_naming_the_field(assignment, field):
    with pytest.raises(ConfigError) as ei:
        load(None, [assignment])
    assert str(ei.value).startswith(f"--set {assignment}: {field}: "), str(ei.value)


def test_duration_flag_is_bounded_before_any_driver(no_driver, capsys):
    from rigd import cli

    assert cli.main(["--duration", "1e308", "--config", str(ROOT / "config" / "sim.toml")]) == 2
    err = capsys.readouterr().err
    assert ("--duration 1e308: rig.duration_s: must be a finite number of seconds > 0 and "
            '<= 31622400 (a year), or "forever"') in err
    assert "Traceback" not in err


# --- files: a regular file of bounded size, nothing else ----------------------------------------

def test_fifo_device_and_directory_are_refused_without_blocking(tmp_path):
    import os

    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # opening it for reading would block until a writer came
    for path, what in ((fifo, "a FIFO"), (Path("/dev/zero"), "a character device"),
                       (tmp_path, "a directory")):
        with pytest.raises(ConfigError, match=f"{path}: is {what}, not a config file"):
            load(path)


def test_a_file_larger_than_the_cap_is_refused(tmp_path):
    from rigd.config.loader import MAX_BYTES

    p = tmp_path / "big.toml"
    p.write_text("# " + "x" * MAX_BYTES + "\n")
    with pytest.raises(ConfigError, match="larger than"):
        load(p)


def test_deep_nesting_is_a_config_error_not_a_recursion_error(tmp_path):
    deep = "[" * 5000 + "]" * 5000
    with pytest.raises(ConfigError, match=r"--set controller.kind=\[\[.*nested too deeply"):
        load(None, [f"controller.kind={deep}"])
    with pytest.raises(ConfigError, match="nested deeper than 16"):
        load(None, ["controller.kind=" + "[" * 40 + "]" * 40])
    p = tmp_path / "deep.toml"
    p.write_text(f"x = {deep}\n")
    with pytest.raises(ConfigError, match="deep.toml: not valid TOML: nested too deeply"):
        load(p)


def test_unhashable_kinds_are_config_errors():
    for assignment in ("controller.kind=[1]", "driver.kind=[1]", "reference.tank1={kind=[1]}",
                       "controller={kind={a=1}}", "driver.tanks=[{disturbance={kind=[1]}}]"):
        with pytest.raises(ConfigError, match=f"^--set {re.escape(assignment)}: "):
            load(None, [assignment])


# --- --set reaches array elements ---------------------------------------------------------------

LAB = ROOT / "config" / "lab.toml"
HOST = 'driver.host="127.0.0.1"'


def test_set_reaches_one_element_of_an_array_of_tables():
    cfg = load(LAB, [HOST, "driver.levels[0].gain=0.0005", "driver.pumps[1].hi=10.0"])
    assert cfg.driver.levels[0].gain == 0.0005 and cfg.driver.levels[1].gain == 0.000457771
    assert cfg.driver.pumps[1].hi == 10.0 and cfg.driver.pumps[0].hi == 12.0
    assert load(None, ["model.x0[1]=4.0"]).model.x0 == [0.0, 4.0]


def test_set_reaches_an_array_the_file_leaves_at_its_default():
    cfg = load(None, ["driver.tanks[1].h0=5.0"])  # no file: the sim's two default tanks
    assert [t.h0 for t in cfg.driver.tanks] == [0.0, 5.0]
    assert cfg.driver.tanks[0] == load(None).driver.tanks[0]
    cfg = load(None, ['driver.faults[0]={target="sensor1", kind="off", at_s=2.0}',
                      "driver.faults[0].for_s=1.5"])  # index len(array) appends
    assert (cfg.driver.faults[0].at_s, cfg.driver.faults[0].for_s) == (2.0, 1.5)


@pytest.mark.parametrize("assignment, message", [
    ("driver.tanks[3].h0=1.0", "driver.tanks has 2 element(s); index 2 appends one"),
    ("driver.coupling[0].mode=off", "driver.coupling is not an array"),
    ("rig.tanks.x=1", "rig.tanks is a value, not a table"),
    ("driver.tanks[x]=1", "expected KEY.PATH=VALUE"),
    ("=1", "expected KEY.PATH=VALUE"),
])
def test_set_path_errors_name_the_set(assignment, message):
    with pytest.raises(ConfigError) as ei:
        load(ROOT / "config" / "sim.toml", [assignment])
    assert str(ei.value).startswith(f"--set {assignment}: ") and message in str(ei.value)


def test_an_error_names_the_set_that_caused_it_and_the_file_otherwise(tmp_path):
    p = tmp_path / "f.toml"
    p.write_text("[loop]\nrate_hz = -1\n")
    msg = str(pytest.raises(ConfigError, load, p, ["pumps.u_min=20"]).value).splitlines()
    assert f"{p} (with --set pumps.u_min=20): loop.rate_hz: Input should be greater than or " \
           f"equal to 1 (got -1)" in msg
    assert "--set pumps.u_min=20: pumps.u_max: must be above u_min (20.0), got 12.0" in msg


def test_a_set_inside_a_refused_field_is_named(tmp_path):
    """metrics.window_s is checked whole; a --set of one of its items is what made it wrong."""
    msg = str(pytest.raises(ConfigError, load, ROOT / "config" / "sim.toml",
                            ["metrics.window_s[0]=65535"]).value)
    assert msg.startswith("--set metrics.window_s[0]=65535: metrics.window_s: must be [start, end]")


# --- safety off only with the sim, or an explicit flag ------------------------------------------

@pytest.mark.parametrize("name", ["hil-serial", "hil-modbus-tcp", "hil-modbus-rtu", "hil-can"])
def test_safety_off_is_refused_with_every_hardware_driver(name, no_driver, capsys):
    from rigd import cli

    config = str(ROOT / "config" / f"{name}.toml")
    with pytest.raises(ConfigError, match=r"--set safety.enabled=false: safety.enabled: false is "
                                          r"refused with driver.kind = "):
        load(config, ["safety.enabled=false"])
    assert cli.main(["check", "--config", config, "--set", "safety.enabled=false"]) == 2
    assert cli.UNSUPERVISED_FLAG in capsys.readouterr().err  # the error names the way out
    assert cli.main(["check", "--config", config, "--set", "safety.enabled=false",
                     cli.UNSUPERVISED_FLAG]) == 0
    assert 'enabled = false' in capsys.readouterr().out
    assert not load(None, ["safety.enabled=false"]).safety.enabled  # the sim needs no flag


def test_the_unsupervised_flag_cannot_be_abbreviated(capsys):
    from rigd import cli

    assert cli.main(["check", "--allow-unsup"]) == 2
    assert "unrecognized arguments" in capsys.readouterr().err


# --- addresses: nothing the user has not chosen -------------------------------------------------

def test_lab_template_is_a_config_error_until_its_address_is_filled_in():
    with pytest.raises(ConfigError, match=r"lab.toml: driver.host: required with transport = "
                                          r"'tcp'"):
        load(LAB)
    assert load(LAB, [HOST]).driver.host == "127.0.0.1"
    assert "192.168" not in LAB.read_text().split("[driver]")[1]


@pytest.mark.parametrize("kind, key", [("serial", "driver.port"), ("modbus", "driver.host"),
                                       ("can", "driver.channel")])
def test_no_driver_default_reaches_a_device_or_address(kind, key):
    with pytest.raises(ConfigError, match=f"--set driver.kind={kind}: {key}: "):
        load(None, [f"driver.kind={kind}"])
    with pytest.raises(ConfigError, match="driver.serial_port: required with transport = 'rtu'"):
        load(None, ["driver.kind=modbus", "driver.transport=rtu"])


# --- the command line ---------------------------------------------------------------------------

def test_an_unknown_command_is_an_error_not_a_run(capsys):
    from rigd import cli

    assert cli.main(["nosuch", "--help"]) == 2
    out, err = capsys.readouterr()
    assert "invalid choice: 'nosuch'" in err and "rigd run" not in out


def test_switching_the_law_on_the_cli_takes_that_laws_table_2_gains(capsys):
    """Regression: --set controller.kind=asmc on sim.toml (which spells out ABLSMC's C = 30.5,
    w = 0.15) runs ASMC with Table 2's C = 0.1, w = 1.1."""
    import tomllib

    from rigd import cli

    assert cli.main(["check", "--config", str(ROOT / "config" / "sim.toml"),
                     "--set", "controller.kind=asmc"]) == 0
    shown = tomllib.loads(capsys.readouterr().out)["controller"]
    assert shown["kind"] == "asmc" and (shown["asmc"]["C"], shown["asmc"]["w"]) == (0.1, 1.1)
    assert shown["ablsmc"]["C"] == 30.5  # the file's table is kept, and unused


def test_binary_config_file_is_a_config_error(tmp_path, no_driver, capsys):
    from rigd import cli

    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00garbage\x89PNG")
    assert cli.main(["run", "--config", str(p)]) == 2
    err = capsys.readouterr().err
    assert f"{p}: cannot read: not UTF-8" in err and "Traceback" not in err


@pytest.mark.parametrize("assignment, field", [
    ("pumps.u_max=nan", "pumps.u_max"), ("rig.duration_s=inf", "rig.duration_s"),
    ('reference.tank1={kind="constant", value=nan}', "reference.tank1.value"),
    ("safety.level_high=nan", "safety.level_high"), ("driver.h_max=-inf", "driver.h_max"),
    ('driver.faults=[{target="sensor1", kind="off", at_s=nan}]', "driver.faults[0].at_s"),
])
def test_nan_and_inf_are_config_errors(assignment, field):
    with pytest.raises(ConfigError, match="finite number") as e:
        load(None, [assignment])
    assert f": {field}:" in str(e.value)
