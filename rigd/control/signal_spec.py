"""TOML forms of the time signals (references and disturbances), validated by pydantic.

    { kind = "constant", value = 10.0 }
    { kind = "step", before = 0.0, after = 10.0, at_s = 5.0 }
    { kind = "sine", offset = 10.0, amplitude = 3.0, omega = 0.15 }          # rad/s
    { kind = "square", offset = 10.0, amplitude = 3.0, omega = 0.03 }
    { kind = "paper", name = "eq80" }                                        # (78)-(81)
    { kind = "staircase", start = 1.0, step = 0.5, step_s = 60.0, steps = 4, at_s = 0.0 }
    { kind = "prbs", low = 2.0, high = 3.5, bit_s = 5.0, order = 10, seed = 0 }  # m-sequence
    { kind = "chirp", offset = 3.0, amplitude = 1.0, f0_hz = 0.001, f1_hz = 0.05,
      duration_s = 600.0 }                                                   # linear sweep
    { kind = "piecewise", segments = [ { start_s = 0.0, kind = "constant", value = 10.0 },
                                       { start_s = 87.33, kind = "sine", offset = 10.0,
                                         amplitude = 3.0, omega = 0.15 } ] }
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

from pydantic import ConfigDict, Field, model_validator

from . import signals
from .bounds import ITEMS, LEVEL_CM, RATE_HZ, YEAR_S
from .params import At, Params

# Every field is bounded, and so is every value a signal reaches (span()): a signal's values
# are levels [cm] (references, output disturbances) or voltages [V] (open-loop pumps), at most
# bounds.LEVEL_CM (= bounds.VOLTS) either way; times at most bounds.YEAR_S; a time step (a
# stair, a bit, a sweep) at least one tick at the top rate (SHORT_S), so that t / step stays
# finite; frequencies at most OMEGA rad/s (HZ), so that omega t stays finite. A reference's
# span is then held to the levels the rig can have (Config, rigd.api).
Level = Annotated[float, Field(ge=-LEVEL_CM, le=LEVEL_CM)]
Time = Annotated[float, Field(ge=0.0, le=YEAR_S)]
OMEGA = 1e5
HZ = OMEGA / (2.0 * math.pi)
SHORT_S = 1.0 / RATE_HZ
Span = Annotated[float, Field(ge=SHORT_S, le=YEAR_S)]
Hz = Annotated[float, Field(ge=0.0, le=HZ, description="Hz, at most 1e5 rad/s")]
STEPS = 1_000_000  # a staircase's steps: more is no table of operating points
SEED = 2**32 - 1


class _Spec(Params):
    model_config = ConfigDict(frozen=True)  # merged with Params' strict settings

    def span(self) -> tuple[float, float]:
        """The lowest and highest value the signal reaches."""
        raise NotImplementedError

    def reach(self) -> str:
        """The fields span() comes from, for an error that names them."""
        raise NotImplementedError


def _about(offset: float, amplitude: float) -> tuple[float, float]:
    return offset - abs(amplitude), offset + abs(amplitude)


def within(spec: "SignalSpec", lo: float, hi: float, what: str) -> None:
    """At (at the spec; the message names its fields) when the signal reaches outside
    [lo, hi] (`what` says why that range)."""
    a, b = spec.span()
    if not (lo <= a and b <= hi):
        exc = At("spec", f"its {spec.reach()} reach [{a:g}, {b:g}], outside {what} "
                 f"[{lo:g}, {hi:g}]")
        exc.path = ()
        raise exc


class ConstantSpec(_Spec):
    kind: Literal["constant"]
    value: Level

    def build(self) -> signals.Signal:
        return signals.Constant(self.value)

    def span(self) -> tuple[float, float]:
        return self.value, self.value

    def reach(self) -> str:
        return "value"


class StepSpec(_Spec):
    kind: Literal["step"]
    before: Level = 0.0
    after: Level
    at_s: Time

    def build(self) -> signals.Signal:
        return signals.Step(self.before, self.after, self.at_s)

    def span(self) -> tuple[float, float]:
        return min(self.before, self.after), max(self.before, self.after)

    def reach(self) -> str:
        return "before/after"


class SineSpec(_Spec):
    kind: Literal["sine"]
    offset: Level = 0.0
    amplitude: Level
    omega: float = Field(ge=-OMEGA, le=OMEGA, description="rad/s, |omega| at most 1e5")
    phase: float = Field(0.0, ge=-1e3, le=1e3, description="rad")

    def build(self) -> signals.Signal:
        return signals.Sine(self.offset, self.amplitude, self.omega, self.phase)

    def span(self) -> tuple[float, float]:
        return _about(self.offset, self.amplitude)

    def reach(self) -> str:
        return "offset +- amplitude"


class SquareSpec(_Spec):
    kind: Literal["square"]
    offset: Level = 0.0
    amplitude: Level
    omega: float = Field(gt=0.0, le=OMEGA, description="rad/s, at most 1e5")
    phase: float = Field(0.0, ge=-1e3, le=1e3, description="rad")

    def build(self) -> signals.Signal:
        return signals.Square(self.offset, self.amplitude, self.omega, self.phase)

    def span(self) -> tuple[float, float]:
        return _about(self.offset, self.amplitude)

    def reach(self) -> str:
        return "offset +- amplitude"


class StaircaseSpec(_Spec):
    kind: Literal["staircase"]
    start: Level = 0.0
    step: Level
    step_s: Span
    steps: int = Field(1, ge=1, le=STEPS)
    at_s: Time = 0.0

    @model_validator(mode="after")
    def _reach(self) -> "StaircaseSpec":
        """The last stair, start + steps x step, is a value too (each field alone is bounded,
        their product need not be)."""
        last = self.start + self.steps * self.step
        if not -LEVEL_CM <= last <= LEVEL_CM:
            raise At("step", f"start + steps x step = {last:g} is beyond +-{LEVEL_CM:g}: "
                     f"the staircase reaches no such value")
        return self

    def build(self) -> signals.Signal:
        return signals.Staircase(self.start, self.step, self.step_s, self.steps, self.at_s)

    def span(self) -> tuple[float, float]:
        last = self.start + self.steps * self.step
        return min(self.start, last), max(self.start, last)

    def reach(self) -> str:
        return "start + steps x step"


class PrbsSpec(_Spec):
    kind: Literal["prbs"]
    low: Level
    high: Level
    bit_s: Span = Field(description="bit time (the shortest pulse)")
    order: int = Field(10, ge=min(signals.PRBS_TAPS), le=max(signals.PRBS_TAPS),
                       description="LFSR register length: the sequence repeats after "
                       "2^order - 1 bits")
    seed: int = Field(0, ge=0, le=SEED)
    at_s: Time = 0.0

    def build(self) -> signals.Signal:
        return signals.Prbs(self.low, self.high, self.bit_s, self.order, self.seed, self.at_s)

    def span(self) -> tuple[float, float]:
        return min(self.low, self.high), max(self.low, self.high)

    def reach(self) -> str:
        return "low/high"


class ChirpSpec(_Spec):
    kind: Literal["chirp"]
    offset: Level = 0.0
    amplitude: Level
    f0_hz: Hz
    f1_hz: Hz
    duration_s: Span = Field(description="sweep time from f0_hz to f1_hz")
    at_s: Time = 0.0

    def build(self) -> signals.Signal:
        return signals.Chirp(self.offset, self.amplitude, self.f0_hz, self.f1_hz,
                             self.duration_s, self.at_s)

    def span(self) -> tuple[float, float]:
        return _about(self.offset, self.amplitude)

    def reach(self) -> str:
        return "offset +- amplitude"


class PaperSpec(_Spec):
    kind: Literal["paper"]
    name: Literal["eq78", "eq79", "eq80", "eq81"]

    def build(self) -> signals.Signal:
        return signals.paper_preset(self.name)

    def span(self) -> tuple[float, float]:
        return _reached(self.build())

    def reach(self) -> str:
        return "the preset"


class _Segment(_Spec):
    start_s: Time


class ConstantSeg(_Segment, ConstantSpec): ...
class StepSeg(_Segment, StepSpec): ...
class SineSeg(_Segment, SineSpec): ...
class SquareSeg(_Segment, SquareSpec): ...
class PaperSeg(_Segment, PaperSpec): ...
class StaircaseSeg(_Segment, StaircaseSpec): ...
class PrbsSeg(_Segment, PrbsSpec): ...
class ChirpSeg(_Segment, ChirpSpec): ...


Segment = Annotated[Union[ConstantSeg, StepSeg, SineSeg, SquareSeg, PaperSeg, StaircaseSeg,
                          PrbsSeg, ChirpSeg], Field(discriminator="kind")]


class PiecewiseSpec(_Spec):
    kind: Literal["piecewise"]
    segments: list[Segment] = Field(min_length=1, max_length=ITEMS)

    def build(self) -> signals.Signal:
        segs = sorted(self.segments, key=lambda s: s.start_s)
        return signals.Piecewise(tuple(s.start_s for s in segs), tuple(s.build() for s in segs))

    def span(self) -> tuple[float, float]:
        spans = [s.span() for s in self.segments]
        return min(a for a, _ in spans), max(b for _, b in spans)

    def reach(self) -> str:
        return "a segment"


def _reached(sig: signals.Signal) -> tuple[float, float]:
    """The span of the paper's presets (constants, sines and squares, piecewise)."""
    if isinstance(sig, signals.Constant):
        return sig.value, sig.value
    if isinstance(sig, (signals.Sine, signals.Square)):
        return _about(sig.offset, sig.amplitude)
    spans = [_reached(s) for s in sig.segments]
    return min(a for a, _ in spans), max(b for _, b in spans)


SignalSpec = Annotated[Union[ConstantSpec, StepSpec, SineSpec, SquareSpec, PaperSpec,
                             StaircaseSpec, PrbsSpec, ChirpSpec, PiecewiseSpec],
                       Field(discriminator="kind")]


def constant_if_number(v: Any) -> Any:
    """A bare number as the constant spec it means (a reference: `tank1 = 8.0` in the config,
    `rigd ctl ref 1 8` on the API), so a bad spec's errors name only the spec's fields."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return {"kind": "constant", "value": v}
    return v


def build(spec: float | SignalSpec) -> signals.Signal:
    """A signal from its spec; a bare number is a constant (open-loop voltages take either)."""
    return signals.Constant(float(spec)) if isinstance(spec, (int, float)) else spec.build()
