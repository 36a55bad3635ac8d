"""Read a rigd MCAP log, whole, cut off or damaged: the config, every sample and event that
checks out, and an account of everything skipped or lost (`Log.losses`, `Log.damage`).

Why not the mcap library's readers: the indexed reader fails on a cut-off file, the stream
reader stops at the first damaged record, and both build a Message object per record (~6 us
each). This reader maps the file and walks its records in file order:
- each chunk is decompressed once and its CRC checked; one that fails is skipped and counted;
- a record whose opcode or length cannot be right (a flipped length, a zeroed range) is
  skipped up to the next chunk or log-end record, which its own checks then vouch for;
- runs of sample messages (fixed-size records back to back) are recognised with numpy and
  decoded at once. A sample is kept if its length is the schema's, its MCAP header repeats its
  seq, t and wall_ns (the writer sets sequence, log_time and publish_time from them: log_time
  is rig time in older logs, wall_ns or the start epoch plus rig time since), its seq
  rises and its t is finite and never falls; otherwise it is skipped and counted. A chunk whose
  first sample is not newer than the last one read (a duplicated or reordered chunk) is skipped
  whole, events included;
- the summary section, when its footer's CRC holds, lists the messages per channel and the
  metadata records: what the data section lacks of them (a chunk gone whole, every CRC intact;
  a damaged log-end record) is said.
A chunk without a CRC (CRC 0: not computed; rigd always writes one) is read under the same
checks and its samples are reported as unverified.
"""

from __future__ import annotations

import json
import mmap
import os
import re
import struct
import zlib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ..sinks import encoding
from ..errors import EXIT_USAGE, RigdError

MAGIC = b"\x89MCAP0\r\n"
_REC = struct.Struct("<BQ")  # opcode, record length
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
WALL_SLACK_NS = 86_400 * 10**9  # wall-clock log: how far t may stray from wall time - start
_CHUNK = struct.Struct("<QQQII")  # start/end time, uncompressed size, its CRC, len(compression)
_U32, _U64 = struct.Struct("<I"), struct.Struct("<Q")
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x02, 0x03, 0x04, 0x05, 0x06
OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX = 0x08, 0x0B, 0x0C, 0x0D
OP_DATA_END = 0x0F
HEAD = 9 + 22 + 4  # record header, message header, CDR header: then the sample's fields
MAX_CHUNK = 1 << 30  # a larger uncompressed size is a damaged header (rigd writes 1 MiB)
RUN = 8192  # sample records checked per numpy call
# Where to pick up after a damaged record: a chunk (opcode, 36 bytes of length, times, size and
# CRC, then its compression's name), the log-end metadata, or the data end.
_RESYNC = re.compile(rb"\x06.{36}(?:\x04\x00\x00\x00zstd|\x03\x00\x00\x00lz4|\x00{4})"
                     rb"|\x0c.{8}\x0c\x00\x00\x00rigd_log_end|\x0f\x04\x00{7}", re.S)


class LogError(RigdError):
    """Not a readable rigd log; the message names the file and the reason."""

    exit_code = EXIT_USAGE


