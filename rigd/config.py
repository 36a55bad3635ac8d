"""rigd's one config model: TOML -> pydantic, validated before any hardware is touched.

The defaults *are* the embedded default job: the paper's real-time scenario (80)-(81) on the
simulated coupled rig, both tanks, ABLSMC, virtual clock (config/sim.toml spells it out).
Every error names the file, the field path and what was expected (ConfigError).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import (BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationError,
                      model_validator)

from rigd.drivers.can.config import CanDriverConfig
from rigd.drivers.plugin_config import PluginDriverConfig
from rigd.drivers.modbus.config import ModbusDriverConfig
from rigd.drivers.serial.config import SerialDriverConfig
from rigd.drivers.sim.config import SimDriverConfig

from .safety_config import SafetyConfig
from .sinks.log_config import LogConfig, RerunConfig
from .signal_spec import PaperSpec, SignalSpec


class ConfigError(Exception):
    """A config that cannot run; the message is ready for the user (no traceback)."""


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)  # nan/inf: a config error


class RigConfig(_M):
    tanks: Literal[1, 2] = Field(2, description="active channels: tank 1, or tanks 1 and 2")
    duration_s: float = Field(980.0, gt=0.0, description="run length in rig time")


class LoopConfig(_M):
    rate_hz: float = Field(100.0, gt=0.0, le=20000.0)
    clock: Literal["wall", "virtual", "device"] = Field(
        "virtual", description="wall: absolute deadlines on time.monotonic_ns; virtual: as fast "
        "as possible; device: the driver's sample clock paces the loop (blocking read)")
    speed: float = Field(0.0, ge=0.0, description="virtual clock: 0 = as fast as possible, "
                         "else a multiple of real time")
    overrun: Literal["catch_up", "skip"] = Field(
        "catch_up", description="wall clock, deadline missed: run the missed ticks at once "
        "(catch_up) or drop them and realign to the next deadline (skip); both are counted")
    spin_us: float = Field(200.0, ge=0.0, description="wall clock: busy-wait this long before "
                           "each deadline instead of sleeping")
    # real-time settings (rigd/rt.py); the process-wide ones apply to wall and device clocks
    timer_slack_ns: int = Field(1, ge=0, description="prctl timer slack for sleeps, 0 = the "
                                "kernel's default (50 us)")
    priority: int = Field(0, ge=0, le=99, description="SCHED_FIFO priority, 0 = normal "
                          "scheduling (a warning if not permitted)")
    cpus: list[int] = Field(default_factory=list, description="CPU affinity, [] = any")
    mlock: bool = Field(False, description="mlockall: no page faults on the tick")
    gc: Literal["freeze", "normal"] = Field(
        "freeze", description="freeze: gc.freeze() after start-up, no automatic collections; "
        "young generations collected in a tick's slack")
    gc_every_s: float = Field(1.0, gt=0.0, description="gc freeze: at most one collection per "
                              "this many seconds")
    gc_budget_us: float = Field(300.0, ge=0.0, description="gc freeze: collect only in a slack "
                                "at least this long")
    switch_interval_us: float = Field(500.0, ge=0.0, description="sys.setswitchinterval: "
                                      "longest wait of the tick for the GIL held by a sink "
                                      "thread, 0 = Python's default (5 ms)")
    device_timeout_s: float = Field(0.5, gt=0.0, description="device clock: no sample for this "
                                    "long is a link fault (exit 3)")
    progress_s: float = Field(2.0, ge=0.0, description="wall seconds between progress lines, "
                              "0 = none")


class ModelConfig(_M):
    """The controllers' nominal model (74); on the real rig, from `rigd identify`."""

    k1: float = -0.1795
    k2: float = Field(0.1944, gt=0.0)
    k3: float = -0.1795
    k4: float = Field(0.1944, gt=0.0)
    x0: list[float] = Field(default_factory=lambda: [0.0, 0.0], description="initial xhat [cm]")


class ObserverConfig(_M):
    alpha: float = Field(15.0, gt=0.0, description="DO bandwidth [1/s] (Example 1's value; "
                         "the paper gives none for the closed loops)")


class PumpsConfig(_M):
    u_min: float = 0.0
    u_max: float = 12.0

    @model_validator(mode="after")
    def _order(self) -> "PumpsConfig":
        if self.u_min >= self.u_max:
            raise ValueError(f"u_min ({self.u_min}) must be below u_max ({self.u_max})")
        return self


