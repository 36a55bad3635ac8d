"""rigd's config schema: one pydantic model per section, composed into Config.

Each section's model lives with what it configures (the laws' gains in their law modules, the
drivers' sections in rigd.drivers, [safety], [log] and [rerun] beside their code); this module
holds rigd's own sections and the composition. The defaults *are* the embedded default job: the
paper's real-time scenario (80)-(81) on the simulated coupled rig, both tanks, ABLSMC, virtual
clock (config/sim.toml spells it out).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

from pydantic import (BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationInfo, create_model,
                      field_validator, model_validator)

from rigd import drivers
from rigd.control import controllers
from rigd.control.bounds import (CHANNELS, LEVEL_CM, MIN_RATE_HZ, MODEL_K, PUMP_K_MIN, RATE_HZ,
                                 VOLTS, WAIT_S, YEAR_S)
from rigd.control.controllers.open_loop import OpenLoopGains, PumpSignal
from rigd.control.model import TankModel
from rigd.control.params import At, ExactInt, Params, empty_list, ordered
from rigd.control.signal_spec import PaperSpec, SignalSpec, constant_if_number, within
from rigd.drivers.emulators.config import EmulatorConfig
from rigd.drivers.sim.config import SimDriverConfig

from ..api.config import ApiConfig, ScheduledCommand, check_schedule
from .messages import UNKNOWN_KIND
from .run_meta import RunMeta
from ..safety.config import SafetyConfig
from ..service.state_config import StateConfig
from ..sinks.log_config import LogConfig, RerunConfig


FOREVER = "forever"  # rig.duration_s / --duration: a run without an end (docs/service.md)


class RigConfig(Params):
    tanks: Annotated[Literal[1, 2], ExactInt] = Field(
        2, description="active channels: tank 1, or tanks 1 and 2")
    duration_s: float | Literal["forever"] = Field(
        980.0, description='run length in rig time [s], at most a year (bounds.YEAR_S), or '
        '"forever": run until a stop command, a signal or a fault')

    @field_validator("duration_s", mode="before")
    @classmethod
    def _duration(cls, v: Any) -> Any:
        """One message for both spellings (a union would report each branch's complaint). A
        run that should not end says so in words: the year bound does not apply to them."""
        if v == FOREVER:
            return v
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= YEAR_S:
            raise ValueError(f"must be a finite number of seconds > 0 and <= {YEAR_S:.0f} (a "
                             f'year), or "{FOREVER}" for a run without an end')
        return float(v)

    @property
    def end_s(self) -> float:
        """The rig time the run ends at: duration_s, or inf for "forever"."""
        return math.inf if self.duration_s == FOREVER else self.duration_s


class LoopConfig(Params):
    rate_hz: float = Field(100.0, ge=MIN_RATE_HZ, le=RATE_HZ, description="loop rate, 1 Hz "
                           "(a tick within every timeout) to 20 kHz (a tick takes microseconds)")
    clock: Literal["wall", "virtual", "device"] = Field(
        "virtual", description="wall: absolute deadlines on time.monotonic_ns; virtual: as fast "
        "as possible; device: the driver's sample clock paces the loop (blocking read)")
    speed: float = Field(0.0, ge=0.0, le=1e6, description="virtual clock: 0 = as fast as "
                         "possible, else a multiple of real time, 0.01 (one tick of 1 s per "
                         "100 s) to 1e6")
    overrun: Literal["catch_up", "skip"] = Field(
        "catch_up", description="wall clock, deadline missed: run the missed ticks at once "
        "(catch_up) or drop them and realign to the next deadline (skip); both are counted")
    spin_us: float = Field(200.0, ge=0.0, le=1e6, description="wall clock: busy-wait this long "
                           "before each deadline instead of sleeping (at most 1 s, the longest "
                           "period)")
    # real-time settings (rigd/runtime/rt.py); the process-wide ones apply to wall and device clocks
    timer_slack_ns: int = Field(1, ge=0, le=10**9, description="prctl timer slack for sleeps, "
                                "0 = the kernel's default (50 us); at most 1 s")
    priority: int = Field(0, ge=0, le=99, description="SCHED_FIFO priority, 0 = normal "
                          "scheduling (a warning if not permitted)")
    cpus: list[Annotated[int, Field(ge=0, le=8191)]] = Field(
        default_factory=empty_list, max_length=8192, description="CPU affinity, [] = any (CPU "
        "numbers below Linux's largest NR_CPUS, 8192)")
    mlock: bool = Field(False, description="mlockall: no page faults on the tick")
    gc: Literal["freeze", "normal"] = Field(
        "freeze", description="freeze: what is alive after start-up is never scanned in the run "
        "(collected once, then no automatic collections); the young generation collected in "
        "a tick's slack")
    gc_every_s: float = Field(1.0, gt=0.0, le=3600.0, description="gc freeze: at most one "
                              "collection per this many seconds (at most an hour)")
    gc_budget_us: float = Field(300.0, ge=0.0, le=1e6, description="gc freeze: collect only in "
                                "a slack at least this long (at most 1 s)")
    switch_interval_us: float = Field(500.0, ge=0.0, le=1e6, description="sys.setswitchinterval: "
                                      "longest wait of the tick for the GIL held by a sink "
                                      "thread, 0 = Python's default (5 ms); at most 1 s")
    device_timeout_s: float = Field(0.5, gt=0.0, le=WAIT_S, description="device clock: no "
                                    "sample for this long is a link fault (exit 3); at most a "
                                    "minute (bounds.WAIT_S)")
    progress_s: float = Field(2.0, ge=0.0, le=3600.0, description="wall seconds between "
                              "progress lines, 0 = none; at most an hour")

    @field_validator("speed")
    @classmethod
    def _speed(cls, v: float) -> float:
        if 0.0 < v < 0.01:
            raise ValueError(f"must be 0 (as fast as possible) or at least 0.01: at {v:g} x "
                             f"real time a tick would take hours")
        return v


class ModelConfig(Params):
    """The controllers' nominal model (74); on the real rig, from `rigd identify`. Each |k| is
    at most bounds.MODEL_K, 50 times the 33-230's."""

    k1: float = Field(-0.1795, ge=-MODEL_K, le=MODEL_K, description="tank 1 outflow [cm^0.5/s]")
    k2: float = Field(0.1944, ge=PUMP_K_MIN, le=MODEL_K, description="pump 1 gain [cm/s per "
                      "V]")
    k3: float = Field(-0.1795, ge=-MODEL_K, le=MODEL_K, description="tank 2 outflow [cm^0.5/s]")
    k4: float = Field(0.1944, ge=PUMP_K_MIN, le=MODEL_K, description="pump 2 gain [cm/s per "
                      "V]")
    x0: list[Annotated[float, Field(ge=-LEVEL_CM, le=LEVEL_CM)]] = Field(
        default_factory=lambda: [0.0, 0.0], max_length=CHANNELS,
        description="initial xhat [cm], one per tank")


class ObserverConfig(Params):
    alpha: float = Field(15.0, gt=0.0, le=1e4, description="DO bandwidth [1/s] (Example 1's "
                         "value; the paper gives none for the closed loops); at most 1e4, "
                         "half the top loop rate")


class PumpsConfig(Params):
    u_min: float = Field(0.0, ge=-VOLTS, le=VOLTS, description="lowest pump command [V]")
    u_max: float = Field(12.0, ge=-VOLTS, le=VOLTS, description="highest pump command [V] "
                         "(at most bounds.VOLTS, paper-table3.toml's unsaturated pumps)")

    @model_validator(mode="after")
    def _order(self) -> "PumpsConfig":
        ordered(self, "u_min", "u_max")
        return self


class ControllerBase(Params):
    """[controller]: the active law's `kind`, and one table of gains per law
    ([controller.ablsmc], [controller.asmc], ...), each validated by its law's own model with
    Table 2 as the defaults. A switch of kind takes the chosen law's table whole."""

    model_config = ConfigDict(populate_by_name=True)  # merged with Params' strict settings

    def gains(self) -> Params:
        """The active law's gains."""
        return getattr(self, _FIELD[self.kind])

    def table(self, kind: str) -> Params:
        """The gains table of law `kind` (a live switch of law starts from it)."""
        return getattr(self, _FIELD[kind])


def _field_name(kind: str) -> str:
    return kind if kind.isidentifier() and kind != "kind" else f"law_{kind.replace('-', '_')}"


_FIELD = {k: _field_name(k) for k in controllers.kinds()}


def _controller_model() -> type[ControllerBase]:
    """The [controller] model for the laws the registry knows (built-ins and plugins)."""
    tables = {}
    for kind, name in _FIELD.items():
        law = controllers.law(kind)
        tables[name] = (law.params, Field(default_factory=law.params, alias=kind,
                                          description=law.title))
    return create_model("ControllerConfig", __base__=ControllerBase,
                        kind=(Literal[tuple(_FIELD)], Field(
                            "ablsmc", description="the active control law")),
                        **tables)


ControllerConfig = _controller_model()
DRIVER_KINDS = drivers.config_models()  # kind -> its [driver] model, from the registry


class UnknownDriverConfig(BaseModel):
    """[driver] of a kind no installed driver has: refused, naming the known kinds, except in
    a log's stored config (validation context STORED), which keeps it as stored: it was
    validated when the run ran, and reading the log needs no driver."""

    model_config = ConfigDict(extra="allow")

    kind: str

    @model_validator(mode="after")
    def _known(self, info: ValidationInfo) -> "UnknownDriverConfig":
        if not (info.context or {}).get(STORED):
            raise ValueError(f"unknown driver kind {self.kind!r}; known: "
                             f"{', '.join(DRIVER_KINDS)}")
        return self


def _driver_tag(v: Any) -> str:
    kind = v.get("kind") if isinstance(v, dict) else getattr(v, "kind", None)
    return kind if isinstance(kind, str) and kind in DRIVER_KINDS else UNKNOWN_KIND


# one member per registered kind (built-ins and plugins alike), chosen by `kind`
AnyDriverConfig = Annotated[Union[tuple(Annotated[m, Tag(k)] for k, m in DRIVER_KINDS.items())
                                  + (Annotated[UnknownDriverConfig, Tag(UNKNOWN_KIND)],)],
                            Discriminator(_driver_tag)]


class ReferenceConfig(Params):
    tank1: SignalSpec = PaperSpec(kind="paper", name="eq80")
    tank2: SignalSpec = PaperSpec(kind="paper", name="eq81")

    @field_validator("tank1", "tank2", mode="before")
    @classmethod
    def _number(cls, v: Any) -> Any:
        return constant_if_number(v)


class OpenLoopConfig(OpenLoopGains):
    """Before until_s the pumps follow u, the open_loop law's signals (the real-time run holds
    ~1 cm); then the configured law starts from them. until_s >= rig.duration_s keeps the whole
    run open, its last tick included."""

    until_s: float = Field(40.0, ge=0.0, le=YEAR_S, description="rig time the loop closes [s]")
    u: list[PumpSignal] = Field(default_factory=lambda: [0.9234, 0.9234], min_length=1,
                                max_length=CHANNELS, description="open-loop pump voltages [V], "
                                "a number or a signal per tank; 0.9234 V holds 1 cm")


class MetricsConfig(Params):
    window_s: tuple[Annotated[float, Field(ge=0.0, le=YEAR_S)],
                    Annotated[float, Field(ge=0.0, le=YEAR_S)]] = Field(
        (40.0, 900.0), strict=False, description="ss_eRMS window [start, end] in rig time [s]")
    sample_s: float = Field(0.1, ge=1e-5, le=3600.0, description="sampling of ||u||2 and TV "
                            "(paper: 0.1 s) [s]; 10 us (below the top loop period) to an hour")


class Config(Params):
    run: RunMeta = RunMeta()  # experiment metadata: stored in the log, shown, never acted on
    rig: RigConfig = RigConfig()
    loop: LoopConfig = LoopConfig()
    model: ModelConfig = ModelConfig()
    observer: ObserverConfig = ObserverConfig()
    pumps: PumpsConfig = PumpsConfig()
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    reference: ReferenceConfig = ReferenceConfig()
    open_loop: OpenLoopConfig = OpenLoopConfig()
    metrics: MetricsConfig = MetricsConfig()
    safety: SafetyConfig = SafetyConfig()
    log: LogConfig = Field(default_factory=LogConfig)  # reads $RIGD_LOG_DIR when loading
    rerun: RerunConfig = RerunConfig()
    state: StateConfig = StateConfig()
    driver: AnyDriverConfig = SimDriverConfig()
    api: ApiConfig = ApiConfig()
    emulator: EmulatorConfig | None = Field(None, description="[emulator]: what `rigd emulate` "
                                            "plays behind [driver] (HIL tests, rehearsals); "
                                            "the daemon never reads it")
    commands: list[ScheduledCommand] = Field(default_factory=empty_list, description=(
        "[[commands]]: live commands at set rig times (rigd.api)"))

    @model_validator(mode="before")
    @classmethod
    def _emulator_moved(cls, raw: Any, info: ValidationInfo) -> Any:
        """[driver.emulator] was the emulator's table before it had its own: a log's stored
        config moves it, a user's file is told where it went."""
        driver = raw.get("driver") if isinstance(raw, dict) else None
        if not (isinstance(driver, dict) and "emulator" in driver):
            return raw
        if not (info.context or {}).get(STORED):
            raise At("driver.emulator", "moved: the emulator's settings are the top-level "
                     "[emulator] table (rename [driver.emulator] to [emulator], "
                     "--set driver.emulator.X to --set emulator.X); a driver reads none of them")
        raw = {**raw, "driver": {k: v for k, v in driver.items() if k != "emulator"}}
        stored = driver["emulator"] if isinstance(driver["emulator"], dict) else {}
        emulator = {k: v for k, v in stored.items() if k != "in_process"}  # no driver starts one
        return {**raw, "emulator": raw.get("emulator", emulator)}

    @model_validator(mode="after")
    def _consistent(self, info: ValidationInfo) -> "Config":
        n = self.rig.tanks
        if self.emulator is not None:
            try:
                self.emulator.check(self.driver, n)
            except At as exc:
                raise At(".".join(("emulator", *exc.path)), str(exc)) from None
        if len(self.model.x0) < n:
            raise At("model.x0", f"needs {n} level(s) (rig.tanks), has {len(self.model.x0)}")
        if hasattr(self.driver, "check_tanks"):  # the driver has what n tanks need
            try:
                self.driver.check_tanks(n)
            except At as exc:
                raise At(".".join(("driver", *exc.path)), str(exc)) from None
            except ValueError as exc:
                raise At("driver", str(exc)) from None
        kind = self.controller.kind
        for where, law, section in (  # so have the open-loop phase and the active law
                ("open_loop", controllers.law("open_loop"), self.open_loop),
                (f"controller.{kind}", controllers.law(kind), self.controller.gains())):
            if law.check is not None:
                try:
                    law.check(section, n)
                except At as exc:
                    raise At(".".join((where, *exc.path)), str(exc)) from None
        check_schedule(self.commands, kind, self.controller, n)
        self._references_reachable(n)
        self._gains_start_below_gain_max(n)
        a, b = self.metrics.window_s
        if b <= a:
            raise At("metrics.window_s", f"must be [start, end] with end > start, got [{a}, {b}]")
        lo, hi = self.safety.pump_range(self.pumps.u_min, self.pumps.u_max)
        if lo >= hi:
            raise At("safety", f"the safety pump range [{lo}, {hi}] is empty (safety.u_min / "
                     f"u_max default to pumps.u_min / u_max)")
        if (not self.safety.enabled and getattr(type(self.driver), "hardware", True)
                and not (info.context or {}).get(UNSUPERVISED)):
            raise At("safety.enabled", f"false is refused with driver.kind = "
                     f"{self.driver.kind!r}: with no supervisor, a NaN or runaway command "
                     f"reaches the pumps. Only the sim driver runs without it, unless the "
                     f"command line says --allow-unsupervised-hardware")
        return self

    def _references_reachable(self, n: int) -> None:
        """Each reference, configured or scheduled, stays within the levels the rig can have
        (safety.level_range): At names the spec's field."""
        lo, hi = self.safety.level_range()
        what = "the levels a reference may ask for (safety y_min to level_high)"
        specs = [(("reference", f"tank{i + 1}"), s)
                 for i, s in enumerate((self.reference.tank1, self.reference.tank2)[:n])]
        specs += [(("commands", i, "params", "signal"), e.params.signal)
                  for i, e in enumerate(self.commands) if e.method == "set_reference"]
        for where, spec in specs:
            try:
                within(spec, lo, hi, what)
            except At as exc:
                exc.path = (*where, *exc.path)
                raise

    def _gains_start_below_gain_max(self, n: int) -> None:
        """A built-in adaptive law whose initial gains (beta0, kappa0) lie above safety.gain_max
        would trip gain_bound on the first tick: gains validation accepts but that cannot run.
        At names the law's table; a plugin law is left to the supervisor."""
        kind = self.controller.kind
        if not self.safety.enabled or kind not in controllers.BUILTIN:
            return
        m = self.model
        model = TankModel((m.k1, m.k3)[:n], (m.k2, m.k4)[:n])
        law = controllers.law(kind).make(self.controller.gains(), model, 1.0 / self.loop.rate_hz)
        peak = law.peak_gain()
        if peak > self.safety.gain_max:
            raise At(f"controller.{kind}", f"its initial adaptive gains ({law.state()}) exceed "
                     f"safety.gain_max ({self.safety.gain_max:g}): the gain bound would trip on "
                     f"the first tick; lower beta0 / kappa0 or raise safety.gain_max")


STORED = "stored"
"""Validation context key: the config comes from a log (rigd.config.from_log)."""
UNSUPERVISED = "unsupervised_hardware"
"""Validation context key: True lets safety.enabled = false pass with a hardware driver (the
CLI's --allow-unsupervised-hardware; replay of a log of such a run, which touches no hardware)."""
