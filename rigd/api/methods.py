"""The endpoint's methods by name: each one's params model (validated as the config is: the
strict Params base, errors in the config loader's wording, naming the field) and how it is
served. `commands.APPLY` holds what each loop command does; the server answers the rest.

kinds: "command" is queued and applied by the loop at its next tick (and may be scheduled in
[[commands]]); "query" is answered on the endpoint's thread from what the loop publishes;
"stream" starts notifications; "session" concerns the connection only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator

from rigd.control import controllers
from rigd.control.bounds import LEVEL_CM, YEAR_S
from rigd.control.controllers.open_loop import PumpSignal
from rigd.control.params import ExactInt, Params
from rigd.control.signal_spec import SignalSpec, constant_if_number
from .refused import Hello, Invalid, describe, fields_of, invalid, validate

__all__ = ["METHODS", "Hello", "Invalid", "Method", "describe", "fields_of", "invalid", "parse"]

Tank = Annotated[Literal[1, 2], ExactInt]  # not True, not 1.0
BLEND_S = 3600.0  # the longest fade of a switch [s]


class NoParams(Params):
    pass


class SetReference(Params):
    tank: Tank
    signal: SignalSpec = Field(description="a number (a constant) or any signal spec")
    at_s: float | None = Field(None, ge=0.0, le=YEAR_S, description="rig time it takes "
                               "effect; none: now")
    rate_cm_s: float | None = Field(None, gt=0.0, le=LEVEL_CM, description="move the reference "
                                    "to the new signal at most this fast, from its value at "
                                    "the change (yr_dot is this rate meanwhile); at most 1000 "
                                    "cm/s; none: at once")
    relative: bool = Field(False, description="the signal's time starts at 0 when it takes "
                           "effect (false: the [reference] timeline: rig time, or on a "
                           "resumed run the time the resumed references run on)")

    @field_validator("signal", mode="before")
    @classmethod
    def _number(cls, v: Any) -> Any:
        return constant_if_number(v)


class SetGains(Params):
    gains: dict[str, Any] = Field(default_factory=dict, description="any subset of the active "
                                  "law's gains, by name, validated by that law's model")
    reset: bool = Field(False, description="its adaptive state back to the initial values")


class SwitchController(Params):
    kind: Literal[controllers.tracking()]  # type: ignore[valid-type]
    gains: dict[str, Any] = Field(default_factory=dict, description="changes to that law's "
                                  "gains, as set_gains")
    blend_s: float | None = Field(None, ge=0.0, le=BLEND_S, description="fade-out of the "
                                  "offset at the switch, at most an hour; none: [api] blend_s")
    reset: bool = Field(False, description="its adaptive state from the initial values, even "
                        "if it ran earlier in this run")


class Manual(Params):
    u: list[PumpSignal] = Field(min_length=1, max_length=2, description="pump voltages [V], a "
                                "number or a signal for every pump, or one per pump (signal "
                                "time from the command); clamped to the pump range, and said")


class Note(Params):
    reason: str = Field("", max_length=500)


class Mark(Params):
    note: str = Field(min_length=1, max_length=2000)


class Subscribe(Params):
    rate_hz: float = Field(10.0, gt=0.0, le=100.0, description="samples per second of wall "
                           "time (the latest sample at each)")
    samples: bool = True
    events: bool = True


class Recent(Params):
    seconds: float = Field(120.0, gt=0.0, le=300.0, description="rig time back from the newest "
                           "sample [s]")


@dataclass(frozen=True)
class Method:
    name: str
    params: type[Params]
    kind: Literal["command", "query", "stream", "session"]
    doc: str

    @property
    def schedulable(self) -> bool:
        return self.kind == "command"


METHODS = {m.name: m for m in (
    Method("status", NoParams, "query", "state, rig time, law, gains, adaptive state, "
           "references, last sample, supervisor, loop statistics, log path, run metadata"),
    Method("summary", NoParams, "query", "the run summary so far (rigd run --json's object)"),
    Method("recent", Recent, "query", "the recent samples of t, y, yr, u (10 per second of "
           "wall time, at most 300 s): where a page's plots start"),
    Method("set_reference", SetReference, "command", "one tank's reference, now or at at_s"),
    Method("set_gains", SetGains, "command", "gains of the active law"),
    Method("switch_controller", SwitchController, "command", "another law, blended"),
    Method("manual", Manual, "command", "operator pump voltages, supervisor on"),
    Method("auto", NoParams, "command", "back to closed loop from manual"),
    Method("hold", Note, "command", "pumps to 0 V, the law paused, until resume"),
    Method("resume", NoParams, "command", "back from hold once the supervisor runs"),
    Method("stop", Note, "command", "the clean stop of SIGTERM"),
    Method("mark", Mark, "command", "a note in the log"),
    Method("subscribe", Subscribe, "stream", "sample and event notifications"),
    Method("hello", Hello, "session", "name the client; present the token (TCP, web)"),
)}


def parse(name: str, params: Any) -> Params:
    """params (a JSON object, or absent) validated by method `name`'s model; Invalid names the
    field."""
    return validate(name, METHODS[name].params, params)