class AblsmcConfig(_M):
    kind: Literal["ablsmc"]
    C: float = Field(30.5, gt=0.0)
    w: float = Field(0.15, gt=0.0)
    rho1: float = Field(0.05, gt=0.0)
    rho2: float = Field(0.12, gt=0.0)
    beta0: float = Field(0.5, ge=0.0)
    kappa0: float = Field(0.5, gt=0.0)
    beta_max: float = Field(1000.0, gt=0.0, description="adaptive gain bound")
    kappa_max: float = Field(1000.0, gt=0.0, description="adaptive gain bound")
    dydu: Literal["G", "G_Ts", "constant"] = Field(
        "G", description="dy/du in S = C (dy/du) (CG)^-1 of (44)-(45): G gives S = I, G_Ts gives "
        "S = Ts I, constant gives S = dydu_value / g")
    dydu_value: float = Field(1.0, gt=0.0)
    per_tank: bool = Field(False, description="one set of adaptive gains per tank "
                           "(printed form: shared)")


class AsmcConfig(_M):
    kind: Literal["asmc"]
    C: float = Field(0.1, gt=0.0)
    w: float = Field(1.1, gt=0.0)
    delta: float = Field(10.15, gt=0.0)
    beta0: float = Field(0.5, ge=0.0)
    beta_max: float = Field(1000.0, gt=0.0)
    per_tank: bool = False


class Dobsmc35Config(_M):
    kind: Literal["dobsmc35"]
    C: float = Field(5.0, gt=0.0)
    omega: float = Field(10.5, gt=0.0)


class Dobsmc36Config(_M):
    kind: Literal["dobsmc36"]
    C: float = Field(10.5, gt=0.0)
    omega1: float = Field(0.5, gt=0.0)
    omega2: float = Field(5.5, gt=0.0)
    lambda_: float = Field(0.9, gt=0.0, alias="lambda")

    model_config = ConfigDict(populate_by_name=True)  # merged with _M's strict settings


class NdosmcConfig(_M):
    kind: Literal["ndosmc"]
    C: float = Field(2.5, gt=0.0)
    omega: float = Field(10.25, gt=0.0)


ControllerConfig = Annotated[Union[AblsmcConfig, AsmcConfig, Dobsmc35Config, Dobsmc36Config,
                                   NdosmcConfig], Field(discriminator="kind")]
DriverConfig = Annotated[Union[SimDriverConfig, SerialDriverConfig, ModbusDriverConfig,
                               CanDriverConfig], Field(discriminator="kind")]


def _by_kind(union: Any) -> dict[str, type[BaseModel]]:
    """kind -> model of a discriminated union of config models."""
    return {k: m for m in union.__origin__.__args__
            for k in m.model_fields["kind"].annotation.__args__}


_KINDS = {"controller": _by_kind(ControllerConfig), "driver": _by_kind(DriverConfig)}


def _driver_tag(v: Any) -> str:
    kind = v.get("kind") if isinstance(v, dict) else getattr(v, "kind", None)
    return "plugin" if isinstance(kind, str) and kind not in _KINDS["driver"] else "builtin"


# built-in drivers by their discriminated union; any other kind through its entry point
AnyDriverConfig = Annotated[Union[Annotated[DriverConfig, Tag("builtin")],
                                  Annotated[PluginDriverConfig, Tag("plugin")]],
                            Discriminator(_driver_tag)]


class ReferenceConfig(_M):
    tank1: SignalSpec = PaperSpec(kind="paper", name="eq80")
    tank2: SignalSpec = PaperSpec(kind="paper", name="eq81")


class OpenLoopConfig(_M):
    """Before until_s the pumps get the fixed voltages u (the real-time run holds ~1 cm)."""

    until_s: float = Field(40.0, ge=0.0)
    u: list[float] = Field(default_factory=lambda: [0.9234, 0.9234],
                           description="open-loop pump voltages [V]; 0.9234 V holds 1 cm")


class MetricsConfig(_M):
    window_s: tuple[float, float] = Field((40.0, 900.0), description="ss_eRMS window")
    sample_s: float = Field(0.1, gt=0.0, description="sampling of ||u||2 and TV (paper: 0.1 s)")


