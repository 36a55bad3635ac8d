"""Compiled and pure classes of the tick are the same classes: the same fields (the .py's
__slots__, which the .pxd beside it types for Cython), the same public ones, and a state field
that was never declared fails the same way in both (AttributeError), so a new field cannot pass
the pure tests and fail in production. The pure side runs as RIGD_PURE=1 in its own process."""

from __future__ import annotations

import re

from rigd import accel

from conftest import run_both_ways

ROOT = accel.ROOT

# every extension type of the tick: module, class, and how a test gets a real one
SCRIPT = r"""
import importlib, json
from rigd import accel, build
from rigd.config import load

cfg = load("config/sim.toml", ["log.enabled=false"])
law = build.law(cfg)
sup = build.supervisor(cfg, law)
drv = build.driver(cfg)
objs = {
    ("rigd.control.law", "ControlLaw"): law,
    ("rigd.control.controllers.ablsmc", "ABLSMC"): law.controller,
    ("rigd.control.controllers.asmc", "ASMC"): build.law(load("config/sim.toml", [
        "log.enabled=false", "controller.kind=asmc"])).controller,
    ("rigd.safety.supervisor", "Supervisor"): sup,
    ("rigd.safety.sensors", "SensorChecks"): sup.sensors,
    ("rigd.safety.command", "CommandFilter"): sup.commands,
    ("rigd.control.metrics", "TankStats"): build.tank_stats(cfg)[0],
    ("rigd.runtime.clock", "VirtualClock"): build.clock(cfg, drv),
    ("rigd.runtime.clock", "Tick"): build.clock(cfg, drv).tick,
    ("rigd.drivers.sim.plant", "Plant"): drv.plant,
    ("rigd.drivers.sim.driver", "SimDriver"): drv,
    ("rigd.drivers.sim.faults", "FaultInjector"): drv.faults,
}
for mod, kind, name in (("dobsmc", "dobsmc35", "DOBSMC35"), ("dobsmc", "dobsmc36", "DOBSMC36"),
                        ("dobsmc", "ndosmc", "NDOSMC"), ("pi", "pi", "PI")):
    objs[(f"rigd.control.controllers.{mod}", name)] = build.law(load("config/sim.toml", [
        "log.enabled=false", f"controller.kind={kind}"])).controller
objs[("rigd.control.controllers.open_loop", "OpenLoop")] = law.open_loop
out = {"status": accel.status(), "classes": {}}
for (mod, name), obj in objs.items():
    cls = getattr(importlib.import_module(mod), name)
    assert type(obj) is cls, (mod, name, type(obj))
    try:
        obj.a_state_field_never_declared = 1.0
        undeclared = "set"
    except AttributeError:
        undeclared = "AttributeError"
    slots = [f for k in cls.__mro__ for f in k.__dict__.get("__slots__", ())]  # a base's too
    public = sorted(n for n in slots if hasattr(obj, n) and not n.startswith("_"))
    out["classes"][f"{mod}:{name}"] = {"slots": slots, "public": public,
                                      "reachable": sorted(n for n in slots if hasattr(obj, n)),
                                      "undeclared": undeclared}
print(json.dumps(out))
"""

CLASSES = (("rigd.control.law", "ControlLaw"), ("rigd.control.controllers.ablsmc", "ABLSMC"),
           ("rigd.control.controllers.asmc", "ASMC"),
           ("rigd.safety.supervisor", "Supervisor"), ("rigd.safety.sensors", "SensorChecks"),
           ("rigd.safety.command", "CommandFilter"), ("rigd.control.metrics", "TankStats"),
           ("rigd.runtime.clock", "VirtualClock"), ("rigd.runtime.clock", "Tick"),
           ("rigd.drivers.sim.plant", "Plant"), ("rigd.drivers.sim.driver", "SimDriver"),
           ("rigd.drivers.sim.faults", "FaultInjector"),
           ("rigd.control.controllers.dobsmc", "DOBSMC35"),
           ("rigd.control.controllers.dobsmc", "DOBSMC36"),
           ("rigd.control.controllers.dobsmc", "NDOSMC"), ("rigd.control.controllers.pi", "PI"),
           ("rigd.control.controllers.open_loop", "OpenLoop"))
PXD_FIELD = re.compile(r"^\s+cdef\s+(public\s+|readonly\s+)?((?:long\s+)?\w+(?:\[[:\d, ]*\])?)"
                       r"\s+([\w, ]+?)\s*(#.*)?$", re.M)  # a type: a name, long long, double[::1]


def _run(pure: bool) -> dict:
    return run_both_ways(SCRIPT, pure, timeout=120)


def _pxd(mod: str, name: str) -> dict[str, bool]:
    """The .pxd's fields of class `name` and of the classes of the .pxd it derives from:
    {field: public (or readonly)}."""
    text = accel.source(mod).with_suffix(".pxd").read_text()
    head = re.search(rf"^cdef class {name}(?:\((\w+)\))?:", text, re.M)
    body = text[head.end():].split("\ncdef class ", 1)[0]  # to the next
    out = _pxd(mod, head.group(1)) if head.group(1) and f"cdef class {head.group(1)}" in text \
        else {}
    for m in PXD_FIELD.finditer(body):
        for field in m.group(3).split(","):
            out[field.strip()] = m.group(1) is not None
    return out


