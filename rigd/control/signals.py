"""Time signals: reference profiles and disturbance profiles.

Each signal maps rig time t [s] to (value, derivative). References use the value as yr and the
derivative as yr_dot; the simulated rig uses the same signals as external disturbances (79);
the open-loop law drives the pumps with them (step, staircase, PRBS, chirp: a step test or an
identification run).
Pure functions of t: no state, so replay and offline simulation see exactly what the daemon saw.

Each profile is a `Profile`: a frozen dataclass, compiled (rigd/accel.py) an extension type whose
`at(t)` the loop calls as C (loop.pxd cimports the type; signals.pxd declares it), its fields C
doubles where its arithmetic reads them. Called, `signal(t)` is `at(t)` as a tuple: anything else
that maps t to (value, derivative), such as the API's ramps and shifts, is a signal too.
"""

from __future__ import annotations

import math
from typing import Protocol, Sequence

import cython
from cython.cimports.libc.math import cos, floor, sin  # math's in Python, C's when compiled

# pi as a C double when compiled: math.pi in an expression is a module lookup and Python float
# arithmetic at each call
PI = cython.declare(cython.double, math.pi)


class Signal(Protocol):
    def __call__(self, t: float) -> tuple[float, float]:
        """Value and time derivative at rig time t."""
        ...


@cython.cclass
class Profile:
    """The base of rigd's own signals: `at(t)`, a C call from the loop when compiled (so a
    subclass overrides at(), not __call__)."""

    __slots__ = ()

    @cython.ccall
    def at(self, t: cython.double) -> tuple[cython.double, cython.double]:
        """Value and time derivative at rig time t."""
        raise NotImplementedError

    def __call__(self, t: float) -> tuple[float, float]:
        return self.at(t)


@cython.ccall
def value_at(sig, t: cython.double) -> tuple[cython.double, cython.double]:
    """Any signal's (value, derivative) at t: rigd's own Profile as a C call (compiled: the loop
    cimports this), anything else (the API's ramps and shifts, a user's callable) called."""
    prof: Profile
    if isinstance(sig, Profile):
        prof = sig
        return prof.at(t)
    return sig(t)


@cython.dataclasses.dataclass(frozen=True)
@cython.cclass
class Constant(Profile):
    value: cython.double

    @cython.ccall
    def at(self, t: cython.double) -> tuple[cython.double, cython.double]:
        return self.value, 0.0


@cython.dataclasses.dataclass(frozen=True)
@cython.cclass
class Step(Profile):
    before: cython.double
    after: cython.double
    at_s: cython.double

    @cython.ccall
    def at(self, t: cython.double) -> tuple[cython.double, cython.double]:
        return (self.after if t >= self.at_s else self.before), 0.0


@cython.dataclasses.dataclass(frozen=True)
@cython.cclass
class Sine(Profile):
    """offset + amplitude sin(omega t + phase), t absolute rig time as in (78)-(81)."""

    offset: cython.double
    amplitude: cython.double
    omega: cython.double
    phase: cython.double = 0.0

    @cython.ccall
    def at(self, t: cython.double) -> tuple[cython.double, cython.double]:
        a: cython.double = self.omega * t + self.phase
        return (self.offset + self.amplitude * sin(a),
                self.amplitude * self.omega * cos(a))


@cython.dataclasses.dataclass(frozen=True)
@cython.cclass
class Square(Profile):
    """offset + amplitude square(omega t + phase), MATLAB's square(): +1 on the first half period."""

    offset: cython.double
    amplitude: cython.double
    omega: cython.double
    phase: cython.double = 0.0

    @cython.ccall
    def at(self, t: cython.double) -> tuple[cython.double, cython.double]:
        frac: cython.double = ((self.omega * t + self.phase) / (2.0 * PI)) % 1.0  # floored
        return self.offset + (self.amplitude if frac < 0.5 else -self.amplitude), 0.0


@cython.dataclasses.dataclass(frozen=True)
@cython.cclass
class Piecewise(Profile):
    """Segment i is active for starts[i] <= t < starts[i+1]; before the first start the first
    segment holds. The derivative is the active segment's (a switch is a jump, not an impulse)."""

    starts: Sequence[float]  # objects: a list works as in pure Python (a tuple is what
    segments: Sequence[Signal]  # the config builds)

    def __post_init__(self) -> None:
        if len(self.starts) != len(self.segments) or not self.starts:
            raise ValueError("piecewise: one start per segment, at least one segment")
        if any(b <= a for a, b in zip(self.starts, self.starts[1:])):
            raise ValueError("piecewise: segment starts must increase")

    @cython.ccall
    def at(self, t: cython.double) -> tuple[cython.double, cython.double]:
        """The active segment is the last start <= t: bisect_right's bisection, written out
        (the same comparisons, so NaN alike) because a reference is called every tick."""
        lo: cython.Py_ssize_t; hi: cython.Py_ssize_t; mid: cython.Py_ssize_t; s: cython.double
        starts = self.starts
        lo, hi = 0, len(starts)
        while lo < hi:  # bisect_right(starts, t)
            mid = (lo + hi) // 2
            s = starts[mid]
            if t < s:
                hi = mid
            else:
                lo = mid + 1
        return value_at(self.segments[lo - 1 if lo > 1 else 0], t)


