"""What every control law shares: the Controller protocol the loop drives, the Law the registry
knows, the record fields a law contributes, and the checks on a law's named state.

The sliding-mode laws of the paper have the form u = -(CG)^-1 [C F + C dhat_dot - C yr_dot +
extra], C = c I and G = diag(g): per channel u_i = -(F_i + dhat_dot_i - yr_dot_i) / g_i -
extra_i / (c g_i).
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Protocol, Sequence

import cython

from ..model import TankModel
from ..params import Params
from ...errors import RigdError

NAN = math.nan
_NAN_C = cython.declare(cython.double, math.nan)  # NoAdaptation's peak_gain: a C double


def sign(v: float) -> float:
    """sign with sign(0) = 0, as the proofs assume: of (31), (A5), (B6), (C5). A C call from
    the laws when compiled (base.pxd)."""
    return (v > 0.0) - (v < 0.0)


class Controller(Protocol):
    """Pure numerics: state in the object, inputs per call, no clock and no I/O.

    Call order per tick (rigd.control.law): adapt() over the interval just ended, then update()
    for this tick's sample. start() comes once, on the law's first tick, before its update().
    The law's state has one owner, the law: the loop and the supervisor read it (record(),
    state(), peak_gain()) and change it only through these methods.
    """

    kind: str
    sigma: Sequence[float]  # the sliding variable of the last update (NaN: the law has none)
    gains: Params  # the validated gains it runs with (its Law's params model)

    def start(self, e: list[float], F: list[float], dhat_dot: list[float],
              yr_dot: list[float], u: list[float]) -> None:
        """Called on the law's first tick, with that tick's inputs and the pump voltages applied
        until now (u), so a law with memory can take over without a step in u (bumpless)."""

    def update(self, e: list[float], F: list[float], dhat_dot: list[float],
               yr_dot: list[float], t_c: float) -> list[float]:
        """u_raw for tracking error e = y - yr (25); t_c = time since the law's start."""
        ...

    def adapt(self, dt: float, u: list[float], saturated: list[bool]) -> bool:
        """Advance the law's state over the dt just ended, in which the pumps got u (after
        saturation and the supervisor) and `saturated` channels were clamped; return True when
        adaptation was frozen or clamped (anti-windup)."""
        ...

    def record(self) -> tuple[float, ...]:
        """This tick's values of the Law's record fields, in their order (Law.fields(n))."""
        ...

    def state(self) -> dict[str, list[float]]:
        """The named adaptive state (e.g. {"beta": [...], "kappa": [...]}, one value per gain
        group): what `status` shows and a state file keeps. {} for a law with none."""
        ...

    def restore(self, state: Mapping[str, Sequence[float]]) -> None:
        """Take a state() back (a state file, a transfer); ValueError naming what is wrong."""
        ...

    def reset(self) -> None:
        """The adaptive state back to its configured initial values."""
        ...

    def set_gains(self, gains: Params) -> None:
        """Run on with new gains (validated by Law.gains_with); the adaptive state carries over
        where its shape allows, and is reset where it does not (per_tank changed)."""
        ...

    def peak_gain(self) -> float:
        """The largest adaptive gain over every gain group (per_tank: every tank's), for the
        safety supervisor's gain bound; NaN for a law without adaptive gains."""
        ...


class LawOutputError(RigdError, ValueError):
    """A law's update() returned what cannot go to the pumps: not n floats. The loop ends the
    run on it as the safety trip `law_output` (the pumps at 0 V, exit 4)."""


def _shown(v: Any) -> str:
    try:
        text = repr(v)
    except Exception:  # noqa: BLE001 - a plugin's object, whatever its repr does
        text = "?"
    return f"{type(v).__name__} {text[:40] + '...' if len(text) > 40 else text}"