def test_compiled_and_pure_classes_have_the_same_fields(compiled_tick):
    fast, pure = _run(pure=False), _run(pure=True)
    assert fast["status"]["source"] == 0 and pure["status"]["compiled"] == 0
    assert sorted(fast["classes"]) == sorted(pure["classes"]) == sorted(
        f"{m}:{c}" for m, c in CLASSES)
    for key, c in fast["classes"].items():
        p = pure["classes"][key]
        mod, name = key.split(":")
        assert (mod, name) in CLASSES, key
        declared = _pxd(mod, name)
        assert sorted(declared) == sorted(c["slots"]) == sorted(p["slots"]), key
        # the same fields reachable from outside in both (the pure object holds every slot);
        # compiled, the public ones and exactly those
        assert c["public"] == p["public"], key
        assert c["reachable"] == sorted(f for f, pub in declared.items() if pub), key
        # a field that was never declared: refused alike
        assert c["undeclared"] == p["undeclared"] == "AttributeError", key


def test_private_fields_are_touched_only_by_their_own_class():
    """A compiled class's private fields (cdef, no public) exist only inside it; pure Python
    would let another module read them, so none does: what code outside needs is public."""
    private: dict[str, set[str]] = {}
    for mod, name in CLASSES:
        private.setdefault(mod, set()).update(f for f, pub in _pxd(mod, name).items() if not pub)
    # each file read once, one pattern a module (a file and a pattern a field read the tree
    # hundreds of times: 12 s of CPU)
    texts = {p: p.read_text() for d in ("rigd", "drivers", "tests", "tools", "benchmarks")
             for p in (ROOT / d).rglob("*.py")}
    found = []
    for mod, fields in private.items():
        own = accel.source(mod)
        names = "|".join(sorted(map(re.escape, fields), key=len, reverse=True))
        pat = re.compile(rf"(?<![\w.])(?!self\.)\w+\.(?:{names})\b")
        for f, text in texts.items():
            if f != own:
                found += [f"{f.relative_to(ROOT)}: {m.group(0)} ({mod})"
                          for m in pat.finditer(text)]
    assert not found, found


# the tick's dataclasses that are extension types compiled (Cython dataclasses): module, class,
# the keyword arguments of a real one, and whether it is frozen
DATACLASSES = (
    ("rigd.drivers.base", "Reading", {"t": 1.0, "levels": [2.0, 3.0]}, False),
    ("rigd.drivers.sim.plant", "PlantParams", {}, True),
    ("rigd.control.model", "TankModel", {"k_odd": (-0.1795,), "k_even": (0.1944,)}, True),
    ("rigd.control.observer", "OutputDO", {"alpha": 15.0}, False),
    ("rigd.control.law", "Limits", {"u_min": (0.0,), "u_max": (12.0,)}, True),
    ("rigd.control.signals", "Constant", {"value": 1.0}, True),
    ("rigd.control.signals", "Step", {"before": 0.0, "after": 1.0, "at_s": 2.0}, True),
    ("rigd.control.signals", "Sine", {"offset": 1.0, "amplitude": 2.0, "omega": 0.1}, True),
    ("rigd.control.signals", "Square", {"offset": 1.0, "amplitude": 2.0, "omega": 0.1}, True),
    ("rigd.control.signals", "Staircase", {"start": 1.0, "step": 0.5, "step_s": 10.0,
                                           "steps": 2**63}, True),  # the config's int: any size
    ("rigd.control.signals", "Prbs", {"low": 1.0, "high": 4.0, "bit_s": 2.0, "order": 7,
                                      "seed": 2**64 - 1}, True),
    ("rigd.control.signals", "Chirp", {"offset": 0.0, "amplitude": 1.0, "f0_hz": 0.1,
                                       "f1_hz": 1.0, "duration_s": 10.0}, True),
    ("rigd.control.signals", "Piecewise", {"starts": (0.0, 5.0), "segments": "constants"}, True),
)
DATA_SCRIPT = f"DATACLASSES = {DATACLASSES!r}\n" + r"""
import dataclasses, importlib, json
from rigd.control.signals import Constant
out = {}
for mod, name, kw, frozen in DATACLASSES:
    cls = getattr(importlib.import_module(mod), name)
    if kw.get("segments") == "constants":
        kw["segments"] = (Constant(1.0), Constant(2.0))
    obj = cls(**kw)
    first = dataclasses.fields(obj)[0].name
    try:
        setattr(obj, first, getattr(obj, first))
        assigned = "set"
    except AttributeError:  # a frozen one (dataclasses.FrozenInstanceError is one)
        assigned = "AttributeError"
    out[f"{mod}:{name}"] = {"fields": [f.name for f in dataclasses.fields(obj)  # compiled,
                                       if not f.name.startswith("_")],  # a private one is none
                            "repr": repr(obj), "equal": obj == cls(**kw),
                            "replaced": repr(dataclasses.replace(obj)), "assigned": assigned}
print(json.dumps(out))
"""


def test_compiled_and_pure_dataclasses_are_the_same_dataclasses(compiled_tick):
    """Compiled, the .pxd orders a Cython dataclass's fields (its declarations), pure Python the
    .py: the two must agree, or a positional argument or a repr would differ between builds.
    Frozen ones refuse an assignment in both. (A private field, OutputDO's gain cache, is no
    dataclass field to Python compiled, as it is no attribute: its name starts with "_".)"""
    fast, pure = (run_both_ways(DATA_SCRIPT, p) for p in (False, True))
    assert sorted(fast) == sorted(pure) == sorted(f"{m}:{c}" for m, c, _, _ in DATACLASSES)
    for mod, name, _, frozen in DATACLASSES:
        key = f"{mod}:{name}"
        assert fast[key] == pure[key], key
        assert fast[key]["equal"] and fast[key]["replaced"] == fast[key]["repr"], key
        assert fast[key]["assigned"] == ("AttributeError" if frozen else "set"), key
