"""Bad input everywhere, fuzzed (hypothesis): mutations of every shipped config, whole random
TOML documents, random text and bytes, random `--set` strings and random command lines. Every
case ends in a valid config or a ConfigError naming where and what, never a traceback or a hang;
a bad one touches no driver (exit 2); a good one round-trips through `rigd check`'s TOML and the
log's JSON record to an equal config. The bulk runs in-process (rigd.config.load and the CLI's
main()); a share runs as real `rigd check` and `rigd --duration` processes with a wall-time
bound. The session prints the tally (conftest.py): cases, tracebacks, hangs."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import tomllib
from contextlib import contextmanager
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rigd import cli
from rigd import run as run_module
from rigd.config import ConfigError, dump, from_log, load
from support.fuzz_tally import TALLY

ROOT = Path(__file__).resolve().parents[2]
FILL = {"lab.toml": {"driver": {"host": "127.0.0.1"}}}  # the template's address, filled in
HANG_S = 30.0  # one in-process case; a config loads in ~1 ms
PROCESS_S = 90.0  # one rigd process; it runs 0.2 s of rig time at most


def _shipped() -> dict[str, dict]:
    out = {}
    for p in sorted((ROOT / "config").glob("*.toml")):
        raw = tomllib.loads(p.read_text())
        for section, keys in FILL.get(p.name, {}).items():
            raw[section].update(keys)
        out[p.name] = raw
    return out


SHIPPED = _shipped()
SIM_BASES = ("sim.toml", "paper-table3.toml")  # no device behind them: safe to run


def _paths(node, prefix=()):
    """Every key path of a TOML document, tables, arrays and leaves."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append(prefix + (i,))
            out += _paths(v, prefix + (i,))
    return out


def _keys(node) -> set[str]:
    return {p[-1] for p in _paths(node) if isinstance(p[-1], str)}


KEYS = sorted(set().union(*(_keys(tomllib.loads(dump(load(None, [f"controller.kind={k}"]))))
                            for k in ("ablsmc", "asmc", "dobsmc35", "dobsmc36", "ndosmc")),
                          *(_keys(raw) for raw in SHIPPED.values())))
WORDS = ["sim", "serial", "modbus", "can", "virtual", "ablsmc", "asmc", "ndosmc", "wall",
         "device", "hold", "stop", "sensor1", "pump2", "link", "tank1", "off", "stuck", "leak",
         "eq80", "paper", "step", "sine", "piecewise", "constant", "tcp", "rtu", "127.0.0.1",
         "G_Ts", "float32", "zstd", "spawn", "save:/dev/null", "", " ", "\x00", "\n", "é",
         "x" * 5000]
EDGE = [0, 1, 2, 3, -1, 16, 255, 65535, 2**31, 2**63 - 1, -2**63, 0.0, -0.0, 5e-324, 1e-300,
        1e-5, 0.5, 1.0, 2.0, 6.0, 100.0, 1e6, 1e9, 1e300, 1.7e308, -1.0, -1e308, math.inf,
        -math.inf, math.nan, True, False]
scalars = st.one_of(st.sampled_from(EDGE), st.sampled_from(WORDS),
                    st.integers(min_value=-2**63, max_value=2**63 - 1), st.floats(),
                    st.booleans(), st.text(max_size=12))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=3),
    st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=6)), inner, max_size=3)),
    max_leaves=6)

# ------------------------------------------------------------------------------------ tally

class Hang(BaseException):
    """A case outlived HANG_S (BaseException: nothing under test may swallow it)."""


class WouldRun(BaseException):
    """`rigd run` reached rigd.run.execute with a valid config: here the in-process fuzz stops
    (the runs themselves are the process share's, on the simulated rig only)."""


def _alarm(*_):
    raise Hang(f"a fuzz case took longer than {HANG_S} s")


@contextmanager
def case():
    """One fuzz case: counted; a hang (HANG_S) or an exception escaping it is counted too."""
    TALLY["cases"] += 1
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, HANG_S)
    try:
        yield
    except Hang:
        TALLY["hangs"] += 1
        raise
    except AssertionError:
        raise
    except BaseException:
        TALLY["tracebacks"] += 1
        raise
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _no_traceback(text: str) -> None:
    if "Traceback" in text:
        TALLY["tracebacks"] += 1
        raise AssertionError(text)


