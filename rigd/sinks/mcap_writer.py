"""The MCAP writer process: reads frames from stdin, writes the log to an inherited fd.

Why a process: on the virtual clock a writer *thread* costs the loop its CPU time through the
GIL (add_message ~3.6 us, chunk compression ~4.5 ms per MiB); in a process, encoding,
indexing and compression run on the other core, and the daemon pays a struct pack per tick.

While it writes, the process holds an flock on the file (`lock`): that is how a reader knows
the log is still being written.

Crash safety: the open chunk is closed and written out (Writer.flush) at least every
`flush_s` of wall time while data arrives, so a SIGKILL of both processes loses at most
flush_s plus the daemon's batch time of samples. If only the daemon dies, stdin reaches EOF and
this process seals the file itself (indexed, with an error event saying the daemon vanished).
It ignores the daemon's stop signals (SIGINT, SIGTERM, SIGHUP, SIGQUIT): a Ctrl-C or a closed
terminal reaches the whole process group, and the daemon, not the terminal, decides when the
log ends. It runs at nice 10, so it never preempts the loop.

Frames: kind (1 byte) + length (uint32 LE) + payload:
  C: JSON {"config": ..., "toml": ..., "rigd_version": ..., "fields": [...], ...}; its
     "config_schema" (rigd.config.record_schema) becomes the channel's schema, not the record's
  S: packed sample structs back to back (encoding.Layout), each becomes one /rig/sample message
  E: int64 log_time_ns, int64 wall_ns, CDR event payload
  O: JSON of new split and retention settings (a reload), applied from the next sample on
  Z: JSON of the log-end metadata, then the file is finished
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import struct
import sys
import time

from ..files import write_atomic
from . import encoding
from .encoding import CDR_LE, encode_event

FRAME = struct.Struct("<cI")
EV_HEAD = struct.Struct("<qq")
F64, I64, U64 = struct.Struct("<d"), struct.Struct("<q"), struct.Struct("<Q")
INDEX = "index.json"  # a split run's list of files, in its directory
INDEX_FORMAT = "rigd-split-log/1"
# the writer's options (argv[4], JSON); dir is set for a split log: its directory. Without a
# start epoch (the daemon always gives one) log_time is rig time, as in logs before the epoch.
PART_B = 160 << 10  # what a part costs beyond its samples: its head and summary (the schemas)
ROLL_EVERY = 8  # samples between looks at the open part's size (a split by size)
SEAL_B = 8 << 10  # a part's summary beyond its config schema: the other schemas, channels, ...
CHUNK_INDEX_B = 128  # and per chunk, its index record
DEFAULTS = {"virtual": True, "epoch_ns": 0, "dir": "", "stem": "", "first": "",
            "split_s": 0.0, "split_bytes": 0, "keep_files": 0, "keep_bytes": 0, "keep_s": 0.0}


def frame(kind: bytes, payload: bytes) -> bytes:
    return FRAME.pack(kind, len(payload)) + payload


def chunk_bytes(chunk_size: int, split_bytes: int) -> int:
    """The chunk size of a part: at most an eighth of split_bytes, so that the part's size,
    which grows a chunk at a time, can roll close to it (at least 16 KiB)."""
    return max(16 << 10, min(chunk_size, split_bytes // 8)) if split_bytes > 0 else chunk_size


class Part:
    """One MCAP file of the log, open for writing: its mcap.Writer and what it holds."""

    def __init__(self, out, name: str, index: int, compression: str, chunk_size: int) -> None:
        from .mcap_lib import writer_module

        mcap = writer_module()
        CompressionType, Writer = mcap.CompressionType, mcap.Writer
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}[compression]
        self.out, self.name, self.index = out, name, index
        self.w = Writer(out, chunk_size=chunk_size, compression=comp)
        self.w.start(profile="", library="rigd")
        self.samples = 0
        self.seal_b = 0  # what sealing it adds beyond its chunks: the summary (its schemas)
        self.first_seq = self.last_seq = -1
        self.start_t = self.end_t = 0.0
        self.start_ns = self.end_ns = 0  # log_time of its first and last sample
        self.opened_ns = time.time_ns()

    def entry(self, closed: bool) -> dict:
        """This part's line in the run's index."""
        return {"file": self.name, "part": self.index, "closed": closed,
                "samples": self.samples, "first_seq": self.first_seq,
                "last_seq": self.last_seq, "start_t": self.start_t, "end_t": self.end_t,
                "start_ns": self.start_ns, "end_ns": self.end_ns}


class LogWriter:
    """Owns the log: schemas, channels, time-bounded chunks, and, for a split log (`opts`
    split_s / split_bytes), the roll to the next file, the run's index and retention."""

    def __init__(self, out, compression: str, flush_s: float, chunk_size: int,
                 opts: dict | None = None) -> None:
        o = self.opts = {**DEFAULTS, **(opts or {})}
        self.compression, self.chunk_size = compression, chunk_size
        self.flush_s = flush_s
        self.next_flush = time.monotonic() + flush_s
        self.dirty = False
        self.sample_ch = self.event_ch = self.config_ch = -1
        self.last_t = 0.0
        self.last_ns = o["epoch_ns"]  # log_time of the newest sample
        self.virtual, self.epoch_ns = o["virtual"], o["epoch_ns"]
        self.split = bool(o["dir"]) and (o["split_s"] > 0 or o["split_bytes"] > 0)
        self.next_split_t = o["split_s"] if o["split_s"] > 0 else math.inf
        self.meta: dict | None = None
        self.closed: list[dict] = []  # index entries of the parts already sealed
        self.deleted: list[dict] = []
        self.out = out
        self.part: Part | None = None  # begun with the config: no header without it

    @property
    def w(self):
        return self.part.w

    def _chunk(self) -> int:
        return chunk_bytes(self.chunk_size, self.opts["split_bytes"] if self.split else 0)

    def log_time(self, t: float, wall_ns: int) -> int:
        """MCAP log_time on the wall-clock timeline: the wall time of a wall or device clock's
        tick, the run's start epoch plus rig time on the virtual clock."""
        return self.epoch_ns + max(0, int(round(t * 1e9))) if self.virtual else wall_ns

    def config(self, meta: dict) -> None:
        lay = encoding.layout(meta["fields"])
        self.size = lay.size
        self.o_t = lay.offsets[lay.names.index("t")]
        self.o_wall = lay.offsets[lay.names.index("wall_ns")]
        self.o_seq = lay.offsets[lay.names.index("seq")]
        self.schema = meta.pop("config_schema", None) or {"type": "object",
                                                           "title": "rigd config"}
        self.schema_b = json.dumps(self.schema).encode()
        self.meta = meta
        if self.part is not None:
            return  # one config per log: a second frame (a damaged stream) changes nothing
        self.part = Part(self.out, self.opts["first"], 0, self.compression, self._chunk())
        self._register(self.epoch_ns if self.virtual else time.time_ns())
        self.write_index()

    def _register(self, log_time: int) -> None:
        """Schemas, channels and the config record: every part carries them, so each file is
        readable on its own."""
        w, meta = self.w, self.meta
        cs = w.register_schema("rigd/Config", "jsonschema", self.schema_b)
        self.config_ch = w.register_channel("/rig/config", "json", cs)
        lay = encoding.layout(meta["fields"])
        ss = w.register_schema(encoding.SAMPLE_SCHEMA, "ros2msg", lay.schema_text().encode())
        self.sample_ch = w.register_channel("/rig/sample", "cdr", ss)
        es = w.register_schema(encoding.EVENT_SCHEMA, "ros2msg", encoding.EVENT_MSG.encode())
        self.event_ch = w.register_channel("/rig/event", "cdr", es)
        body = {**meta, "part": self.part.index} if self.split else meta
        w.add_message(self.config_ch, log_time, json.dumps(body).encode(), time.time_ns(), 0)
        w.flush()
        self.part.seal_b = len(self.schema_b) + SEAL_B  # the summary repeats them, uncompressed

    def samples_frame(self, data: bytes) -> None:
        ch, size = self.sample_ch, self.size
        o_t, o_wall, o_seq = self.o_t, self.o_wall, self.o_seq
        virtual, epoch, split_t = self.virtual, self.epoch_ns, self.next_split_t
        pt, plt, pseq = self.last_t, self.last_ns, -1  # the previous sample's
        part, add = self.part, self.w.add_message
        by_size = self.split and self.opts["split_bytes"] > 0
        for off in range(0, len(data) - size + 1, size):
            (t,) = F64.unpack_from(data, off + o_t)
            (wall,) = I64.unpack_from(data, off + o_wall)
            (seq,) = U64.unpack_from(data, off + o_seq)
            if t >= split_t or (by_size and not part.samples % ROLL_EVERY and part.samples
                                and self.full()):  # the next part opens before this sample
                if pseq >= 0:
                    part.last_seq, part.end_t, part.end_ns = pseq, pt, plt
                self.last_t, self.last_ns = pt, plt
                self.roll(t)
                part, add, ch, split_t = self.part, self.w.add_message, self.sample_ch, \
                    self.next_split_t
            lt = epoch + max(0, int(round(t * 1e9))) if virtual else wall
            if part.samples == 0:
                part.first_seq, part.start_t, part.start_ns = seq, t, lt
            part.samples += 1
            add(ch, lt, CDR_LE + data[off:off + size], wall, seq & 0xFFFFFFFF)
            pt, plt, pseq = t, lt, seq
        if pseq >= 0:
            part.last_seq, part.end_t, part.end_ns = pseq, pt, plt
        self.last_t, self.last_ns = pt, plt
        self.dirty = True

    def full(self) -> bool:
        """The open part has reached split_bytes: what its chunks put in the file so far, and
        its summary to come (its schemas again, an index entry per chunk)."""
        part = self.part
        chunks = part.samples * self.size // self._chunk() + 1
        return part.out.tell() + part.seal_b + CHUNK_INDEX_B * chunks >= \
            self.opts["split_bytes"]

    def event_frame(self, data: bytes) -> None:
        log_time, wall = EV_HEAD.unpack_from(data)
        lt = self.epoch_ns + log_time if self.virtual else wall
        self.w.add_message(self.event_ch, lt, data[EV_HEAD.size:], wall, 0)
        self.dirty = True

    def event(self, t: float, severity: str, code: str, message: str) -> None:
        now = time.time_ns()
        self.w.add_message(self.event_ch, self.log_time(t, now),
                           encode_event(t, severity, code, message), now, 0)

    def maybe_flush(self) -> float:
        """Close the open chunk when flush_s has passed; return seconds to the next flush."""
        now = time.monotonic()
        if now >= self.next_flush:
            if self.dirty:
                self.w.flush()
                self.dirty = False
            self.next_flush = now + self.flush_s
        return self.next_flush - now

    # ---- split logs ----------------------------------------------------------------------
    def retune(self, opts: dict) -> None:
        """New split_s / split_bytes / keep_*: the next time boundary is the first multiple of
        the new split_s after the newest sample; retention applies at once."""
        if not self.opts["dir"]:
            return  # one file from the start: it stays one
        self.opts.update(opts)
        s = self.opts["split_s"]
        self.next_split_t = (math.floor(self.last_t / s) + 1) * s if s > 0 else math.inf
        self.split = True
        self._retain(self.last_t)
        self.write_index()

    def roll(self, t: float) -> None:
        """Seal the open part and go on in the next one; apply retention to the sealed ones.
        Nothing is lost or repeated: the roll happens between two samples."""
        old = self.part
        self._seal(old, {"closed": "split", "part": str(old.index), "samples": old.samples})
        self.closed.append({**old.entry(True), "bytes": _size(self._path(old.name))})
        while t >= self.next_split_t:
            self.next_split_t += self.opts["split_s"]
        name = part_name(self.opts["stem"], old.index + 1)
        fd = os.open(self._path(name), os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        lock(fd)  # the open part is locked while written; a sealed one was unlocked on close
        self.part = Part(os.fdopen(fd, "wb", buffering=1 << 16), name, old.index + 1,
                         self.compression, self._chunk())
        self._register(self.last_ns)
        self._retain(t)
        self.write_index()

    def _seal(self, part: Part, end: dict) -> None:
        part.w.add_metadata("rigd_log_end", {k: str(v) for k, v in end.items()})
        part.w.finish()
        part.out.flush()
        if part is not self.part or self.split:
            part.out.close()

    def _path(self, name: str) -> str:
        return os.path.join(self.opts["dir"], name)

    def _retain(self, t: float) -> None:
        """Delete the oldest sealed parts while the run keeps more files, bytes or age than
        [log] keep_files / keep_mb / keep_s allow. The open part and the newest sealed one are
        never touched: just after a roll the open part holds next to nothing, and the run's
        recent history is in the part before it."""
        o = self.opts
        now = time.time_ns()
        while len(self.closed) > 1:
            oldest = self.closed[0]
            total = sum(e["bytes"] for e in self.closed) + self.part.out.tell()
            why = ("keep_files" if o["keep_files"] and len(self.closed) + 1 > o["keep_files"]
                   else "keep_mb" if o["keep_bytes"] and total > o["keep_bytes"]
                   else "keep_s" if o["keep_s"] and (now - oldest["end_ns"]) * 1e-9 > o["keep_s"]
                   else None)
            if why is None:
                return
            self.closed.pop(0)
            try:
                os.unlink(self._path(oldest["file"]))
                self.deleted.append({**oldest, "deleted_by": why})
                self.event(t, "info", "log_deleted", f"retention ({why}): deleted "
                           f"{oldest['file']}")  # the index says what it held
            except OSError as exc:
                self.event(t, "warning", "log_delete_failed",
                           f"retention ({why}): cannot delete {oldest['file']}: "
                           f"{exc.strerror or exc}")

    def write_index(self, final: bool = False) -> None:
        """The run's files in order, written atomically (a temp file renamed over it)."""
        if not self.split:
            return
        files = self.closed + ([] if final else [self.part.entry(False)])
        doc = {"format": INDEX_FORMAT, "stem": self.opts["stem"], "files": files,
               "deleted": self.deleted, "complete": final}
        write_atomic(self._path(INDEX), json.dumps(doc, indent=1))

    def finish(self, end: dict | None) -> None:
        """Seal the log. Without a config (the daemon died before the writer read it) no byte
        was written, and none is: an empty file says plainly that nothing was logged."""
        if self.part is None:
            return
        if end is None:
            self.event(self.last_t, "error", "log_unclosed",
                       "the daemon ended without closing the log (killed?); this file was "
                       "sealed by the writer process")
            end = {"closed": "false"}
        part = self.part
        if self.split:  # this part's own count; the run's totals as the daemon gave them
            end = {**end, "part": part.index, "run_samples": end.get("samples", ""),
                   "samples": part.samples}
        self._seal(part, end)
        if self.split:
            self.closed.append({**part.entry(True), "bytes": _size(self._path(part.name))})
            self.write_index(final=True)


def part_name(stem: str, index: int) -> str:
    """A split log's file names sort in order: <stem>-00000.mcap, <stem>-00001.mcap, ..."""
    return f"{stem}-{index:05d}.mcap"


def _size(path: str) -> int:
    try:
        return os.path.getsize(path)
    except OSError:
        return 0


def main(argv: list[str]) -> int:
    """Exit code 0, or the errno of the OSError that stopped the writer (28: disk full), with one
    line on stderr instead of a traceback; the daemon turns the code into its event."""
    from ..console import say

    try:
        return _serve(argv)
    except OSError as exc:
        say(f"rigd log writer: {exc.strerror or exc}")  # a dead terminal must not hide the code
        return exc.errno if exc.errno and 0 < exc.errno < 126 else 1
    except KeyboardInterrupt:  # a SIGINT sent to this pid before it ignored them
        say("rigd log writer: interrupted before it could seal the log (`rigd recover` "
            "repairs it)")
        return 130
    except Exception as exc:  # noqa: BLE001 - rigd's own defect: one line, never a traceback
        say(f"rigd log writer: internal error {type(exc).__name__}: {exc} (`rigd recover` "
            f"repairs the log)")
        return 1


def lock(fd: int) -> None:
    """Hold an exclusive advisory lock (flock) on the log until this process exits, so replay
    and recover can tell a log still being written from one whose writer died: the kernel
    drops a flock with the last descriptor, however the process ends, so no stale lock is
    left (a lock file or pid would be). A reader tests it with a shared lock it drops at once:
    a few short retries cover that instant; a file system without flock goes unlocked."""
    import fcntl

    for _ in range(50):
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            time.sleep(0.01)
        except OSError:
            return


def _serve(argv: list[str]) -> int:
    fd, compression, flush_s, chunk_size = int(argv[0]), argv[1], float(argv[2]), int(argv[3])
    opts = json.loads(argv[4]) if len(argv) > 4 else None
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
        signal.signal(sig, signal.SIG_IGN)
    os.nice(10)  # on a busy machine the control loop, not the log, gets the CPU first
    lock(fd)
    out = os.fdopen(fd, "wb", buffering=1 << 16)
    lw = LogWriter(out, compression, flush_s, chunk_size, opts)
    inp = sys.stdin.buffer.fileno()
    buf = bytearray()
    end: dict | None = None
    eof = False
    while not eof and end is None:
        ready, _, _ = select.select([inp], [], [], lw.maybe_flush())
        if ready:
            chunk = os.read(inp, 1 << 20)
            if not chunk:
                eof = True
            buf += chunk
        pos = 0
        while len(buf) - pos >= FRAME.size:
            kind, n = FRAME.unpack_from(buf, pos)
            if len(buf) - pos - FRAME.size < n:
                break
            body = bytes(memoryview(buf)[pos + FRAME.size:pos + FRAME.size + n])  # one copy
            pos += FRAME.size + n
            if kind == b"C":
                lw.config(json.loads(body))
            elif lw.part is None:
                continue  # nothing can be logged before the config (never sent so)
            elif kind == b"S":
                lw.samples_frame(body)
            elif kind == b"E":
                lw.event_frame(body)
            elif kind == b"O":
                lw.retune(json.loads(body))
            elif kind == b"Z":
                end = json.loads(body)
                break
        del buf[:pos]
    lw.finish(end)
    if not out.closed:
        out.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
