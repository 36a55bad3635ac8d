"""Numbers that reach the tick, given as an attacker would (docs/safety.md, "Numbers that reach
the tick"): every numeric field of rigd's sections, of every law's gains and of every signal
spec at 1e308, -1e308, nan, inf, 0, -1, 1e-300 and 2**70, through --set, a config file and the
API, and a plugin law's output of every wrong kind. Each is refused with exit 2 naming the
field, or runs: a non-finite u trips u_nonfinite on its tick, a law's output that is not n
floats trips law_output, the pumps at 0 V in the log's last sample; never exit 1, never a
traceback. The whole walk runs in-process through the loader (the code `rigd check` runs); a
seeded sample of it, and each defect, as real processes with a wall-time bound."""

from __future__ import annotations

import functools
import math
import os
import random
import subprocess
import sys
import typing
from pathlib import Path

import pytest
from pydantic import BaseModel

from rigd import build
from rigd.api.client import RpcFailed
from rigd.config import ConfigError, loads
from rigd.config.schema import Config
from rigd.control import controllers
from rigd.drivers.sim.config import SimDriverConfig
from rigd.run import execute
from rigd.logs.parts import read_log
from rigd.summary import summarise

from support.api_daemon import Daemon
from support.fakes import plugin_dist

ROOT = Path(__file__).resolve().parents[2]
RIGD = [sys.executable, "-m", "rigd"]
HOSTILE = (1e308, -1e308, math.nan, math.inf, 0.0, -1.0, 1e-300, 2**70)
SIGNALS = {  # one valid spec per kind; each of its numeric fields is made hostile in turn
    "constant": {"value": 10.0},
    "step": {"before": 5.0, "after": 10.0, "at_s": 5.0},
    "sine": {"offset": 10.0, "amplitude": 2.0, "omega": 0.1, "phase": 0.0},
    "square": {"offset": 10.0, "amplitude": 2.0, "omega": 0.1, "phase": 0.0},
    "staircase": {"start": 5.0, "step": 1.0, "step_s": 10.0, "steps": 3, "at_s": 0.0},
    "prbs": {"low": 5.0, "high": 8.0, "bit_s": 2.0, "order": 7, "seed": 1, "at_s": 0.0},
    "chirp": {"offset": 10.0, "amplitude": 1.0, "f0_hz": 0.01, "f1_hz": 0.1, "duration_s": 60.0,
              "at_s": 0.0},
}
TICK_SECTIONS = ("reference", "controller", "model", "observer", "pumps", "open_loop")


def toml(v: typing.Any) -> str:
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(toml(x) for x in v) + "]"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, int):
        return str(v)
    return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)


def _numeric(ann: typing.Any) -> bool:
    text = str(ann)
    return ("float" in text or "int" in text) and not text.startswith("typing.Literal")


def _listy(ann: typing.Any) -> bool:
    return str(ann).startswith(("list", "tuple"))


def _fields(prefix: str, model: type[BaseModel]) -> typing.Iterator[tuple[str, bool]]:
    """(key path, is a list) of every numeric field of model, nested tables walked."""
    for name, f in model.model_fields.items():
        ann = f.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            yield from _fields(f"{prefix}.{name}", ann)
        elif _numeric(ann):
            yield f"{prefix}.{f.alias or name}", _listy(ann)


def cases() -> list[tuple[list[str], str, typing.Any]]:
    """(--set assignments, the field path an error must name, the hostile value) for every
    numeric field of every entry x every hostile value."""
    out = []
    for sec, f in Config.model_fields.items():
        if sec not in ("controller", "reference", "driver", "commands"):
            table = next((a for a in typing.get_args(f.annotation)  # [emulator]: X | None
                          if isinstance(a, type) and issubclass(a, BaseModel)), f.annotation)
            for key, many in _fields(sec, table):
                out += [([f"{key}={toml([v, v] if many else v)}"], key, v) for v in HOSTILE]
    for kind in controllers.kinds():
        for key, many in _fields(f"controller.{kind}", controllers.law(kind).params):
            out += [([f"controller.kind={kind}", f"{key}={toml([v, v] if many else v)}"], key, v)
                    for v in HOSTILE]
    for key, many in [*_fields("driver", SimDriverConfig), ("driver.tanks[0].k_odd", False)]:
        out += [([f"{key}={toml([v, v] if many else v)}"], key, v)
                for v in HOSTILE]
    for kind, spec in SIGNALS.items():
        for name in spec:
            out += [([f"reference.tank1={toml({'kind': kind, **spec, name: v})}"],
                     f"reference.tank1.{name}", v) for v in HOSTILE]
            out += [([f"commands=[{{at_s = 1.0, method = 'set_reference', params = {{tank = 2, "
                      f"signal = {toml({'kind': kind, **spec, name: v})}}}}}]"],
                     f"commands[0].params.signal.{name}", v) for v in HOSTILE[:4]]
    return out


