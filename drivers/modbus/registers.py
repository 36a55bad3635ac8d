"""Register codecs and the read/write plan of a Modbus register map. Pure: no pymodbus here,
so the emulator encodes exactly what the driver decodes."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Sequence

WORDS = {"int16": 1, "uint16": 1, "int32": 2, "uint32": 2, "float32": 2}


def decode(regs: Sequence[int], kind: str, word_order: str) -> float:
    """One value from its 1 or 2 registers (each 0..65535, big-endian bytes as Modbus sends)."""
    if kind == "uint16":
        return regs[0]
    if kind == "int16":
        r = regs[0]
        return r - 65536 if r >= 32768 else r
    hi, lo = (regs[0], regs[1]) if word_order == "big" else (regs[1], regs[0])
    if kind == "uint32":
        return (hi << 16) | lo
    if kind == "int32":
        v = (hi << 16) | lo
        return v - (1 << 32) if v >= 1 << 31 else v
    return struct.unpack(">f", struct.pack(">HH", hi, lo))[0]


def encode(value: float, kind: str, word_order: str) -> list[int]:
    """The registers of one value, rounded and clamped to the type's range for integers."""
    if kind == "float32":
        hi, lo = struct.unpack(">HH", struct.pack(">f", value))
    else:
        bits = 16 * WORDS[kind]
        lo_v, hi_v = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if kind[0] == "i" else \
            (0, (1 << bits) - 1)
        v = min(max(int(round(value)), lo_v), hi_v) & ((1 << bits) - 1)
        if bits == 16:
            return [v]
        hi, lo = v >> 16, v & 0xFFFF
    return [hi, lo] if word_order == "big" else [lo, hi]


@dataclass(frozen=True, slots=True)
class Block:
    """One request: function code, first register, register count."""

    fc: int
    start: int
    count: int


def plan(points: Sequence, max_gap: int = 8, max_count: int = 120) -> tuple[list[Block],
                                                                        list[tuple[int, int]]]:
    """Group points (with .fc, .address, .type) into as few requests as possible: registers of
    one function code less than max_gap apart share a request. Returns the blocks and, per
    point in the given order, (block index, offset in the block)."""
    order = sorted(range(len(points)), key=lambda i: (points[i].fc, points[i].address))
    blocks: list[Block] = []
    where: list[tuple[int, int]] = [(0, 0)] * len(points)
    for i in order:
        p = points[i]
        end = p.address + WORDS[p.type]
        b = blocks[-1] if blocks else None
        if (b is not None and b.fc == p.fc and p.address - (b.start + b.count) < max_gap
                and end - b.start <= max_count and p.fc != 6):
            blocks[-1] = Block(b.fc, b.start, max(b.count, end - b.start))
        else:
            blocks.append(Block(p.fc, p.address, WORDS[p.type]))
        where[i] = (len(blocks) - 1, p.address - blocks[-1].start)
    return blocks, where
