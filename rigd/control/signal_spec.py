"""TOML forms of the time signals (references and disturbances), validated by pydantic.

    { kind = "constant", value = 10.0 }
    { kind = "step", before = 0.0, after = 10.0, at_s = 5.0 }
    { kind = "sine", offset = 10.0, amplitude = 3.0, omega = 0.15 }          # rad/s
    { kind = "square", offset = 10.0, amplitude = 3.0, omega = 0.03 }
    { kind = "paper", name = "eq80" }                                        # (78)-(81)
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


class PaperSpec(_Spec):
    kind: Literal["paper"]
    name: Literal["eq78", "eq79", "eq80", "eq81"]

    def build(self) -> signals.Signal:
        return signals.paper_preset(self.name)


SimpleSpec = Annotated[Union[ConstantSpec, StepSpec, SineSpec, SquareSpec, PaperSpec],
                       Field(discriminator="kind")]


class _Segment(_Spec):
    start_s: Time


class ConstantSeg(_Segment, ConstantSpec): ...
class StepSeg(_Segment, StepSpec): ...
class SineSeg(_Segment, SineSpec): ...
class SquareSeg(_Segment, SquareSpec): ...
class PaperSeg(_Segment, PaperSpec): ...


Segment = Annotated[Union[ConstantSeg, StepSeg, SineSeg, SquareSeg, PaperSeg],
                    Field(discriminator="kind")]


class PiecewiseSpec(_Spec):
    kind: Literal["piecewise"]
    segments: list[Segment] = Field(min_length=1, max_length=ITEMS)

    def build(self) -> signals.Signal:
        segs = sorted(self.segments, key=lambda s: s.start_s)
        return signals.Piecewise(tuple(s.start_s for s in segs), tuple(s.build() for s in segs))


SignalSpec = Annotated[Union[ConstantSpec, StepSpec, SineSpec, SquareSpec, PaperSpec,
                             PiecewiseSpec], Field(discriminator="kind")]
