"""The per-tick record, declared once: each field's name, ros2msg type, unit and meaning.

The loop packs one flat tuple per tick in `fields(n)` order (only when a sink is attached), the
MCAP sink states `schema(n)` as the log's message definition, and docs/logging.md's field table is
`table()`; tests/runtime/test_record.py holds the three equal. The law fields come from the controller
registry (the union of every known law's, NaN where the active law has none), so the schema
stays the same across a live switch of law.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Field:
    name: str
    type: str  # a ros2msg primitive (rigd.sinks.encoding)
    unit: str
    meaning: str
    per_tank: bool = False  # one field per tank, the tank number appended (y1, y2)

    def names(self, n: int) -> tuple[str, ...]:
        return tuple(f"{self.name}{i + 1}" for i in range(n)) if self.per_tank else (self.name,)


def _tank(name: str, unit: str, meaning: str) -> Field:
    return Field(name, "float64", unit, meaning, per_tank=True)


SCALARS = (
    Field("seq", "uint64", "-", "tick number, 0, 1, 2, ..."),
    Field("k", "uint64", "-", "deadline index; `k - seq` = ticks skipped so far (overrun "
          "policy `skip`)"),
    Field("t", "float64", "s", "rig time"),
    Field("wall_ns", "int64", "ns", "wall time (`time.time_ns()`, Unix epoch)"),
    Field("lateness_us", "float64", "us", "tick start - deadline"),
    Field("compute_us", "float64", "us", "read + update + write of this tick"),
    Field("read_us", "float64", "us", "the read phase of `compute_us`"),
    Field("update_us", "float64", "us", "the update phase (operator commands, reference, law, supervisor)"),
    Field("write_us", "float64", "us", "the write phase"),
    Field("sink_us", "float64", "us", "the previous tick's record + sink hand-over (a record "
          "cannot hold its own)"),
)
PER_TANK = (
    _tank("y", "cm", "measured level"),
    _tank("yr", "cm", "reference"),
    _tank("yr_dot", "cm/s", "reference derivative"),
    _tank("u_raw", "V", "the law's output before saturation"),
    _tank("u", "V", "applied pump voltage"),
    _tank("xhat", "cm", "nominal model state (74)"),
    _tank("dhat", "cm", "output disturbance estimate (DO)"),
    _tank("dhat_dot", "cm/s", "its rate"),
    _tank("sigma", "cm", "sliding variable of the active law (C e, (25)-(30)); NaN for a law "
          "without one (pi, open_loop)"),
)
MODE = (
    Field("saturated", "uint8", "-", "bit i set: pump i+1 at a limit this tick"),
    Field("held", "bool", "-", "adaptation frozen (a pump saturated) or clamped at a bound; "
          "pi: a pump clamped, its integrator tracking the applied voltage"),
    Field("closed_loop", "bool", "-", "false during the `[open_loop]` phase before "
          "`open_loop.until_s`"),
)


def declared() -> tuple[Field, ...]:
    """Every field in record order, per-tank fields unexpanded; the law fields (float64) from
    the registry sit between the per-tank fields and the mode flags."""
    from ..control import controllers  # here: the log writer's process needs no law

    law = tuple(Field(f.name, "float64", f.unit, f.meaning, f.per_tank)
                for f in controllers.record_fields())
    return SCALARS + PER_TANK + law + MODE


def schema(n: int) -> tuple[tuple[str, str], ...]:
    """(name, type) of every field of a record for n tanks, in order."""
    return tuple((name, f.type) for f in declared() for name in f.names(n))


def fields(n: int) -> tuple[str, ...]:
    """Field names of a record for n tanks: per-tank fields are suffixed 1, 2."""
    return tuple(name for name, _ in schema(n))


def types(n: int) -> tuple[str, ...]:
    return tuple(t for _, t in schema(n))


def table() -> str:
    """docs/logging.md's table of /rig/sample fields (two tanks), one row per declared field."""
    rows = ["| field | type | unit | meaning |", "|---|---|---|---|"]
    for f in declared():
        names = ", ".join(f"`{n}`" for n in f.names(2))
        rows.append(f"| {names} | {f.type} | {f.unit} | {f.meaning} |")
    return "\n".join(rows)


def saturation_mask(saturated: list[bool]) -> int:
    """Bit i set when pump i+1 was clamped this tick."""
    m = 0
    for i, s in enumerate(saturated):  # a loop: a generator costs ~3x on the tick
        if s:
            m |= 1 << i
    return m
