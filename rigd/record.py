"""The per-tick record: one flat tuple per tick, in the field order `fields(n)` gives.

Built on the control thread only when a sink is attached; sinks (MCAP, Rerun) decode by name.
"""

from __future__ import annotations

PER_TANK = ("y", "yr", "yr_dot", "u_raw", "u", "xhat", "dhat", "dhat_dot", "sigma")
SCALARS = ("seq", "k", "t", "wall_ns", "lateness_us", "compute_us",  # k: deadline index
           # phases of compute_us; sink_us is the previous tick's (known only after its submit)
           "read_us", "update_us", "write_us", "sink_us")
TRAILER = ("beta", "kappa", "saturated", "held", "closed_loop")


def fields(n: int) -> tuple[str, ...]:
    """Field names of a record for n tanks: per-tank fields are suffixed 1, 2."""
    return SCALARS + tuple(f"{f}{i + 1}" for f in PER_TANK for i in range(n)) + TRAILER


def saturation_mask(saturated: list[bool]) -> int:
    """Bit i set when pump i+1 was clamped this tick."""
    m = 0
    for i, s in enumerate(saturated):  # a loop: a generator costs ~3x on the tick
        if s:
            m |= 1 << i
    return m