def _names(msg: str, key: str) -> bool:
    """The error names the field: its path, or (a signal's reach, a combination of fields) the
    spec's path and the field among those it names."""
    spec, _, name = key.rpartition(".")
    return key in msg or (f"{spec}: its " in msg and name in msg.split(f"{spec}: its ", 1)[1])


def _can_run(cfg: Config, ticks: int = 400) -> None:
    """The configured law and references on levels swept over the whole plausible range (and
    its edges): every reference value in the level range, every u finite."""
    law, refs = build.law(cfg), build.references(cfg)
    lo, hi = cfg.safety.y_min, cfg.safety.y_max
    rng = random.Random(3)
    n = len(refs)
    for k in range(ticks):
        t = k * 0.5
        ys = [rng.choice((lo, hi, rng.uniform(lo, hi))) for _ in range(n)]
        r = [ref(t) for ref in refs]
        assert all(cfg.safety.y_min <= v <= cfg.safety.level_high and math.isfinite(d)
                   for v, d in r), (t, r)
        u = law.step(t, 0.5, ys, [v for v, _ in r], [d for _, d in r])
        assert all(math.isfinite(v) for v in u), (k, u)


def test_every_numeric_field_refuses_a_hostile_value_by_name_or_runs():
    """The class, in-process: each of ~1,400 cases is a ConfigError naming its field, or a
    finite value that, where it reaches the tick, gives finite references and commands."""
    accepted = 0
    for sets, key, v in cases():
        try:
            cfg = loads("", sets)
        except ConfigError as exc:
            assert _names(str(exc), key), (sets, str(exc))
            continue
        assert isinstance(v, int) or math.isfinite(v), (sets, "a non-finite value accepted")
        assert abs(v) < 1e300, (sets, "an unbounded value accepted")
        if key.split(".")[0] in TICK_SECTIONS or key.startswith("commands"):
            _can_run(cfg)
        accepted += 1
    assert accepted > 50  # the walk reached values that are fine (0, -1, 1e-300 somewhere)


def _meta(ann: typing.Any) -> list:
    """The constraints of an annotation, nested ones (a list's items, an Optional) too."""
    out = []
    for m in getattr(ann, "__metadata__", ()):
        out += [m, *getattr(m, "metadata", [])]
    for a in typing.get_args(ann):
        out += _meta(a)
    return out


def _bounds(model: type[BaseModel], name: str) -> tuple[float, float] | None:
    """The [ge, le] of a float gain (or of its list's items), None where it has none."""
    f = model.model_fields[name]
    meta = [*f.metadata, *_meta(f.annotation)]
    lo = next((m.ge for m in meta if getattr(m, "ge", None) is not None), None)
    hi = next((m.le for m in meta if getattr(m, "le", None) is not None), None)
    return (lo, hi) if lo is not None and hi is not None and "float" in str(f.annotation) \
        else None


def _corner(kind: str, rng: random.Random, side: int | None) -> list[str]:
    """--set assignments putting every bounded float gain of `kind` at its lowest (side 0) or
    highest (1) accepted value, each drawn from rng where side is None; the model's pump gains
    (what the laws divide by), outflows, the observer's bandwidth and the loop rate (the
    interval the laws' Euler steps take) at edges of theirs."""
    params = controllers.law(kind).params
    sets = [f"controller.kind={kind}"]
    for n, f in params.model_fields.items():
        b = _bounds(params, n)
        if b is not None:
            v = b[rng.random() < 0.5 if side is None else side]
            many = "list" in str(f.annotation)
            sets.append(f"controller.{kind}.{f.alias or n}={toml([v, v] if many else v)}")
    return sets + [f"model.k2={rng.choice((1e-3, 10.0))}", f"model.k4={rng.choice((1e-3, 10.0))}",
                   f"model.k1={rng.choice((-10.0, 0.0))}", f"model.k3={rng.choice((-10.0, 0.0))}",
                   f"observer.alpha={rng.choice((1e-6, 1e4))}",
                   f"loop.rate_hz={rng.choice((1.0, 100.0))}"]