@cython.dataclasses.dataclass(frozen=True)
@cython.cclass
class Staircase(Profile):
    """start, then `step` more at at_s and again every step_s, `steps` times in all, then held:
    a step test (steps = 1) or a staircase of operating points."""

    start: cython.double
    step: cython.double
    step_s: cython.double
    steps: int = 1  # a Python int (any size, as the config allows), not a C long
    at_s: cython.double = 0.0

    @cython.ccall
    def at(self, t: cython.double) -> tuple[cython.double, cython.double]:
        k: cython.double = floor((t - self.at_s) / self.step_s) + 1 if t >= self.at_s else 0
        return self.start + self.step * (k if k < self.steps else self.steps), 0.0


# Fibonacci LFSR taps of a maximal-length sequence per register order (x^n + ... + 1)
PRBS_TAPS = {3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5),
             10: (10, 7), 11: (11, 9), 12: (12, 11, 10, 4), 13: (13, 12, 11, 8),
             14: (14, 13, 12, 2), 15: (15, 14), 16: (16, 15, 13, 4)}


def m_sequence(order: int, seed: int) -> tuple[bool, ...]:
    """One period (2^order - 1 bits) of the maximal-length LFSR sequence of PRBS_TAPS[order],
    from the non-zero register state the seed picks (a seed shifts the sequence)."""
    taps, n = PRBS_TAPS[order], (1 << order) - 1
    reg, bits = seed % n + 1, []
    for _ in range(n):
        bits.append(bool(reg & 1))
        fb = 0
        for tp in taps:
            fb ^= reg >> (order - tp)
        reg = (reg >> 1) | ((fb & 1) << (order - 1))
    return tuple(bits)


@cython.dataclasses.dataclass(frozen=True)
@cython.cclass
class Prbs(Profile):
    """A pseudo-random binary sequence between low and high, one bit every bit_s from at_s on
    (low before): the maximal-length LFSR sequence of `order`, seeded. A pure function of t
    (the period is computed once), so replay and offline runs see the daemon's bits."""

    low: cython.double
    high: cython.double
    bit_s: cython.double
    order: int = 10
    seed: int = 0  # Python ints (any size, as the config allows), not C longs
    at_s: cython.double = 0.0
    bits: tuple = cython.dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if cython.compiled:  # a frozen extension type's field is read-only to Python only
            self.bits = m_sequence(self.order, self.seed)
        else:
            object.__setattr__(self, "bits", m_sequence(self.order, self.seed))

    @cython.ccall
    def at(self, t: cython.double) -> tuple[cython.double, cython.double]:
        if t < self.at_s:
            return self.low, 0.0
        bits = self.bits
        k: cython.Py_ssize_t = int(floor((t - self.at_s) / self.bit_s)) % len(bits)
        return (self.high if bits[k] else self.low), 0.0


@cython.dataclasses.dataclass(frozen=True)
@cython.cclass
class Chirp(Profile):
    """offset + amplitude sin(phase), the frequency swept linearly from f0_hz at at_s to f1_hz
    at at_s + duration_s, then held at f1_hz; offset before at_s."""

    offset: cython.double
    amplitude: cython.double
    f0_hz: cython.double
    f1_hz: cython.double
    duration_s: cython.double
    at_s: cython.double = 0.0

    @cython.ccall
    def at(self, t: cython.double) -> tuple[cython.double, cython.double]:
        f0: cython.double; f1: cython.double; T: cython.double; f: cython.double
        cycles: cython.double; a: cython.double
        tau: cython.double = t - self.at_s
        if tau < 0.0:
            return self.offset, 0.0
        f0, f1, T = self.f0_hz, self.f1_hz, self.duration_s
        if tau <= T:
            f = f0 + (f1 - f0) * tau / T
            cycles = f0 * tau + 0.5 * (f1 - f0) * tau * tau / T
        else:
            f = f1
            cycles = 0.5 * (f0 + f1) * T + f1 * (tau - T)
        a = 2.0 * PI * cycles
        return (self.offset + self.amplitude * sin(a),
                self.amplitude * 2.0 * PI * f * cos(a))


def paper_preset(name: str) -> Signal:
    """The paper's named profiles. Times and values as printed; see docs/paper.md, Scenarios (77)-(81)."""
    if name == "eq78":  # simulation reference (78): literal reading steps at 87.33 s
        return Piecewise((0.0, 87.33), (Constant(10.0), Sine(10.0, 3.0, 0.15)))
    if name == "eq79":  # simulation output disturbance (79)
        return Piecewise((0.0, 50.0, 100.12),
                         (Constant(0.0), Sine(0.0, 1.5, 0.014), Sine(1.5, 1.5, 0.014)))
    if name == "eq80":  # real-time reference, tank 1 (80); open loop before 40 s
        return Piecewise((0.0, 179.4, 538.28),
                         (Constant(10.0), Sine(10.0, 5.0, 0.035), Square(10.0, 3.0, 0.03)))
    if name == "eq81":  # real-time reference, tank 2 (81)
        return Constant(5.0)
    raise ValueError(f"unknown paper profile {name!r}: expected eq78, eq79, eq80 or eq81")


PAPER_PRESETS: Sequence[str] = ("eq78", "eq79", "eq80", "eq81")
