"""Bad input everywhere: fuzzed configs never give a traceback and never touch a driver."""

import tomllib

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rigd import cli
from rigd.config import Config, ConfigError, dump, load

DEFAULT = tomllib.loads(dump(Config()))


def _paths(node, prefix=()):
    """Every key path of the default config, tables and leaves."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, prefix + (i,))
    return out


PATHS = _paths(DEFAULT)
scalars = st.one_of(
    st.integers(min_value=-2**63, max_value=2**63 - 1), st.floats(allow_nan=True),
    st.booleans(), st.text(max_size=12),
    st.sampled_from(["sim", "serial", "modbus", "can", "ablsmc", "wall", "virtual", "hold",
                     "stop", "sensor1", "pump2", "link", "off", "stuck", "leak", "eq80"]))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6)


def _set(raw, path, value, delete=False):
    node = raw
    for p in path[:-1]:
        node = node[p]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value


@st.composite
def mutated_configs(draw):
    raw = tomllib.loads(tomli_w.dumps(DEFAULT))
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(raw)
        path = draw(st.sampled_from(paths)) if paths else ("rig",)
        op = draw(st.sampled_from(["set", "set", "delete", "unknown"]))
        try:
            if op == "delete":
                _set(raw, path, None, delete=True)
            elif op == "unknown":
                _set(raw, path[:-1] + (draw(st.text(min_size=1, max_size=8)),), draw(values))
            else:
                _set(raw, path, draw(values))
        except (KeyError, IndexError, TypeError):
            pass  # the path went away with an earlier mutation
    return raw


def _write(tmp_path, raw):
    p = tmp_path / "fuzz.toml"
    try:
        p.write_text(tomli_w.dumps(raw))
    except (TypeError, ValueError):
        return None  # not expressible in TOML (e.g. a NUL in a key)
    return p


FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


@FUZZ
@given(raw=mutated_configs())
def test_fuzzed_config_validates_or_gives_config_error(raw, tmp_path, no_driver, capsys):
    p = _write(tmp_path, raw)
    if p is None:
        return
    try:
        load(p)
        valid = True
    except ConfigError as exc:
        valid = False
        assert str(p) in str(exc)  # the error names the file
    if not valid:  # the daemon says so, exits 2 and builds no driver
        assert cli.main(["run", "--config", str(p)]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and "config error" in err
    else:
        assert cli.main(["check", "--config", str(p)]) == 0
        capsys.readouterr()


@FUZZ
@given(text=st.text(max_size=200))
def test_random_text_as_a_config_file(text, tmp_path, no_driver, capsys):
    p = tmp_path / "junk.toml"
    p.write_text(text, encoding="utf-8")
    try:
        load(p)
    except ConfigError:
        assert cli.main(["run", "--config", str(p)]) == 2
        assert "Traceback" not in capsys.readouterr().err


@FUZZ
@given(sets=st.lists(st.text(max_size=30), min_size=1, max_size=3))
def test_random_set_overrides(sets, no_driver, capsys):
    args = ["run"]
    for s in sets:
        args += ["--set", s]
    try:
        load(None, sets)
        return  # a valid override would run the rig: not what this test is about
    except ConfigError:
        pass
    assert cli.main(args) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_binary_config_file_is_a_config_error(tmp_path, no_driver, capsys):
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00garbage\x89PNG")
    assert cli.main(["run", "--config", str(p)]) == 2
    err = capsys.readouterr().err
    assert f"{p}: cannot read" in err and "Traceback" not in err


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
