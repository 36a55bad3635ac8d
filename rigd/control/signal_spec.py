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

from typing import Annotated, Literal, Union

from pydantic import ConfigDict, Field

from . import signals
from .bounds import ITEMS, LEVEL_CM, YEAR_S
from .params import Params

# signal values are levels [cm] (references, output disturbances): at most bounds.LEVEL_CM;
# times at most bounds.YEAR_S; frequencies at most OMEGA, so that omega t stays finite
Level = Annotated[float, Field(ge=-LEVEL_CM, le=LEVEL_CM)]
Time = Annotated[float, Field(ge=0.0, le=YEAR_S)]
OMEGA = 1e5


class _Spec(Params):
    model_config = ConfigDict(frozen=True)  # merged with Params' strict settings


class ConstantSpec(_Spec):
    kind: Literal["constant"]
    value: Level

    def build(self) -> signals.Signal:
        return signals.Constant(self.value)


class StepSpec(_Spec):
    kind: Literal["step"]
    before: Level = 0.0
    after: Level
    at_s: Time

    def build(self) -> signals.Signal:
        return signals.Step(self.before, self.after, self.at_s)


class SineSpec(_Spec):
    kind: Literal["sine"]
    offset: Level = 0.0
    amplitude: Level
    omega: float = Field(ge=-OMEGA, le=OMEGA, description="rad/s, |omega| at most 1e5")
    phase: float = Field(0.0, ge=-1e3, le=1e3, description="rad")

    def build(self) -> signals.Signal:
        return signals.Sine(self.offset, self.amplitude, self.omega, self.phase)


class SquareSpec(_Spec):
    kind: Literal["square"]
    offset: Level = 0.0
    amplitude: Level
    omega: float = Field(gt=0.0, le=OMEGA, description="rad/s, at most 1e5")
    phase: float = Field(0.0, ge=-1e3, le=1e3, description="rad")

    def build(self) -> signals.Signal:
        return signals.Square(self.offset, self.amplitude, self.omega, self.phase)


class StaircaseSpec(_Spec):
    kind: Literal["staircase"]
    start: float = 0.0
    step: float
    step_s: float = Field(gt=0.0)
    steps: int = Field(1, ge=1)
    at_s: float = Field(0.0, ge=0.0)

    def build(self) -> signals.Signal:
        return signals.Staircase(self.start, self.step, self.step_s, self.steps, self.at_s)


class PrbsSpec(_Spec):
    kind: Literal["prbs"]
    low: float
    high: float
    bit_s: float = Field(gt=0.0, description="bit time (the shortest pulse)")
    order: int = Field(10, ge=min(signals.PRBS_TAPS), le=max(signals.PRBS_TAPS),
                       description="LFSR register length: the sequence repeats after "
                       "2^order - 1 bits")
    seed: int = Field(0, ge=0)
    at_s: float = Field(0.0, ge=0.0)

    def build(self) -> signals.Signal:
        return signals.Prbs(self.low, self.high, self.bit_s, self.order, self.seed, self.at_s)


class ChirpSpec(_Spec):
    kind: Literal["chirp"]
    offset: float = 0.0
    amplitude: float
    f0_hz: float = Field(ge=0.0)
    f1_hz: float = Field(ge=0.0)
    duration_s: float = Field(gt=0.0, description="sweep time from f0_hz to f1_hz")
    at_s: float = Field(0.0, ge=0.0)

    def build(self) -> signals.Signal:
        return signals.Chirp(self.offset, self.amplitude, self.f0_hz, self.f1_hz,
                             self.duration_s, self.at_s)


class PaperSpec(_Spec):
    kind: Literal["paper"]
    name: Literal["eq78", "eq79", "eq80", "eq81"]

    def build(self) -> signals.Signal:
        return signals.paper_preset(self.name)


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


SignalSpec = Annotated[Union[ConstantSpec, StepSpec, SineSpec, SquareSpec, PaperSpec,
                             StaircaseSpec, PrbsSpec, ChirpSpec, PiecewiseSpec],
                       Field(discriminator="kind")]


def build(spec: float | SignalSpec) -> signals.Signal:
    """A signal from its spec; a bare number is a constant (open-loop voltages take either)."""
    return signals.Constant(float(spec)) if isinstance(spec, (int, float)) else spec.build()
