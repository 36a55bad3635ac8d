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
It ignores SIGINT/SIGTERM: a Ctrl-C reaches the whole process group, and the daemon, not the
terminal, decides when the log ends. It runs at nice 10, so it never preempts the loop.

Frames: kind (1 byte) + length (uint32 LE) + payload:
  C: JSON {"config": ..., "toml": ..., "rigd_version": ..., "fields": [...], ...}
  S: packed sample structs back to back (encoding.Layout), each becomes one /rig/sample message
  E: int64 log_time_ns, int64 wall_ns, CDR event payload
  Z: JSON of the log-end metadata, then the file is finished
"""

from __future__ import annotations

import json
import os
import select
import signal
import struct
import sys
import time

from . import encoding
from .encoding import CDR_LE, encode_event

FRAME = struct.Struct("<cI")
EV_HEAD = struct.Struct("<qq")
F64, I64, U64 = struct.Struct("<d"), struct.Struct("<q"), struct.Struct("<Q")


def frame(kind: bytes, payload: bytes) -> bytes:
    return FRAME.pack(kind, len(payload)) + payload


class LogWriter:
    """Owns the mcap.Writer: schemas, channels, time-bounded chunks."""

    def __init__(self, out, compression: str, flush_s: float, chunk_size: int) -> None:
        from mcap.writer import CompressionType, Writer

        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}[compression]
        self.out = out
        self.w = Writer(out, chunk_size=chunk_size, compression=comp)
        self.w.start(profile="", library="rigd")
        self.flush_s = flush_s
        self.next_flush = time.monotonic() + flush_s
        self.dirty = False
        self.sample_ch = self.event_ch = -1
        self.last_t = 0.0

    def config(self, meta: dict) -> None:
        w = self.w
        lay = encoding.layout(meta["fields"])
        self.size = lay.size
        self.o_t = lay.offsets[lay.names.index("t")]
        self.o_wall = lay.offsets[lay.names.index("wall_ns")]
        self.o_seq = lay.offsets[lay.names.index("seq")]
        cs = w.register_schema("rigd/Config", "jsonschema",
                               json.dumps({"type": "object", "title": "rigd config"}).encode())
        cc = w.register_channel("/rig/config", "json", cs)
        ss = w.register_schema(encoding.SAMPLE_SCHEMA, "ros2msg", lay.schema_text().encode())
        self.sample_ch = w.register_channel("/rig/sample", "cdr", ss)
        es = w.register_schema(encoding.EVENT_SCHEMA, "ros2msg", encoding.EVENT_MSG.encode())
        self.event_ch = w.register_channel("/rig/event", "cdr", es)
        now = time.time_ns()
        w.add_message(cc, 0, json.dumps(meta).encode(), now, 0)
        w.flush()

    def samples_frame(self, data: bytes) -> None:

        add, ch, size = self.w.add_message, self.sample_ch, self.size
        o_t, o_wall, o_seq = self.o_t, self.o_wall, self.o_seq
        t = self.last_t
        for off in range(0, len(data) - size + 1, size):
            (t,) = F64.unpack_from(data, off + o_t)
            (wall,) = I64.unpack_from(data, off + o_wall)
            (seq,) = U64.unpack_from(data, off + o_seq)
            add(ch, int(round(t * 1e9)), CDR_LE + data[off:off + size], wall, seq & 0xFFFFFFFF)
        self.last_t = t
        self.dirty = True

    def event_frame(self, data: bytes) -> None:
        log_time, wall = EV_HEAD.unpack_from(data)
        self.w.add_message(self.event_ch, log_time, data[EV_HEAD.size:], wall, 0)
        self.dirty = True

    def event(self, t: float, severity: str, code: str, message: str) -> None:
        self.w.add_message(self.event_ch, encoding.log_time_ns(t),
                           encode_event(t, severity, code, message), time.time_ns(), 0)

    def maybe_flush(self) -> float:
        """Close the open chunk when flush_s has passed; return seconds to the next flush."""
        now = time.monotonic()
        if now >= self.next_flush:
            if self.dirty:
                self.w.flush()
                self.dirty = False
            self.next_flush = now + self.flush_s
        return self.next_flush - now

    def finish(self, end: dict | None) -> None:
        if end is None:
            self.event(self.last_t, "error", "log_unclosed",
                       "the daemon ended without closing the log (killed?); this file was "
                       "sealed by the writer process")
            end = {"closed": "false"}
        self.w.add_metadata("rigd_log_end", {k: str(v) for k, v in end.items()})
        self.w.finish()
        self.out.flush()


def main(argv: list[str]) -> int:
    """Exit code 0, or the errno of the OSError that stopped the writer (28: disk full), with one
    line on stderr instead of a traceback; the daemon turns the code into its event."""
    try:
        return _serve(argv)
    except OSError as exc:
        print(f"rigd log writer: {exc.strerror or exc}", file=sys.stderr)
        return exc.errno if exc.errno and 0 < exc.errno < 126 else 1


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
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    os.nice(10)  # on a busy machine the control loop, not the log, gets the CPU first
    lock(fd)
    out = os.fdopen(fd, "wb", buffering=1 << 16)
    lw = LogWriter(out, compression, flush_s, chunk_size)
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
            if kind == b"S":
                lw.samples_frame(body)
            elif kind == b"E":
                lw.event_frame(body)
            elif kind == b"C":
                lw.config(json.loads(body))
            elif kind == b"Z":
                end = json.loads(body)
                break
        del buf[:pos]
    lw.finish(end)
    out.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
