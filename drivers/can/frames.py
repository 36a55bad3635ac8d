"""Byte layout of the CAN frames: pack/unpack calibrated signals. Pure, shared with the
emulated node so both ends agree by construction."""

from __future__ import annotations

from typing import Sequence


def frame_lengths(signals: Sequence) -> dict[int, int]:
    """Per frame id, the bytes its signals need (the DLC of a well-formed frame)."""
    out: dict[int, int] = {}
    for s in signals:
        out[s.id] = max(out.get(s.id, 0), s.start + s.size)
    return out


def unpack(data: bytes | bytearray, s) -> int:
    return int.from_bytes(data[s.start:s.start + s.size], s.byte_order, signed=s.signed)


def pack_into(buf: bytearray, s, value: float) -> None:
    bits = 8 * s.size
    lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if s.signed else (0, (1 << bits) - 1)
    v = min(max(int(round(value)), lo), hi)
    buf[s.start:s.start + s.size] = v.to_bytes(s.size, s.byte_order, signed=s.signed)


def pack(signals: Sequence, values: Sequence[float],
         lengths: dict[int, int] | None = None) -> dict[int, bytearray]:
    """Frames (id -> payload) carrying the given raw values; `lengths` is frame_lengths of the
    signals, for a caller that sends the same layout every tick."""
    frames = {i: bytearray(n) for i, n in (lengths or frame_lengths(signals)).items()}
    for s, v in zip(signals, values):
        pack_into(frames[s.id], s, v)
    return frames