@pytest.fixture
def no_run(monkeypatch, no_driver):
    """rigd run stops where it would start the loop (WouldRun); no driver is ever built."""
    def stop(cfg, **kw):
        raise WouldRun()
    monkeypatch.setattr(run_module, "execute", stop)


def _main(argv: list[str], capsys) -> tuple[int | None, str, str]:
    """cli.main(argv) -> (exit code, or None where `run` would have run; stdout; stderr)."""
    try:
        code = cli.main(argv)
    except WouldRun:
        code = None
    out, err = capsys.readouterr()
    _no_traceback(err)
    return code, out, err


# --------------------------------------------------------------------------- the judgement

def _chain(path: Path) -> list[str]:
    """The files a config is composed of (itself, then what it extends): an error names the
    one that gave the key."""
    out = [str(path)]
    while len(out) < 16:
        try:
            extends = tomllib.loads(Path(out[-1]).read_text()).get("extends")
        except (OSError, ValueError):
            break
        if not isinstance(extends, str):
            break
        out.append(str(Path(out[-1]).parent / extends))
    return out


def judge(path: Path | None, sets: list[str], capsys, tmp: Path) -> bool:
    """One config input, in-process: valid (round-trips; check exits 0; run would run) or a
    ConfigError naming its source (check and run exit 2). Returns whether it was valid."""
    set_args = [f"--set={s}" for s in sets]  # the form argparse takes for a value like -1
    conf = ["--config", str(path)] if path is not None else []
    try:
        cfg = load(path, sets)
    except ConfigError as exc:
        TALLY["refused"] += 1
        sources = tuple(_chain(path)) if path is not None else ("(default config)",)
        for line in str(exc).splitlines():
            assert line.startswith((*sources, "--set ")), line  # where, then what
        code, out, err = _main(["run", *conf, *set_args], capsys)
        assert code == 2 and "config error" in err and out == ""
        return False
    TALLY["valid"] += 1
    assert from_log(json.loads(json.dumps(cfg.model_dump(mode="json", by_alias=True)))) == cfg
    code, out, _ = _main(["check", *conf, *set_args], capsys)
    assert code == 0
    again = tmp / "again.toml"
    again.write_text(out)
    assert load(again) == cfg  # what `rigd check` prints loads back equal
    assert _main(["run", *conf, *set_args], capsys)[0] is None  # it would run
    return True


def _write(tmp_path: Path, raw: dict, name: str = "fuzz.toml") -> Path | None:
    p = tmp_path / name
    try:
        p.write_text(tomli_w.dumps(raw), encoding="utf-8")
    except (TypeError, ValueError, UnicodeEncodeError):
        return None  # not expressible in TOML (e.g. a NUL in a key, a lone surrogate)
    return p


def _judge_written(tmp_path: Path, raw: dict, capsys) -> None:
    """raw as a config file, judged in-process as one case (nothing when TOML cannot hold it)."""
    p = _write(tmp_path, raw)
    if p is not None:
        with case():
            judge(p, [], capsys, tmp_path)


def _get(raw, path):
    for p in path:
        raw = raw[p]
    return raw


def _put(raw, path, value=None, delete=False):
    node = raw
    for p in path[:-1]:
        node = node[p]
    if delete:
        del node[path[-1]]
    elif isinstance(node, list) and path[-1] == len(node):
        node.append(value)
    else:
        node[path[-1]] = value


OPS = ("set", "set", "nudge", "nudge", "nudge", "delete", "unknown", "append")