@pytest.mark.parametrize("kind", controllers.BUILTIN)
def test_gains_at_the_corners_validation_allows_run_a_default_length_run(kind):
    """Every bounded gain of the law at its lowest, at its highest, and at a seeded mix of the
    two, through the daemon's own loop on the virtual clock for the default 980 s: what
    validation accepts runs to the end with finite commands (never u_nonfinite or law_output).
    gain_max at its top and policy hold let the law's own bounds and every tick be reached:
    a sliding law at a corner chatters into level trips, the pumps then held at 0 V."""
    rng = random.Random(kind)
    for side in (0, 1, None):
        sets = _corner(kind, rng, side)
        cfg = loads("", [*sets, "log.enabled=false", "safety.gain_max=1e12",
                         "safety.policy='hold'"])
        _, res = execute(cfg, progress=False, handle_signals=False)
        trips = [e.code for e in res.events if e.code.startswith("safety_")]
        assert not {"safety_u_nonfinite", "safety_law_output"} & set(trips), (sets, trips)
        assert res.exit_code in (0, 4) and res.error is None, (sets, res.stop_reason)
        assert res.ticks == round(cfg.rig.duration_s * cfg.loop.rate_hz) + 1, (sets, trips)
        tanks = summarise(cfg, res)["tanks"]
        assert all(math.isfinite(t["u_norm2"]) for t in tanks), (sets, tanks)