def checked_output(law: Any, u: Any, n: int) -> list[float]:
    """`u`, a law's update() output, as the list of n floats it must be (a tuple or another
    sequence of floats is copied into one), or LawOutputError naming the law and what it
    returned: the law is a boundary, as the driver is (rigd/runtime/boundary.py)."""
    cls = type(law)
    who = f"control law {getattr(law, 'kind', '?')!r} ({cls.__module__}.{cls.__qualname__})"
    try:
        if isinstance(u, (str, bytes)) or not hasattr(u, "__len__"):
            why = f"{_shown(u)}, not a list of {n} floats [V]"
        elif len(u) != n:
            why = f"{len(u)} value(s) {_shown(u)}, expected {n} (one per tank)"
        else:
            bad = [i for i in range(n) if not isinstance(u[i], float)]
            if not bad:
                return [u[i] for i in range(n)]
            why = f"pump {bad[0] + 1} as {_shown(u[bad[0]])}, expected a float [V]"
    except Exception as exc:  # noqa: BLE001 - a sequence whose len or items raise
        why = f"a {type(u).__name__} that raised {type(exc).__name__} when read: {exc}"
    raise LawOutputError(f"{who} update() returned {why}")


@dataclass(frozen=True)
class LawField:
    """A record field a law contributes: float64, NaN while another law is active."""

    name: str
    unit: str
    meaning: str
    per_tank: bool = False  # one field per tank, the tank number appended (name1, name2)

    def names(self, n: int) -> tuple[str, ...]:
        return tuple(f"{self.name}{i + 1}" for i in range(n)) if self.per_tank else (self.name,)


# the adaptive gains' fields, shared by the laws that have them (one column across a switch)
BETA = LawField("beta", "-", "adaptive gain beta: ABLSMC (44), ASMC (32); tank 1's group")
KAPPA = LawField("kappa", "-", "adaptive boundary-layer gain kappa of ABLSMC (45); tank 1's "
                 "group")


@dataclass(frozen=True)
class Law:
    """A control law as the registry (controllers/__init__.py) knows it: its kind, its gains
    model (a Params subclass; `defaults` says where its default gains come from: Table 2 for
    the paper's laws), how to build it, and the record fields it contributes. `make(gains, model, period_s)` gets the validated gains, the nominal
    model (74) and the loop period."""

    kind: str
    title: str
    params: type[Params]
    make: Callable[[Any, TankModel, float], Controller]
    record: tuple[LawField, ...] = ()
    feedback: bool = True  # False: the law does not track a reference (open_loop)
    # config validation: raise ValueError when the gains lack a value for one of n tanks (a
    # function, not a method of the gains model: pydantic refuses a compiled model's methods)
    check: Callable[[Any, int], None] | None = None
    defaults: str = "Table 2"  # the source of the gains model's defaults, as reports name it

    def fields(self, n: int) -> tuple[str, ...]:
        """Names of the record fields this law fills, for n tanks, in record() order."""
        return tuple(name for f in self.record for name in f.names(n))

    def gains_with(self, current: Params, changes: Mapping[str, Any]) -> Params:
        """`current` with `changes` (any subset, by name or TOML alias), validated whole by this
        law's model: a pydantic ValidationError names the field."""
        alias = {f.alias: name for name, f in self.params.model_fields.items() if f.alias}
        merged = {**current.model_dump(), **{alias.get(k, k): v for k, v in changes.items()}}
        return self.params.model_validate(merged)


def equivalent_one(g: float, f: float, dhat_dot: float, yr_dot: float) -> float:
    """The equivalent control of one channel, -(CG)^-1 (C F + C dhat_dot - C yr_dot) =
    -(F + dhat_dot - yr_dot) / g, the part (31), (43), (A5), (B6) and (C5) share. A C call
    from the laws when compiled (base.pxd)."""
    return -(f + dhat_dot - yr_dot) / g


