"""The log's message encoding: ROS 2 message schemas (ros2msg) with CDR payloads.

Why not JSON: measured here (`python -m benchmarks sinks`), json.dumps of a sample costs ~13 us more
per message than a struct pack, and json.loads slows replay the same way; Foxglove decodes
ros2msg + CDR natively (no ROS install), plots fields by path, and the schema text travels in
the file, so a log stays readable after the record gains fields.

A sample is a flat struct: little-endian CDR (encapsulation header 00 01 00 00) with every
field aligned to its size from the payload start, which `Layout` computes from the field names
and types of rigd/runtime/record.py, the single declaration of the record.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from ..runtime import record

CDR_LE = b"\x00\x01\x00\x00"  # CDR encapsulation: plain CDR, little endian

# Fields that are not float64, by name (all scalars, so one tank's schema has them all; the
# law fields are float64 by declaration, record.declared)
INT_TYPES = {n: f.type for f in (*record.SCALARS, *record.PER_TANK, *record.MODE)
             for n in f.names(1) if f.type != "float64"}
_CODES = {"float64": "d", "uint64": "Q", "int64": "q", "uint8": "B", "bool": "?",
          "uint32": "I", "int32": "i", "float32": "f"}
_NP = {"float64": "<f8", "uint64": "<u8", "int64": "<i8", "uint8": "u1", "bool": "?",
       "uint32": "<u4", "int32": "<i4", "float32": "<f4"}

SAMPLE_SCHEMA = "rigd/msg/Sample"
EVENT_SCHEMA = "rigd/msg/Event"
EVENT_MSG = "float64 t\nstring severity\nstring code\nstring message\n"


@dataclass(frozen=True)
class Layout:
    """Byte layout of one sample payload (after the CDR header)."""

    names: tuple[str, ...]
    types: tuple[str, ...]
    struct: struct.Struct
    offsets: tuple[int, ...]

    @property
    def size(self) -> int:
        return self.struct.size

    def schema_text(self) -> str:
        """The ros2msg definition Foxglove and replay decode the payload with."""
        return "".join(f"{t} {n}\n" for t, n in zip(self.types, self.names))

    def numpy_dtype(self):
        """A numpy structured dtype over the same bytes (replay decodes a chunk at once)."""
        import numpy as np

        return np.dtype({"names": list(self.names), "offsets": list(self.offsets),
                         "formats": [_NP[t] for t in self.types], "itemsize": self.size})


def layout(names: tuple[str, ...] | list[str], types: list[str] | None = None) -> Layout:
    """CDR layout for the given field names (types default to INT_TYPES, else float64)."""
    types = list(types) if types is not None else [INT_TYPES.get(n, "float64") for n in names]
    fmt, off, offsets = "<", 0, []
    for t in types:
        size = struct.calcsize("<" + _CODES[t])
        pad = -off % size  # CDR: align to the primitive's size from the payload start
        fmt += "x" * pad + _CODES[t]
        off += pad
        offsets.append(off)
        off += size
    return Layout(tuple(names), tuple(types), struct.Struct(fmt), tuple(offsets))


def parse_schema(text: str) -> Layout:
    """Layout from a ros2msg text written by `Layout.schema_text` (flat primitives only)."""
    names, types = [], []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        typ, _, name = line.partition(" ")
        if typ not in _CODES or not name.strip():
            raise ValueError(f"unsupported schema line {line!r} (rigd writes flat primitives)")
        names.append(name.strip())
        types.append(typ)
    return layout(names, types)


def _cdr_string(buf: bytearray, s: str) -> None:
    buf += b"\x00" * (-(len(buf) - 4) % 4)  # uint32 length aligned to 4 from payload start
    b = s.encode("utf-8") + b"\x00"
    buf += struct.pack("<I", len(b)) + b


def encode_event(t: float, severity: str, code: str, message: str) -> bytes:
    """An /rig/event payload: float64 t, then severity, code, message as CDR strings."""
    buf = bytearray(CDR_LE + struct.pack("<d", t))
    for s in (severity, code, message):
        _cdr_string(buf, s)
    return bytes(buf)


def decode_event(data: bytes) -> tuple[float, str, str, str]:
    (t,) = struct.unpack_from("<d", data, 4)
    off, out = 12, []
    for _ in range(3):
        off += -(off - 4) % 4
        (n,) = struct.unpack_from("<I", data, off)
        out.append(data[off + 4:off + 4 + n - 1].decode("utf-8", "replace"))
        off += 4 + n
    return t, out[0], out[1], out[2]


def log_time_ns(t: float) -> int:
    """MCAP log_time of an event at rig time t [s] (never negative)."""
    return max(0, int(round(t * 1e9)))