def _run(args: list[str], cwd: Path, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([*RIGD, *args], cwd=cwd, env=env or os.environ.copy(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _done(p: subprocess.Popen, timeout: float = 120.0) -> tuple[int, str, str]:
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        raise AssertionError(f"{p.args} hung") from None
    assert "Traceback" not in err, err[-2000:]
    assert p.returncode != 1, err[-2000:]
    return p.returncode, out, err


def _in_turns(starts: list[typing.Callable[[], subprocess.Popen]],
              at_once: int = 4) -> list[tuple[int, str, str]]:
    """Each process started and awaited (_done), at most at_once alive together: a dozen
    daemons and their log writers at once on two loaded cores would be a test of the way
    out's deadline, not of the numbers."""
    out: list[tuple[int, str, str]] = []
    for i in range(0, len(starts), at_once):
        procs = [start() for start in starts[i:i + at_once]]
        out += [_done(p) for p in procs]
    return out


def test_a_seeded_sample_of_the_walk_as_rigd_check(tmp_path):
    """Refused: exit 2, the field named; accepted: exit 0 and printed."""
    sample = random.Random(22).sample(cases(), 8)
    procs = [(s, key, v, _run(["check", *[a for x in s for a in ("--set", x)]], tmp_path))
             for s, key, v in sample]
    for s, key, v, p in procs:
        rc, out, err = _done(p)
        assert rc in (0, 2), (s, rc, err)
        if rc == 2:
            assert _names(err, key), (s, err)
        else:
            assert "config OK" in err and "[rig]" in out and math.isfinite(v), (s, err)


@pytest.mark.parametrize("spec, field", [
    ({"kind": "staircase", "start": 1e308, "step": 1e308, "step_s": 1.0}, "start"),
    ({"kind": "staircase", "start": 10.0, "step": 1e3, "step_s": 1.0, "steps": 1000}, "step"),
    ({"kind": "staircase", "start": 10.0, "step": 5.0, "step_s": 60.0, "steps": 4},
     "step"),  # the reach: 10 + 4 x 5 = 30 cm, above level_high
    ({"kind": "prbs", "low": 5.0, "high": 8.0, "bit_s": 1e-300}, "bit_s"),
    ({"kind": "chirp", "offset": 10.0, "amplitude": 1e308, "f0_hz": 0.0, "f1_hz": 1e308,
      "duration_s": 1e-300}, "amplitude"),
])
def test_a_signal_spec_that_reaches_beyond_the_rig_is_refused(tmp_path, spec, field):
    """Before: the staircase of 1e308 ran with yr1 = inf (pumps at 12 V until a level trip),
    and one whose last stair lies above level_high (10 + 4 x 5 = 30 cm) ran into a trip."""
    p = _run(["--duration", "60", "--no-log", "--set", f"reference.tank1={toml(spec)}"],
             tmp_path)
    rc, _, err = _done(p)
    assert rc == 2 and _names(err, f"reference.tank1.{field}"), err


def _evil(tmp_path: Path) -> dict:
    plugin_dist(tmp_path, "rigd_evil", "LAW", EVIL, group="rigd.controllers")
    return {**os.environ, "PYTHONPATH": f"{tmp_path}:{ROOT}"}


EVIL = '''
    import math
    from typing import Literal
    from rigd.control.controllers.base import Law, NoAdaptation
    from rigd.control.params import Params

    OUT = {"pinf": lambda n: [math.inf] * n, "minf": lambda n: [1.0] * (n - 1) + [-math.inf],
           "pnan": lambda n: [math.nan] * n, "short": lambda n: [1.0] * (n - 1),
           "long": lambda n: [1.0] * (n + 1), "str": lambda n: "12", "none": lambda n: None,
           "strs": lambda n: ["1.0"] * n, "bigint": lambda n: [10 ** 400] * n,
           "tuple": lambda n: (1.0,) * n}

    class EvilGains(Params):
        out: Literal[tuple(OUT)] = "tuple"
        at_s: float = 3.0

    class Evil(NoAdaptation):
        kind = "evil"

        def __init__(self, n, gains):
            self.n, self.gains, self.sigma = n, gains, [math.nan] * n

        def set_gains(self, gains):
            self.gains = gains

        def update(self, e, F, dhat_dot, yr_dot, t_c):
            return OUT[self.gains.out](self.n) if t_c >= self.gains.at_s else [1.0] * self.n

    LAW = Law("evil", "a law that returns what it should not", EvilGains,
              lambda gains, model, period_s: Evil(model.n, gains))
'''
OUTPUTS = [("pinf", "u_nonfinite", "inf", "0"), ("minf", "u_nonfinite", "-inf", "0"),
           ("pnan", "u_nonfinite", "nan", "0"), ("short", "law_output", "1 value(s)", "0"),
           ("long", "law_output", "3 value(s)", "0"), ("str", "law_output", "str '12'", "0"),
           ("none", "law_output", "NoneType None", "0"),
           ("strs", "law_output", "pump 1 as str", "0"),
           ("bigint", "law_output", "pump 1 as int", "0"),
           ("pinf", "u_nonfinite", "inf", "1"), ("short", "law_output", "1 value(s)", "1"),
           ("tuple", None, None, "0")]


def test_a_plugin_laws_every_wrong_output_trips_on_its_tick(tmp_path):
    """Before: [inf, inf] ran clamped to 12 V with no event; a wrong count or a string ended
    in an internal error (exit 1) with the log cut short. Now (compiled and pure, RIGD_PURE):
    the trip on the tick the output appears (t = 3 s), the event naming the law and what it
    returned, the pumps at 0 V in the log's last sample, exit 4; a tuple of floats is fine."""
    env = _evil(tmp_path)
    runs = [(out, code, what, tmp_path / f"{i}.mcap", pure)
            for i, (out, code, what, pure) in enumerate(OUTPUTS)]
    results = _in_turns([functools.partial(
        _run, ["--duration", "10", "--log", str(log), "--set", "controller.kind=evil",
               "--set", f"controller.evil.out={out}", "--set", "open_loop.until_s=0",
               "--set", "safety.shutdown_s=60"], tmp_path, env={**env, "RIGD_PURE": pure})
        for out, _, _, log, pure in runs])
    for (out, code, what, log, _), (rc, _, err) in zip(runs, results):
        data = read_log(log)
        s, ev = data.samples, data.events
        if code is None:
            assert rc == 0 and len(s["t"]) == 1001, err
            continue
        assert rc == 4, (out, err)
        trip = [e for e in ev if e[2] == f"safety_{code}"]
        assert trip and what in trip[0][3] and abs(trip[0][0] - 3.0) < 1e-9, (out, ev[-3:])
        if code == "law_output":
            assert "'evil' (rigd_evil.Evil)" in trip[0][3]
        assert s["u1"][-1] == 0.0 and s["u2"][-1] == 0.0 and abs(s["t"][-1] - 3.0) < 1e-9
        assert max(s["u1"][:-1]) == 1.0  # the law's 1 V until then, never a clamped 12 V
        assert len(s["t"]) == 301  # every tick logged, the trip tick last


def test_gains_that_validation_accepts_run_as_a_process(tmp_path):
    """Before: PI with kp = 1e6, ti_s = 1e-6 (accepted) tripped u_nonfinite at once (its
    back-calculation diverged). Now it runs to the end; so does a corner of the sliding-mode
    laws (the smallest C on the weakest pump model)."""
    runs = [(sets, tmp_path / f"{i}.mcap") for i, sets in enumerate((
        ["controller.kind=pi", "controller.pi.kp=[1e6, 1e6]", "controller.pi.ti_s=[1e-6, 1e-6]"],
        ["controller.kind=pi", "controller.pi.td_s=1e-6", "controller.pi.n_filter=1e-6"],
        ["controller.kind=ablsmc", "controller.ablsmc.C=1e-6", "model.k2=1e-3",
         "model.k4=1e-3", "controller.ablsmc.rho2=1e6"],
        ["controller.kind=dobsmc36", "controller.dobsmc36.C=1e-6", "controller.dobsmc36.lambda=1e6",
         "controller.dobsmc36.omega1=1e6"]))]
    results = _in_turns([functools.partial(
        _run, ["--duration", "120", "--log", str(log), "--set", "safety.shutdown_s=60",
               *[a for s in sets for a in ("--set", s)]], tmp_path) for sets, log in runs])
    for (sets, log), (rc, _, err) in zip(runs, results):
        assert "u_nonfinite" not in err, (sets, err)
        assert rc in (0, 4), (sets, err)  # completed, or a level trip (an event) chattering
        s = read_log(log).samples
        assert all(math.isfinite(v) for v in s["u1"]) and s["u1"][-1] == 0.0, sets
    assert results[0][0] == 0  # the PI of the defect completes


def test_initial_adaptive_gains_above_gain_max_are_a_config_error(tmp_path):
    """Before: beta0 = 2e4 (accepted: at most 1e6) tripped gain_bound at t = 0, exit 4, a run
    that could not run; now refused before the rig is touched, naming both ends."""
    starts = [functools.partial(_run, args, tmp_path) for args in (
        ["check", "--set", "controller.ablsmc.beta0=2e4"],
        ["--duration", "5", "--no-log", "--set", "controller.kind=asmc", "--set",
         "controller.asmc.beta0=1e5"],
        ["check", "--set", "controller.ablsmc.kappa0=2e4", "--set", "safety.gain_max=1e5"])]
    (rc1, _, err1), (rc2, _, err2), (rc3, _, err3) = _in_turns(starts)
    for rc, err, kind in ((rc1, err1, "ablsmc"), (rc2, err2, "asmc")):
        assert rc == 2 and f"controller.{kind}: its initial adaptive gains" in err, err
        assert "exceed safety.gain_max (10000)" in err, err
    assert rc3 == 0 and "config OK" in err3, err3


def test_a_live_start_above_gain_max_is_refused_and_the_running_law_goes_on():
    """The config's check, live: set_gains with a reset, and a switch to a law not yet run,
    whose initial adaptive gains exceed safety.gain_max are refused (command_rejected, naming
    both), not applied to trip gain_bound on the next tick; without a reset the gains apply."""
    cmds = """
[[commands]]
at_s = 1.0
method = "set_gains"
params = { gains = { beta0 = 2e4 }, reset = true }
[[commands]]
at_s = 2.0
method = "switch_controller"
params = { kind = "asmc", gains = { beta0 = 1e5 } }
[[commands]]
at_s = 3.0
method = "set_gains"
params = { gains = { beta0 = 2e4 } }
"""
    _, res = execute(loads(cmds, ["rig.duration_s=5", "log.enabled=false"]), progress=False,
                     handle_signals=False)
    assert res.exit_code == 0, res.stop_reason
    rejected = [e.message for e in res.events if e.code == "command_rejected"]
    assert len(rejected) == 2, rejected
    assert rejected[0].startswith("set_gains by ") and "ablsmc's initial adaptive gains (peak " \
        "20000) exceed safety.gain_max (10000)" in rejected[0]
    assert "switch_controller: asmc's initial adaptive gains (peak 100000)" in rejected[1]
    assert [e.code for e in res.events].count("cmd_set_gains") == 1  # the one without a reset
    assert "cmd_switch_controller" not in [e.code for e in res.events]  # ablsmc went on


HOSTILE_DRIVER = (ROOT / "tests" / "support" / "hostile_driver.py").read_text()


def test_a_third_party_drivers_nan_key_is_a_config_error(tmp_path):
    """Before: `--set driver.after_s=nan` (the plugin's own lax model takes nan) ended start-up
    in an internal error (the log's TOML copy of the config); `rigd check` printed a
    traceback."""
    plugin_dist(tmp_path, "rigd_hostile", "HostileDriver", HOSTILE_DRIVER)
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}:{ROOT}"}
    conf = tmp_path / "nan.toml"
    conf.write_text('[driver]\nkind = "hostile"\nafter_s = inf\n')
    procs = [_run(["check", "--set", "driver.kind=hostile", "--set", "driver.after_s=nan"],
                  tmp_path, env),
             _run(["--duration", "5", "--log", str(tmp_path / "x.mcap"), "--set",
                   "driver.kind=hostile", "--set", "driver.after_s=nan"], tmp_path, env),
             _run(["check", "--config", str(conf)], tmp_path, env)]
    for p in procs:
        rc, _, err = _done(p)
        assert rc == 2 and "driver.after_s: must be a finite number" in err, err
    assert not (tmp_path / "x.mcap").exists()  # refused before anything was touched


def test_hostile_numbers_over_the_api_are_refused_by_name(tmp_path):
    """A real daemon: set_reference (each spec field, the reach, rate and time), manual,
    set_gains and switch with hostile numbers: each refused naming the field (a raw JSON NaN or
    Infinity, not JSON at all, at the parse: the whole request), nothing applied; accepted
    extremes run; the run then stops cleanly at 0 V."""
    bad = []
    for kind, spec in SIGNALS.items():
        for name in spec:
            v = random.Random(f"{kind}{name}").choice((1e308, -1e308, math.nan, math.inf, 2**70))
            bad.append(("set_reference", {"tank": 1, "signal": {"kind": kind, **spec, name: v}},
                        f"signal.{name}"))
    bad += [("set_reference", {"tank": 1, "signal": 29.0}, "signal.value"),
            ("set_reference", {"tank": 1, "signal": 10.0, "rate_cm_s": 1e308}, "rate_cm_s"),
            ("set_reference", {"tank": 1, "signal": 10.0, "at_s": 1e308}, "at_s"),
            ("manual", {"u": [1e308, 1.0]}, "u"), ("manual", {"u": [math.nan, 1.0]}, "u"),
            ("set_gains", {"gains": {"C": 1e-300}}, "gains.C"),
            ("set_gains", {"gains": {"w": math.inf}}, "gains.w"),
            ("switch_controller", {"kind": "pi", "gains": {"ti_s": [0.0, 1.0]}}, "gains.ti_s"),
            ("switch_controller", {"kind": "asmc", "blend_s": 1e308}, "blend_s")]
    with Daemon(tmp_path, duration=120.0) as d:
        d.wait_ready()
        with d.client() as c:
            for method, params, field in bad:
                with pytest.raises(RpcFailed) as err:
                    c.call(method, params)
                msg = err.value.message
                raw = "nan" in repr(params) or "inf" in repr(params)
                assert _names(msg, field) or (raw and msg.startswith("parse error: ") and
                                              msg.endswith(" is not JSON")), (method, params, msg)
            assert c.call("status")["commands"]["applied"] == 0
            c.call("set_gains", {"gains": {"C": 1e-6, "rho2": 1e6}})  # accepted: it runs
            c.call("set_reference", {"tank": 1, "signal": {"kind": "chirp", "offset": 10.0,
                                                           "amplitude": 1.0, "f0_hz": 0.0,
                                                           "f1_hz": 1e4, "duration_s": 5e-5}})
        ref = d.ctl("ref", "1", '{kind="staircase", start=1e308, step=1e308, step_s=1.0}')
        assert ref.returncode == 2 and "signal.start" in ref.stderr, ref.stderr
        assert "Traceback" not in ref.stderr
        assert d.stop() == 0, d.err
    assert "Traceback" not in d.err
    s = read_log(d.log).samples
    assert all(math.isfinite(v) for v in s["u1"]) and s["u1"][-1] == 0.0 == s["u2"][-1]