def checked_state(kind: str, current: dict[str, list[float]],
                  new: Mapping[str, Sequence[float]],
                  bounds: Mapping[str, tuple[float, float]]) -> dict[str, list[float]]:
    """`new` as a state of the same shape as `current`: the same names, as many values each,
    finite and within bounds[name] (inclusive). ValueError names the law, the key, the value."""
    if set(new) != set(current):
        raise ValueError(f"{kind} state: expected keys {sorted(current)}, got {sorted(new)}")
    out = {}
    for name, now in current.items():
        vals = new[name]
        if isinstance(vals, (str, bytes)) or not isinstance(vals, Sequence) \
                or len(vals) != len(now):
            raise ValueError(f"{kind} state: {name!r} needs a list of {len(now)} value(s), "
                             f"got {vals!r}")
        lo, hi = bounds.get(name, (-math.inf, math.inf))
        for v in vals:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or not lo <= v <= hi:
                raise ValueError(f"{kind} state: {name!r} value {v!r} is not a finite number in "
                                 f"[{lo:g}, {hi:g}]")
        out[name] = [float(v) for v in vals]
    return out


@cython.cclass  # compiled: an extension type whose methods the law's step calls as C
class CompiledLaw:
    """The base of a built-in law whose update_c(), adapt() and peak_gain() the law's step
    calls as C (cpdef, base.pxd) instead of as Python methods; any other controller (a
    plugin's, a wrapper) is called as Python. No fields; a subclass overrides all three."""

    __slots__ = ()

    def update(self, e: Sequence[float], F: Sequence[float], dhat_dot: Sequence[float],
               yr_dot: Sequence[float], t_c: float) -> list[float]:
        """The Controller protocol's update(), for any caller: e, F and dhat_dot copied into
        the float arrays update_c() takes."""
        return self.update_c(array("d", e), array("d", F), array("d", dhat_dot), yr_dot, t_c)

    def update_c(self, e: cython.double[::1], F: cython.double[::1],
                 dhat_dot: cython.double[::1], yr_dot: Sequence[float],
                 t_c: float) -> list[float]:
        """update() on the law's own float arrays (ControlLaw.step's, refilled each tick): a
        C call when compiled, each item read as C."""
        raise NotImplementedError

    def adapt(self, dt: float, u: Sequence[float], saturated: Sequence[bool]) -> bool:
        raise NotImplementedError

    def peak_gain(self) -> float:
        raise NotImplementedError


@cython.cclass  # compiled: an extension type the law's step calls as C (base.pxd)
class NoAdaptation(CompiledLaw):
    """The stateless half of the protocol for a fixed-gain law: no adaptive state, nothing
    recorded. The built-in ones (Appendices A-C, the open loop) implement update_c(), which the
    step calls as C, as it calls their adapt() and the supervisor their peak_gain(); a plugin's
    law implements update() and is called as Python (ControlLaw's _as_c)."""

    __slots__ = ()

    def start(self, e: list[float], F: list[float], dhat_dot: list[float],
              yr_dot: list[float], u: list[float]) -> None:
        return None

    def adapt(self, dt: float, u: Sequence[float], saturated: Sequence[bool]) -> bool:
        return False

    def record(self) -> tuple[float, ...]:
        return ()

    def state(self) -> dict[str, list[float]]:
        return {}

    def restore(self, state: Mapping[str, Sequence[float]]) -> None:
        checked_state(self.kind, {}, state, {})

    def reset(self) -> None:
        return None

    def peak_gain(self) -> float:
        return _NAN_C


def any_saturated(grp: Sequence[int], saturated: Sequence[bool]) -> cython.bint:
    """A channel of gain group grp saturates: the group's adaptation is frozen this tick
    (anti-windup). A C call from the adaptive laws when compiled (base.pxd)."""
    m: cython.Py_ssize_t; i: cython.Py_ssize_t  # C indices when compiled
    g: list = grp  # groups_for's list: its items read inline (saturated: any sequence)
    for m in range(len(g)):
        i = g[m]
        if saturated[i]:
            return True
    return False


def groups_for(n: int, per_tank: bool) -> list[list[int]]:
    """Channels that share one set of adaptive gains: all of them as printed, or one group per
    tank when configured (docs/paper.md, ABLSMC, "Decision (shared gains)")."""
    return [[i] for i in range(n)] if per_tank else [list(range(n))]