class Config(_M):
    rig: RigConfig = RigConfig()
    loop: LoopConfig = LoopConfig()
    model: ModelConfig = ModelConfig()
    observer: ObserverConfig = ObserverConfig()
    pumps: PumpsConfig = PumpsConfig()
    controller: ControllerConfig = AblsmcConfig(kind="ablsmc")
    reference: ReferenceConfig = ReferenceConfig()
    open_loop: OpenLoopConfig = OpenLoopConfig()
    metrics: MetricsConfig = MetricsConfig()
    safety: SafetyConfig = SafetyConfig()
    log: LogConfig = LogConfig()
    rerun: RerunConfig = RerunConfig()
    driver: AnyDriverConfig = SimDriverConfig()

    @model_validator(mode="after")
    def _consistent(self) -> "Config":
        n = self.rig.tanks
        if len(self.open_loop.u) < n:
            raise ValueError(f"open_loop.u needs {n} voltage(s), has {len(self.open_loop.u)}")
        if len(self.model.x0) < n:
            raise ValueError(f"model.x0 needs {n} level(s), has {len(self.model.x0)}")
        if hasattr(self.driver, "check_tanks"):  # the driver has what n tanks need
            self.driver.check_tanks(n)
        a, b = self.metrics.window_s
        if b <= a:
            raise ValueError(f"metrics.window_s must be [start, end] with end > start, got "
                             f"[{a}, {b}]")
        lo, hi = self.safety.pump_range(self.pumps.u_min, self.pumps.u_max)
        if lo >= hi:
            raise ValueError(f"safety pump range [{lo}, {hi}] is empty (safety.u_min/u_max "
                             f"default to pumps.u_min/u_max)")
        return self


# ---- loading ---------------------------------------------------------------------------------

def _parse_value(text: str) -> Any:
    """A --set value is a TOML value (number, bool, string, array, inline table) or a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_set(raw: dict, assignment: str) -> None:
    """Apply one `--set a.b=v` to the raw TOML dict (before validation)."""
    key, sep, value = assignment.partition("=")
    key = key.strip()
    if not sep or not key or any(not p for p in key.split(".")):
        raise ConfigError(f"--set {assignment!r}: expected KEY.PATH=VALUE, e.g. loop.rate_hz=1000")
    node = raw
    parts = key.split(".")
    for p in parts[:-1]:
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"--set {key}: {p!r} is a value, not a table")
        node = nxt
    node[parts[-1]] = _parse_value(value.strip())
    if len(parts) == 2 and parts[1] == "kind" and parts[0] in _KINDS:
        # switching kind keeps only the keys the new kind can take: its defaults apply
        section = raw[parts[0]]
        for k in [k for k in section if k != "kind"]:
            if k not in _kind_fields(parts[0], section["kind"]):
                del section[k]


def _kind_fields(section: str, kind: Any) -> set[str]:
    """The keys (by alias) that the `kind` member of a section's union accepts."""
    m = _KINDS[section].get(kind)
    return {f.alias or n for n, f in m.model_fields.items()} if m is not None else set()


def _loc(loc: tuple, raw: dict) -> str:
    """Field path for an error location; drops pydantic's union tags (controller.ablsmc.C)."""
    out: list[str] = []
    node: Any = raw
    for part in loc:
        if isinstance(part, int):
            out[-1:] = [f"{out[-1]}[{part}]" if out else f"[{part}]"]
            node = node[part] if isinstance(node, list) and part < len(node) else None
            continue
        if isinstance(node, dict) and part not in node and node.get("kind") == part:
            continue  # discriminator tag, not a key
        if isinstance(node, dict) and part not in node and (
                part in ("builtin", "plugin") or part.startswith(("function-", "tagged"))):
            continue  # the driver section's builtin/plugin tag, or a validator wrapper
        out.append(part)
        node = node.get(part) if isinstance(node, dict) else None
    return ".".join(out) or "(top level)"


def format_validation(err: ValidationError, source: str, raw: dict) -> str:
    lines = []
    for e in err.errors():
        path = _loc(tuple(e["loc"]), raw)
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown key (not in rigd's config; check the spelling)"
        elif e["type"] == "union_tag_invalid":
            msg = f"unknown kind {e['input'].get('kind')!r}; expected {e['ctx']['expected_tags']}"
        elif e["type"] == "union_tag_not_found":
            msg = f"missing 'kind'; expected {e['ctx'].get('discriminator', 'kind')}"
        elif "input" in e and not isinstance(e["input"], dict):
            msg = f"{msg} (got {e['input']!r})"
        lines.append(f"{source}: {path}: {msg}")
    return "\n".join(lines)


def load(path: str | Path | None, sets: list[str] | None = None) -> Config:
    """Read, override and validate a config. path None means the embedded default."""
    source = str(path) if path is not None else "(default config)"
    raw: dict = {}
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(f"{source}: no such file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{source}: cannot read: {exc}") from None
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    for s in sets or []:
        apply_set(raw, s)
    for section, kind in (("controller", "ablsmc"), ("driver", "sim")):
        if isinstance(raw.get(section), dict):
            raw[section].setdefault("kind", kind)  # a partial section keeps the default kind
    if sets:
        source += " with --set " + " ".join(sets)
    try:
        return Config.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(format_validation(exc, source, raw)) from None


def dump(cfg: Config) -> str:
    """The resolved config as TOML (what `rigd check` prints and the log stores)."""
    import tomli_w

    return tomli_w.dumps(cfg.model_dump(mode="json", by_alias=True, exclude_none=True))