@st.composite
def mutated(draw, bases=tuple(SHIPPED), ops=OPS, edits=3):
    """A shipped config with 1 to `edits` edits: a key set to a random value or nudged (a value
    of its own type), deleted, added, an array element duplicated or appended."""
    name = draw(st.sampled_from(bases))
    raw = json.loads(json.dumps(SHIPPED[name]))
    for _ in range(draw(st.integers(1, edits))):
        paths = _paths(raw)
        path = draw(st.sampled_from(paths)) if paths else ("rig",)
        op = draw(st.sampled_from(ops))
        try:
            if op == "nudge":  # a leaf, to a value of its own type: often valid or at a bound
                leaves = [q for q in paths if not isinstance(_get(raw, q), (dict, list))]
                path = draw(st.sampled_from(leaves)) if leaves else path
                _put(raw, path, draw(_nudged(_get(raw, path))))
            elif op == "delete":
                _put(raw, path, delete=True)
            elif op == "unknown":
                _put(raw, path[:-1] + (draw(st.sampled_from(KEYS)),), draw(values))
            elif op == "append":
                node = raw
                for p in path[:-1]:
                    node = node[p]
                if isinstance(node, list):
                    node.append(json.loads(json.dumps(node[-1])) if node else draw(values))
            else:
                _put(raw, path, draw(values))
        except (KeyError, IndexError, TypeError):
            pass  # the path went away with an earlier edit
    return name, raw


def _nudged(v):
    if isinstance(v, bool):
        return st.just(not v)
    if isinstance(v, (int, float)):
        num = st.floats(0.0, 4.0) if isinstance(v, float) else st.integers(0, 4)
        return st.one_of(num.map(lambda f: type(v)(v * f)), num.map(lambda f: type(v)(v + f)),
                         st.sampled_from([type(v)(0), type(v)(-1), type(v)(1e6)]))
    if isinstance(v, str):
        return st.sampled_from(WORDS)
    return values


def _documents():
    """Whole random TOML documents over rigd's own section and key names."""
    table = st.dictionaries(st.sampled_from(KEYS), values, max_size=6)
    return st.dictionaries(st.sampled_from(sorted({p for raw in SHIPPED.values() for p in raw})
                                           + ["nosuch"]),
                           st.one_of(table, values), max_size=5)


def _set_strings():
    """`--set` strings: a real key path (array elements as [i]) or junk, = a TOML value or junk."""
    real = [".".join(f"[{p}]" if isinstance(p, int) else p for p in path).replace(".[", "[")
            for raw in SHIPPED.values() for path in _paths(raw)]
    key = st.one_of(st.sampled_from(sorted(set(real))), st.text(max_size=12))
    rendered = values.map(_rendered)
    value = st.one_of(rendered, st.sampled_from([str(v) for v in EDGE] + WORDS),
                      st.text(max_size=20), st.just("[" * 3000 + "]" * 3000))
    return st.builds(lambda k, v, sep: f"{k}{sep}{v}", key, value,
                     st.sampled_from(["=", "=", "=", " = ", ""]))


def _rendered(v) -> str:
    """v as a TOML value where TOML can hold it (one dump, not a trial dump and a second),
    else its str()."""
    try:
        return tomli_w.dumps({"v": v})[4:].strip()
    except (TypeError, ValueError):
        return str(v)


FUZZ = settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                      HealthCheck.too_slow,
                                                      HealthCheck.filter_too_much])

# --------------------------------------------------------------------------- in-process bulk
# Each test is a class of its own: tools/test.sh's loadscope hands each class to a worker of its
# own, where the module whole (~11,000 cases) was the suite's longest scope, on one worker.


class TestMutatedShippedConfigs:
    @settings(FUZZ, max_examples=4000)
    @given(case_=mutated())
    def test_mutated_shipped_configs(self, case_, tmp_path, no_run, capsys):
        name, raw = case_
        _judge_written(tmp_path, raw, capsys)


class TestRandomTomlDocuments:
    @settings(FUZZ, max_examples=2000)
    @given(doc=_documents())
    def test_random_toml_documents(self, doc, tmp_path, no_run, capsys):
        _judge_written(tmp_path, doc, capsys)


class TestRandomTextAndBytes:
    @settings(FUZZ, max_examples=1500)
    @given(data=st.one_of(st.text(max_size=300).map(lambda t: t.encode("utf-8", "surrogatepass")),
                         st.binary(max_size=300)))
    def test_random_text_and_bytes_as_a_config_file(self, data, tmp_path, no_run, capsys):
        p = tmp_path / "junk.toml"
        p.write_bytes(data)
        with case():
            judge(p, [], capsys, tmp_path)


