"""Read a rigd MCAP log, complete or not: config, every complete sample, events, what was lost.

Why not the mcap library's readers: the indexed (seeking) reader fails on a truncated file with
a misleading error, and both readers build a Message object per record (~6 us each here). This
reader walks the records in file order (mcap's StreamReader with emit_chunks), decompresses
each chunk once, slices the fixed-size sample payloads out and decodes them all at once with
numpy, and stops cleanly at the first incomplete record, reporting where.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import encoding

_REC = struct.Struct("<BQ")  # opcode, record length
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x03, 0x04, 0x05


class LogError(Exception):
    """Not a readable rigd log; the message names the file and the reason."""


@dataclass
class Log:
    path: str
    meta: dict[str, Any]  # the /rig/config message: config, toml, rigd_version, fields
    layout: encoding.Layout
    samples: Any  # numpy structured array, one row per logged tick
    events: list[tuple[float, str, str, str]] = field(default_factory=list)
    end: dict[str, str] | None = None  # rigd_log_end metadata; None: the log was cut short
    truncated: str | None = None  # where and why reading stopped early, if it did

    def losses(self) -> list[str]:
        """Human-readable account of what this log is missing, empty if nothing."""
        out = []
        s = self.samples
        if len(s):
            gaps = int(s["seq"][-1] - s["seq"][0] + 1 - len(s))
            if gaps:
                out.append(f"{gaps} samples missing inside the log (a full sink queue)")
        if self.end is not None and int(self.end.get("dropped_events", 0)):
            out.append(f"{self.end['dropped_events']} events lost to a full queue")
        if self.truncated:
            out.append(self.truncated)
        if self.end is None:
            out.append("the log was not closed (daemon and writer killed?): samples after "
                       f"t = {float(s['t'][-1]) if len(s) else 0.0:.3f} s are lost")
        elif self.end.get("closed") == "false":
            out.append("the daemon ended without closing the log (killed?); the writer "
                       "sealed it: every sample the daemon handed over is here")
        elif int(self.end.get("samples", len(s))) != len(s):
            out.append(f"the daemon logged {self.end['samples']} samples, "
                       f"{len(s)} are readable")
        return out


def _decompress(chunk) -> bytes:
    if chunk.compression == "zstd":
        import zstandard

        return zstandard.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    if chunk.compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(chunk.data)
    if chunk.compression == "":
        return chunk.data
    raise LogError(f"unsupported chunk compression {chunk.compression!r}")


class _State:
    def __init__(self) -> None:
        self.schemas: dict[int, Any] = {}
        self.sample_ch = self.event_ch = self.config_ch = -1
        self.layout: encoding.Layout | None = None
        self.meta: dict | None = None
        self.parts: list[bytes] = []
        self.events: list[tuple[float, str, str, str]] = []
        self.end: dict | None = None

    def schema(self, rec) -> None:
        self.schemas[rec.id] = rec

    def channel(self, rec) -> None:
        if rec.topic == "/rig/sample":
            self.sample_ch = rec.id
            self.layout = encoding.parse_schema(self.schemas[rec.schema_id].data.decode())
        elif rec.topic == "/rig/event":
            self.event_ch = rec.id
        elif rec.topic == "/rig/config":
            self.config_ch = rec.id

    def message(self, ch: int, data) -> None:
        if ch == self.sample_ch:
            self.parts.append(data[4:])  # drop the CDR encapsulation header
        elif ch == self.event_ch:
            self.events.append(encoding.decode_event(bytes(data)))
        elif ch == self.config_ch:
            self.meta = json.loads(bytes(data))

    def chunk(self, buf: bytes) -> None:
        """Walk a decompressed chunk's records (messages, and schemas/channels if any)."""
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Schema
        import io

        sample_ch, parts, off, n = self.sample_ch, self.parts, 0, len(buf)
        mv = memoryview(buf)
        while off + 9 <= n:
            op, ln = _REC.unpack_from(buf, off)
            body, end = off + 9, off + 9 + ln
            if op == OP_MESSAGE:
                ch = _MSG.unpack_from(buf, body)[0]
                if ch == sample_ch:
                    parts.append(mv[body + 26:end])  # 22 bytes of header + 4 of CDR
                else:
                    self.message(ch, mv[body + 22:end])
            elif op in (OP_SCHEMA, OP_CHANNEL):
                rs = ReadDataStream(io.BytesIO(buf[body:end]))
                (self.schema if op == OP_SCHEMA else self.channel)(
                    (Schema if op == OP_SCHEMA else Channel).read(rs))
                sample_ch = self.sample_ch
            off = end


def read_log(path: str | Path) -> Log:
    """Every complete record of a rigd log; raises LogError for a file that is not one."""
    from mcap.exceptions import InvalidMagic
    from mcap.records import Channel, Chunk, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    import numpy as np

    st = _State()
    truncated = None
    p = Path(path)
    try:
        f = open(p, "rb")
    except OSError as exc:
        raise LogError(f"{p}: cannot open: {exc.strerror or exc}") from None
    with f:
        try:
            for rec in StreamReader(f, emit_chunks=True).records:
                if isinstance(rec, Chunk):
                    st.chunk(_decompress(rec))
                elif isinstance(rec, Message):
                    st.message(rec.channel_id, memoryview(rec.data))
                elif isinstance(rec, Schema):
                    st.schema(rec)
                elif isinstance(rec, Channel):
                    st.channel(rec)
                elif isinstance(rec, Metadata) and rec.name == "rigd_log_end":
                    st.end = dict(rec.metadata)
        except InvalidMagic:
            if f.tell() <= 8:
                raise LogError(f"{p}: not an MCAP file (bad magic)") from None
            truncated = f"file ends without the MCAP footer at byte {f.tell()}"
        except Exception as exc:  # noqa: BLE001 - any cut-off record ends the readable part
            truncated = (f"file ends inside a record at byte {f.tell()} of "
                         f"{p.stat().st_size} ({type(exc).__name__}): the rest is unreadable")
    if st.meta is None or st.layout is None:
        raise LogError(f"{p}: not a rigd log (no /rig/config and /rig/sample channels)"
                       + (f"; {truncated}" if truncated else ""))
    dt = st.layout.numpy_dtype()
    samples = np.frombuffer(b"".join(st.parts), dtype=dt) if st.parts else np.zeros(0, dt)
    return Log(str(p), st.meta, st.layout, samples, st.events, st.end, truncated)