@dataclass
class Damage:
    """What reading skipped because it failed a check; all zero for an intact log."""

    chunks: int = 0  # failed their CRC, did not decompress, or had an impossible header
    stale_chunks: int = 0  # duplicated or out of order: their samples were not the newest
    bytes: int = 0  # of damaged records, skipped to reach the next good one
    records: int = 0  # malformed records inside chunks (wrong length, unknown channel, ...)
    samples: int = 0  # samples that failed a plausibility check
    events: int = 0  # events or config records that did not decode
    unverified: int = 0  # samples kept from chunks without a CRC

    def counts(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def notes(self, first_at: int | None) -> list[str]:
        """One line per kind of damage found."""
        at = f" (first at byte {first_at})" if first_at is not None else ""
        out = []
        if self.chunks:
            out.append(f"{self.chunks} damaged chunk(s) skipped (CRC mismatch, undecodable or "
                       f"impossible header){at}")
        if self.bytes:
            out.append(f"{self.bytes} bytes of damaged records skipped{at}")
        if self.stale_chunks:
            out.append(f"{self.stale_chunks} duplicated or out-of-order chunk(s) skipped")
        if self.records:
            out.append(f"{self.records} malformed record(s) inside chunks skipped")
        if self.samples:
            out.append(f"{self.samples} implausible sample(s) skipped (wrong length, header "
                       "that does not match, seq not rising, t not finite or falling)")
        if self.events:
            out.append(f"{self.events} undecodable event or config record(s) skipped")
        if self.unverified:
            out.append(f"{self.unverified} samples come from chunks without a CRC: unverified")
        return out


@dataclass
class Log:
    path: str
    meta: dict[str, Any]  # the /rig/config message: config, toml, rigd_version, fields
    layout: encoding.Layout
    samples: Any  # numpy structured array, one row per logged tick that checked out
    events: list[tuple[float, str, str, str]] = field(default_factory=list)
    end: dict[str, str] | None = None  # rigd_log_end metadata; None: the log was cut short
    truncated: str | None = None  # where and why reading stopped early, if it did
    damage: Damage = field(default_factory=Damage)
    first_damage: int | None = None  # byte offset of the first damage found
    writing: bool = False  # a rigd writer held the file's lock: the log is still being written
    recovered: dict[str, str] | None = None  # rigd_recovered metadata: made by `rigd recover`
    listed: dict[str, int] | None = None  # messages per topic by the file's summary section
    listed_metadata: list[str] = field(default_factory=list)  # metadata names, by the summary
    summary_notes: list[str] = field(default_factory=list)  # what its summary section says

    def losses(self) -> list[str]:
        """Human-readable account of what this log is missing or could not vouch for, empty
        if nothing."""
        out = self.damage.notes(self.first_damage)
        s = self.samples
        if len(s):
            if int(s["seq"][0]) and not self.meta.get("part"):  # a later part: in earlier ones
                out.append(f"{int(s['seq'][0])} samples missing before the first readable one")
            gaps = int(s["seq"][-1] - s["seq"][0] + 1 - len(s))
            dropped = int((self.end or {}).get("dropped", 0) or 0)
            if gaps:
                out.append(f"{gaps} samples missing inside the log" + (
                    f" ({dropped} dropped by a full sink queue)" if dropped else ""))
        if self.end is not None and int(self.end.get("dropped_events", 0) or 0):
            out.append(f"{self.end['dropped_events']} events lost to a full queue")
        if self.truncated:
            out.append(self.truncated)
        last = f"t = {float(s['t'][-1]) if len(s) else 0.0:.3f} s"
        if self.writing:
            out.append(f"the log is still being written (its writer holds the file's lock): "
                       f"this is what it held when read, up to {last}")
        elif self.end is None and "rigd_log_end" in self.listed_metadata:
            out.append("the log-end metadata record is damaged (the file's summary lists it): "
                       "how the daemon closed the log is unknown")
        elif self.end is None:
            out.append(f"the log was not closed (daemon and writer killed?): samples after "
                       f"{last} are lost")
        elif self.end.get("closed") == "false":
            out.append("the daemon ended without closing the log (killed?); the writer "
                       "sealed it: every sample the daemon handed over is here")
        elif self.end.get("samples", str(len(s))) != str(len(s)):
            out.append(f"the daemon logged {self.end['samples']} samples, "
                       f"{len(s)} are readable")
        out += self.summary_notes
        for topic, what, n in (("/rig/sample", "samples", len(s)),
                               ("/rig/event", "events", len(self.events))):
            want = (self.listed or {}).get(topic, n)
            if n < want:
                out.append(f"{want - n} of the {want} {what} the file's summary lists are "
                           f"missing")
        read = {self.end and "rigd_log_end", self.recovered and "rigd_recovered"}
        for name in sorted(set(self.listed_metadata) - read - {"rigd_log_end"}):
            out.append(f"the {name} metadata record the file's summary lists is damaged")
        if self.recovered and self.recovered.get("losses"):
            out.append(f"made by `rigd recover` from {self.recovered.get('source')}, which had "
                       f"lost: {self.recovered['losses']}")
        return out


def being_written(f) -> bool:
    """True while a rigd log writer holds its exclusive lock on the file (mcap_writer takes it
    before the first byte and the kernel drops it when the writer exits, however it dies).
    Tested with a shared lock that is dropped at once; a file system without flock: False."""
    import fcntl

    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    return False


def _decompress(comp: bytes, data, size: int) -> bytes:
    """A chunk's records; raises for anything a damaged chunk can do (never allocates more
    than the size its header and its compressed frame both declare)."""
    if size > MAX_CHUNK:
        raise ValueError("uncompressed size too large")
    if comp == b"zstd":
        import zstandard

        if zstandard.frame_content_size(data) not in (-1, size):
            raise ValueError("frame size differs from the chunk's")
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if comp == b"lz4":
        import lz4.frame

        if lz4.frame.get_frame_info(data)["content_size"] not in (0, size):
            raise ValueError("frame size differs from the chunk's")
        return lz4.frame.decompress(data)
    if comp == b"":
        return bytes(data)
    raise ValueError(f"unknown compression {comp!r}")


def _string(b, off: int, end: int | None = None) -> tuple[str, int]:
    """An MCAP string at off, inside b[:end]; its text and the offset after it."""
    (n,) = _U32.unpack_from(b, off)
    if off + 4 + n > (len(b) if end is None else end):
        raise ValueError("string runs past its record")
    return bytes(b[off + 4:off + 4 + n]).decode(), off + 4 + n


def _string_map(b, off: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(b, off)
    end, off, out = off + 4 + n, off + 4, {}
    if end > len(b):
        raise ValueError("map runs past its record")
    while off < end:
        k, off = _string(b, off)
        out[k], off = _string(b, off)
    return out, end


def _channel_counts(b, off: int) -> dict[int, int]:
    """channel_message_counts of the Statistics record whose body starts at off."""
    at = off + 8 + 2 + 4 * 4 + 8 + 8  # message, schema, channel/attachment/metadata/chunk
    (n,) = _U32.unpack_from(b, at)  # counts, message start and end time
    return {cid: cnt for cid, cnt in (struct.unpack_from("<HQ", b, at + 4 + i)
                                      for i in range(0, n - n % 10, 10))}


class Scan:
    """One pass over a file: every record that checks out, raw, and the damage met."""

    def __init__(self, mm) -> None:
        self.mm, self.size = mm, len(mm)
        self.schemas: dict[int, tuple[str, str, bytes]] = {}  # id: name, encoding, data
        self.channels: dict[int, tuple[str, str, int, dict]] = {}  # id: topic, enc, schema, md
        self.sample_ch = -1
        self.layout: encoding.Layout | None = None
        self.parts: list = []  # runs of whole sample records (HEAD + payload each)
        self.messages: list[tuple[int, int, int, int, bytes]] = []  # every other message
        self.metadata: list[tuple[str, dict[str, str]]] = []
        self.damage = Damage()
        self.first_damage: int | None = None
        self.truncated: str | None = None
        self._seen: set[tuple[int, int, int, int]] = set()  # chunk headers read
        self._loose: list = []  # sample records outside chunks, not yet checked
        self.listed: dict[int, int] | None = None  # messages per channel, by the summary
        self.listed_metadata: list[str] = []  # metadata record names, by the summary
        self.summary_notes: list[str] = []  # what the summary section says is wrong
        self._order: list[tuple[int, int, int]] = []  # (start, end, size) of chunks read
        self._max_seq: int | None = None  # of the newest sample kept
        self._max_t: float | None = None
        self._start: int | None = None  # start_epoch_ns of the config record (-1: none)

    def _epoch(self) -> int | None:
        """The run's start_epoch_ns from its config record (written before any sample), once
        read; None for a log from before the wall-clock timeline, or none read yet."""
        if self._start is None:
            for m in self.messages:
                topic = self.channels.get(m[0], ("",))[0]
                if topic == "/rig/config":
                    try:
                        v = json.loads(m[4]).get("start_epoch_ns")
                    except (ValueError, AttributeError, UnicodeDecodeError, RecursionError):
                        continue
                    self._start = v if isinstance(v, int) and not isinstance(v, bool) else -1
                    break
        return self._start if self._start is not None and self._start >= 0 else None

    # ---- top level -----------------------------------------------------------------------
    def run(self) -> None:
        try:
            self._walk()
        finally:
            self._flush_loose()

    def _flush_loose(self) -> None:
        if self._loose:
            self._take(self._loose, verified=False)
            self._loose = []

    def _walk(self) -> None:
        mm, size, pos = self.mm, self.size, len(MAGIC)
        while pos < size:
            op, end = -1, size + 1
            if size - pos >= 9:
                op, ln = _REC.unpack_from(mm, pos)
                end = pos + 9 + ln
            if end <= size and self._record(op, pos, end):
                if op == OP_DATA_END:
                    self._summary(end)
                    return
                if op == OP_FOOTER:
                    return
                pos = end
                continue
            nxt = self._resync(pos + 1)
            if nxt is None:
                self.truncated = (f"file ends inside a record at byte {pos} of {size}: the "
                                  f"rest is unreadable" if end > size and 0 < op <= 0x0F
                                  else f"damaged record at byte {pos} of {size}: nothing "
                                  f"readable after it")
                return
            self._skip(pos, nxt - pos)
            pos = nxt
        self.truncated = f"file ends without the MCAP footer at byte {size}"

    def _skip(self, at: int, nbytes: int) -> None:
        self.damage.bytes += nbytes
        if self.first_damage is None:
            self.first_damage = at

    def _resync(self, start: int) -> int | None:
        """Offset of the next record that looks whole (the caller's checks then judge it)."""
        mm, size = self.mm, self.size
        for m in _RESYNC.finditer(mm, start):
            at = m.start()
            (ln,) = _U64.unpack_from(mm, at + 1)
            if at + 9 + ln > size:
                continue
            op = mm[at]
            if op == OP_CHUNK:
                clen = _U32.unpack_from(mm, at + 37)[0]
                if ln >= 40 + clen and _U64.unpack_from(mm, at + 41 + clen)[0] == ln - 40 - clen:
                    return at
            else:
                return at
        return None

    def _record(self, op: int, pos: int, end: int) -> bool:
        """Handle one top-level record; False if it cannot be what its opcode says."""
        mm = self.mm
        if op == OP_CHUNK:
            self._flush_loose()
            return self._chunk(pos + 9, end)
        if op == OP_METADATA:
            try:
                name, off = _string(mm, pos + 9)
                md, off = _string_map(mm, off)
            except (ValueError, struct.error):
                return False
            if off != end:
                return False
            self.metadata.append((name, md))
            return True
        if op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):  # outside a chunk: no CRC covers it
            return self._inner(op, memoryview(bytes(mm[pos:end])), self._loose)
        return 0 < op <= OP_DATA_END or op >= 0x80  # other known records, private records

    def _summary(self, start: int) -> None:
        """The summary section (after DataEnd). When the footer's CRC vouches for it, its
        Statistics say how many messages each channel holds, its metadata index which metadata
        records exist and its chunk index the chunks' order, so a chunk missing whole or moved
        (every CRC intact) and a damaged log-end record are still noticed. Replay needs nothing
        else from it; a log cut short has none, and these three go unchecked."""
        mm, size, pos, stats, names, order = self.mm, self.size, start, None, [], []
        try:
            while pos + 9 <= size:
                op, ln = _REC.unpack_from(mm, pos)
                body = pos + 9
                if body + ln > size:
                    break
                if op == OP_STATISTICS:
                    stats = body
                elif op == OP_METADATA_INDEX:
                    names.append(_string(mm, body + 16, body + ln)[0])
                elif op == OP_CHUNK_INDEX:
                    t0, t1, _, _, n = struct.unpack_from("<QQQQI", mm, body)
                    _, at = _string(mm, body + 44 + n, body + ln)  # the compression's name
                    order.append((t0, t1, _U64.unpack_from(mm, at + 8)[0]))
                elif op == OP_FOOTER and ln == 20:
                    s_start, _, crc = struct.unpack_from("<QQI", mm, body)
                    if crc and zlib.crc32(mm[start:body + 16]) == crc:
                        self._check_summary(start, s_start, stats, names, order)
                        return
                    break
                pos = body + ln
        except (ValueError, struct.error, UnicodeDecodeError):
            pass  # the footer's CRC would fail too
        self.summary_notes.append(
            "the file's summary section (its indexes) is damaged or missing: replay does not "
            "need it, the mcap indexed reader and Foxglove do; `rigd recover` writes a copy "
            "with a new one")

    def _check_summary(self, start: int, s_start: int, stats: int | None, names: list[str],
                       order: list[tuple[int, int, int]]) -> None:
        self.listed_metadata = names
        if stats is not None:
            self.listed = _channel_counts(self.mm, stats)
        if s_start and s_start != start:
            self.summary_notes.append(
                f"the data section is {abs(start - s_start)} bytes "
                f"{'longer' if start > s_start else 'shorter'} than the file's summary "
                "records: bytes were inserted or lost")
        rank = {key: i for i, key in enumerate(order)}
        ranks = [rank[k] for k in self._order if k in rank]
        if any(b < a for a, b in zip(ranks, ranks[1:])):
            self.summary_notes.append(
                "chunks are not in the order the file's index lists: some were moved, so "
                "events may be out of order")

    # ---- chunks ----------------------------------------------------------------------------
    def _chunk(self, body: int, end: int) -> bool:
        mm = self.mm
        if end - body < _CHUNK.size + 8:
            return False
        t0, t1, usize, crc, clen = _CHUNK.unpack_from(mm, body)
        at = body + _CHUNK.size + clen
        if at + 8 > end or _U64.unpack_from(mm, at)[0] != end - at - 8:
            return False
        key = (t0, t1, usize, crc)
        if key in self._seen:
            self.damage.stale_chunks += 1
            return True
        try:
            buf = _decompress(bytes(mm[body + _CHUNK.size:at]), memoryview(mm)[at + 8:end],
                              usize)
            ok = len(buf) == usize and (not crc or zlib.crc32(buf) == crc)
        except Exception:  # noqa: BLE001 - whatever a damaged frame makes a decoder raise
            ok = False
        if not ok:
            self.damage.chunks += 1
            if self.first_damage is None:
                self.first_damage = body - 9
            return True
        self._seen.add(key)
        self._order.append(key[:3])
        self._records(buf, verified=bool(crc))
        return True

    def _records(self, buf: bytes, verified: bool) -> None:
        """Walk a decompressed chunk; a chunk not newer than the last is dropped whole."""
        runs, msgs, m0 = [], self.messages, len(self.messages)
        mv, off, n = memoryview(buf), 0, len(buf)
        while off < n:
            run = self._sample_run(buf, off)
            if run:
                runs.append(mv[off:off + run])
                off += run
                continue
            ln = _REC.unpack_from(buf, off)[1] if off + 9 <= n else n
            end = off + 9 + ln
            if end > n or not self._inner(buf[off], mv[off:end], runs):
                self.damage.records += 1
                break  # the next record's offset is unknown: the rest of the chunk is lost
            off = end
        if runs and self._take(runs, verified) < 0:
            del msgs[m0:]
            self.damage.stale_chunks += 1

    def _take(self, runs: list, verified: bool) -> int:
        """Check sample records (whole, in file order) and keep the payloads of those that
        pass; the number kept, or -1 for a verified chunk older than what was read."""
        import numpy as np

        data = runs[0] if len(runs) == 1 else b"".join(runs)
        rows = np.frombuffer(data, dtype=self._rows)
        with np.errstate(invalid="ignore", over="ignore"):
            t_ns = np.rint(rows["t"] * 1e9)
            t_int = np.clip(np.nan_to_num(t_ns), -2.0**62, 2.0**62).astype(np.int64)
            log = rows["_log"].view(np.int64)
            # log_time is rig time (logs before the wall-clock timeline: it vouches for t), the
            # run's start epoch plus rig time (virtual clock: so does it), or the tick's wall
            # time (wall and device clocks): then t must be rig time >= 0 within a day of what
            # the wall time says since the start (a stall, a clock step are far less)
            on_time = rows["_log"].astype(np.float64) == t_ns
            epoch = self._epoch()
            if epoch is not None:
                on_time |= np.isfinite(rows["t"]) & (((log - t_int) == epoch) | (
                    (log == rows["wall_ns"]) & (rows["t"] >= 0.0)
                    & (np.abs(rows["wall_ns"] - t_int - epoch) <= WALL_SLACK_NS)))
            ok = ((rows["_cdr"] == 0x100) & (rows["_seq"] == (rows["seq"] & 0xFFFFFFFF))
                  & on_time & (rows["_pub"] == rows["wall_ns"]))
        idx = np.flatnonzero(ok)
        if not len(idx):
            self.damage.samples += len(rows)
            return 0
        if verified and self._max_seq is not None and int(rows["seq"][idx[0]]) <= self._max_seq:
            return -1
        for name, rise, top in (("seq", np.greater, self._max_seq),
                                ("t", np.greater_equal, self._max_t)):
            v = rows[name][idx]
            good = np.ones(len(v), bool)  # above all before it, in this chunk and older ones
            good[1:] = rise(v[1:], np.maximum.accumulate(v)[:-1])
            if top is not None:
                good &= rise(v, v.dtype.type(top))
            ok[idx[~good]] = False
        kept = int(np.count_nonzero(ok))
        self.damage.samples += len(rows) - kept
        if not kept:
            return 0
        last = rows[ok][-1]
        self._max_seq, self._max_t = int(last["seq"]), float(last["t"])
        body = np.frombuffer(data, dtype=self._body)["body"]  # each payload as one value
        self.parts.append(body.copy() if kept == len(rows) else body[ok])
        if not verified:
            self.damage.unverified += kept
        return kept

    def _sample_run(self, buf: bytes, off: int) -> int:
        """Bytes of whole sample records back to back from off (0: none there)."""
        if self.sample_ch < 0:
            return 0
        import numpy as np

        cnt = min((len(buf) - off) // self.stride, RUN)
        if not cnt:
            return 0
        h = np.frombuffer(buf, dtype=self._head, count=cnt, offset=off)
        good = (h["op"] == OP_MESSAGE) & (h["len"] == self.stride - 9) & (
            h["ch"] == self.sample_ch)
        return (cnt if good.all() else int(good.argmin())) * self.stride

    def _inner(self, op: int, rec: memoryview, runs: list) -> bool:
        """One schema, channel or message record (header included), a sample record onto
        runs; False if malformed."""
        body = rec[9:]
        try:
            if op == OP_MESSAGE:
                ch, seq, lt, pt = _MSG.unpack_from(body)
                if ch == self.sample_ch:
                    if len(rec) != self.stride:
                        self.damage.samples += 1
                    else:
                        runs.append(rec)
                elif ch in self.channels:
                    self.messages.append((ch, seq, lt, pt, bytes(body[22:])))
                else:
                    self.damage.records += 1
                return True
            if op == OP_SCHEMA:
                (sid,) = struct.unpack_from("<H", body)
                name, off = _string(body, 2)
                enc, off = _string(body, off)
                (n,) = _U32.unpack_from(body, off)
                if off + 4 + n != len(body):
                    return False
                self.schemas.setdefault(sid, (name, enc, bytes(body[off + 4:])))
                return True
            if op == OP_CHANNEL:
                cid, sid = struct.unpack_from("<HH", body)
                topic, off = _string(body, 4)
                enc, off = _string(body, off)
                md, off = _string_map(body, off)
                if off != len(body):
                    return False
                if cid not in self.channels:
                    self.channels[cid] = (topic, enc, sid, md)
                    if topic == "/rig/sample" and self.sample_ch < 0 and sid in self.schemas:
                        self._sample_channel(cid, self.schemas[sid][2].decode())
                return True
        except (ValueError, struct.error, UnicodeDecodeError):
            return False
        return op >= 0x80  # private records may sit in a chunk; anything else is garbage

    def _sample_channel(self, cid: int, schema: str) -> None:
        import numpy as np

        lay = encoding.parse_schema(schema)  # ValueError: not a schema rigd writes
        if not {"seq", "t", "wall_ns"} <= set(lay.names):
            raise ValueError("a rigd sample has seq, t and wall_ns")
        self.layout, self.sample_ch, self.stride = lay, cid, HEAD + lay.size
        self._head = np.dtype({"names": ["op", "len", "ch"], "formats": ["u1", "<u8", "<u2"],
                               "offsets": [0, 1, 9], "itemsize": self.stride})
        self._body = np.dtype({"names": ["body"], "formats": [f"V{lay.size}"],
                               "offsets": [HEAD], "itemsize": self.stride})
        at = {n: HEAD + o for n, o in zip(lay.names, lay.offsets)}
        self._rows = np.dtype({  # what the checks read of a whole sample record
            "names": ["_seq", "_log", "_pub", "_cdr", "seq", "t", "wall_ns"],
            "formats": ["<u4", "<u8", "<i8", "<u4", "<u8", "<f8", "<i8"],
            "offsets": [11, 15, 23, 31, at["seq"], at["t"], at["wall_ns"]],
            "itemsize": self.stride})

    # ---- results ---------------------------------------------------------------------------
    def samples(self):
        """Every sample that passed the checks, as one numpy array of the layout's dtype."""
        import numpy as np

        dt = self.layout.numpy_dtype()
        if not self.parts:
            return np.zeros(0, dt)
        out = np.concatenate(self.parts).view(dt)
        self.parts = []
        return out

    def config_and_events(self) -> tuple[dict | None, list[tuple[float, str, str, str]]]:
        """The first /rig/config message that decodes, and every /rig/event that does; the
        messages that do not are dropped (counted)."""
        topics = {cid: c[0] for cid, c in self.channels.items()}
        meta, events, good = None, [], []
        for m in self.messages:
            topic = topics.get(m[0])
            try:
                if topic == "/rig/event":
                    events.append(encoding.decode_event(m[4]))
                elif topic == "/rig/config" and meta is None:
                    meta = json.loads(m[4])
                    if not isinstance(meta, dict) or "config" not in meta:
                        meta = None
                        raise ValueError("not a rigd config record")
            except (ValueError, struct.error, UnicodeDecodeError, IndexError, RecursionError):
                self.damage.events += 1
                continue
            good.append(m)
        self.messages = good
        return meta, events

    def notes(self) -> list[str]:
        """What this scan skipped or could not read, in the words of Log.losses."""
        return self.damage.notes(self.first_damage) + [
            x for x in (*self.summary_notes, self.truncated) if x]


def scan(path: str | Path) -> tuple[Scan, bool]:
    """Scan a file's records; (scan, still being written). LogError if it is not MCAP."""
    from ..files import FileError, opened, shown

    p = Path(path)
    try:
        with opened(p, "log file", None) as (f, st):  # a FIFO would block, /dev/zero map
            return _scan_open(f, st.st_size, shown(p))
    except FileError as exc:
        raise LogError(str(exc)) from None


def _scan_open(f, size: int, p: str) -> tuple[Scan, bool]:
    """scan() of an opened regular file of `size` bytes, named p in errors."""
    writing = being_written(f)
    head = f.read(len(MAGIC))
    if head != MAGIC[:len(head)]:
        raise LogError(f"{p}: not an MCAP file (bad magic)")
    if size <= len(MAGIC):
        what = ("is empty" if not size else "holds only the MCAP magic"
                if size == len(MAGIC) else "ends inside the MCAP magic")
        raise LogError(f"{p}: not a rigd log (the file {what}"
                       + (": its writer is just starting)" if writing else ")"))
    with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        sc = Scan(mm)
        sc.run()
        sc.mm = None
    return sc, writing


def read_file(path: str | Path) -> Log:
    """Every record of one rigd log file that checks out; raises LogError for a file that is
    not one. A split run's directory is read by rigd.logs.parts.read_log (rigd.logs.load)."""
    if os.path.isdir(path):  # False, not an error, for a name that cannot be looked up
        raise LogError(f"{path}: a directory, not a log file (a split run's directory opens "
                       f"with rigd.logs.load)")
    return log_of(path, *scan(path))


def log_of(path: str | Path, sc: Scan, writing: bool) -> Log:
    """The Log of a scanned file (its samples leave the scan); LogError if not a rigd log."""
    meta, events = sc.config_and_events()
    if meta is None or sc.layout is None:
        notes = sc.notes()
        raise LogError(f"{path}: " + ("not a rigd log (no /rig/config and /rig/sample "
                                      "channels)" if not notes else "not a readable rigd log: "
                                      "its config record or sample channel is lost")
                       + "".join(f"; {x}" for x in notes))
    md = {name: dict(m) for name, m in reversed(sc.metadata)}  # the first of each name
    listed = None if sc.listed is None else {
        sc.channels[cid][0]: n for cid, n in sc.listed.items() if cid in sc.channels}
    end, notes = md.get("rigd_log_end"), sc.summary_notes
    bad = implausible_end(end)
    if bad:  # metadata sits outside the chunks' CRCs: a damaged value is only seen here
        end, notes = None, [*notes, f"the log-end metadata record is implausible ({bad}): "
                                    f"how the daemon closed the log is unknown"]
    return Log(str(path), meta, sc.layout, sc.samples(), events, end,
               sc.truncated, sc.damage, sc.first_damage, writing, md.get("rigd_recovered"),
               listed, sc.listed_metadata, notes)


END_COUNTS = ("samples", "dropped", "dropped_events", "part")  # rigd_log_end's integer fields
END_CLOSED = ("true", "false", "split")  # by the daemon, by the writer alone, at a split


def implausible_end(end: dict[str, str] | None) -> str:
    """What is wrong with a rigd_log_end record ('' if nothing): counts must be decimal
    integers and `closed` one of END_CLOSED, as the writer writes them."""
    if end is None:
        return ""
    for k in END_COUNTS:
        v = end.get(k)
        if v is not None and not (v.isascii() and v.isdigit()):
            return f"{k} = {v!r}"
    v = end.get("run_samples")  # a split run's total; "" when the daemon was killed
    if v and not (v.isascii() and v.isdigit()):
        return f"run_samples = {v!r}"
    if end.get("closed", "true") not in END_CLOSED:
        return f"closed = {end['closed']!r}"
    return ""