class TestRandomSetOverrides:
    @settings(FUZZ, max_examples=2500)
    @given(base=st.sampled_from([None, *SHIPPED]), sets=st.lists(_set_strings(), min_size=1,
                                                                 max_size=3))
    def test_random_set_overrides(self, base, sets, tmp_path, no_run, capsys):
        path = None if base is None else _write(tmp_path, SHIPPED[base], base)
        with case():
            judge(path, sets, capsys, tmp_path)


def _argv():
    files = st.sampled_from([str(ROOT / "config" / n) for n in SHIPPED if n not in FILL]
                            + ["/dev/zero", "/nonexistent.toml", str(ROOT), "", "-"])
    token = st.one_of(
        st.sampled_from(["run", "check", "replay", "nosuch", "--config", "-c", "--set",
                         "--duration", "--json", "--log", "--no-log", "--rerun", "--help",
                         "-h", "--version", cli.UNSUPERVISED_FLAG, "--allow", "--dur", "--"]),
        files, _set_strings(), st.sampled_from([str(v) for v in EDGE]),
        st.sampled_from(["off", "spawn", "serve:0", "bogus", "/dev/null/x.mcap"]),
        st.text(max_size=10))
    return st.lists(token, max_size=8)


class TestRandomCommandLines:
    @settings(FUZZ, max_examples=1000)
    @given(argv=_argv())
    def test_random_command_lines(self, argv, no_run, capsys):
        with case():
            code, _, err = _main(argv, capsys)
            assert code in (None, 0, 2), (argv, code, err)


# ------------------------------------------------------------------------ the process share

def _process(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    TALLY["cases"] += 1
    TALLY["processes"] += 1
    try:
        r = subprocess.run([sys.executable, "-m", "rigd", *args], capture_output=True,
                           text=True, timeout=PROCESS_S, cwd=cwd)
    except subprocess.TimeoutExpired:
        TALLY["hangs"] += 1
        raise
    _no_traceback(r.stderr)
    return r


class TestRigdCheckProcesses:
    @settings(FUZZ, max_examples=25)
    @given(case_=mutated())
    def test_rigd_check_processes(self, case_, tmp_path):
        name, raw = case_
        p = _write(tmp_path, raw)
        if p is None:
            return
        r = _process(["check", "--config", str(p)], tmp_path)
        assert r.returncode in (0, 2), r.stderr
        if r.returncode == 0:
            again = tmp_path / "again.toml"
            again.write_text(r.stdout)
            assert load(again) == load(p)


class TestRigdRunProcesses:
    @settings(FUZZ, max_examples=30)
    @given(case_=mutated(SIM_BASES, ("nudge", "nudge", "nudge", "delete", "set"), 2),
           sets=st.one_of(st.just([]), st.lists(_set_strings(), max_size=1)))
    def test_rigd_run_processes(self, case_, sets, tmp_path):
        """A short run of the mutated simulated rig: completed, stopped on a fault or a trip, or
        refused; never an internal error (exit 1) or a hang. Only configs that validate to the sim
        driver run (a mutation must not send a Modbus frame to a host it made up)."""
        name, raw = case_
        p = _write(tmp_path, raw)
        if p is None:
            return
        # no NUL: argv cannot carry one; the virtual clock flat out, wall and device as drawn
        sets = [*(s for s in sets if "\x00" not in s), "loop.speed=0"]
        try:
            runs = load(p, sets).driver.kind == "sim"
        except ConfigError:
            runs = True  # refused before anything: exit 2
        if not runs:
            return
        r = _process(["--config", str(p), *(a for s in sets for a in ("--set", s)), "--duration",
                      "0.2", "--no-log", "--rerun", "off", "--json"], tmp_path)
        assert r.returncode in (0, 2, 3, 4), r.stderr
        if r.returncode != 2:
            TALLY["runs"] += 1
            s = json.loads(r.stdout)
            assert s["exit_code"] == r.returncode
