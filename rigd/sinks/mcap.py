"""The MCAP log sink: every tick on /rig/sample, the config on /rig/config, events on
/rig/event (docs/logging.md documents channels, fields and units).

This side runs in the daemon: the control thread packs each record (encoding.Layout) and
batches the bytes (base.QueueSink); the feeder thread joins each batch into one frame and
writes it down a pipe to the writer process (mcap_writer.py), which owns the file. The pipe
write releases the GIL, so the loop pays a struct pack and a list append per tick.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from ..runtime.record import fields
from . import encoding
from .base import QueueSink, SinkError
from .mcap_writer import EV_HEAD, FRAME, PART_B, chunk_bytes, frame, part_name

# what the free-space guard counts on its way to the disk besides the packed samples
MSG_B = 64  # per sample: its MCAP message record and message index entry
END_B = 256 << 10  # the log's end: the last events, the summary (the schemas again), the index
READ_B = (1 << 20) + (64 << 10)  # in the pipe and the writer's read buffer, not yet in a chunk
NO_LIMIT = 1 << 62


def default_path(controller: str, directory: str = "runs") -> Path:
    """runs/<UTC timestamp>-<controller>.mcap, with -2, -3 ... if that name is taken (as a
    file, or as the directory of a split log)."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    base = Path(directory) / f"{stamp}-{controller}"
    p, i = base.with_suffix(".mcap"), 1
    while p.exists() or p.with_suffix("").exists():
        i += 1
        p = Path(f"{base}-{i}.mcap")
    return p


def split_dir(path: str | Path) -> Path:
    """The directory of a split log: the log path without its .mcap suffix."""
    p = Path(path)
    return p.with_suffix("") if p.suffix == ".mcap" else p


@dataclass(frozen=True)
class Split:
    """How the writer splits and prunes a log ([log] split_s ... keep_s, in writer units)."""

    split_s: float = 0.0
    split_bytes: int = 0
    keep_files: int = 0
    keep_bytes: int = 0
    keep_s: float = 0.0

    @property
    def on(self) -> bool:
        return self.split_s > 0 or self.split_bytes > 0


class DiskGuard:
    """Free space on the log's file system, looked at once per `every_s` of wall time or
    sooner, once `every_bytes` went to the writer (a fast virtual-clock run fills a disk faster
    than once a second). Between two looks the sink's control side counts what it hands over
    against the room the last look left (McapSink.disk_limit), so the guard acts on what was
    written, however far the loop runs ahead of the writer."""

    def __init__(self, warn_mb: float, stop_mb: float, every_s: float = 1.0,
                 every_bytes: int = 1 << 20) -> None:
        self.warn_b, self.stop_b = warn_mb * 1e6, stop_mb * 1e6
        self.every_s, self.every_bytes = every_s, every_bytes
        self._next = 0.0
        self._sent = 0
        self._warned = False
        self.free: int | None = None  # bytes free at the last look (None: never looked)

    def due(self, sent: int) -> bool:
        """After `sent` more bytes went to the writer: is it time to look again?"""
        self._sent += sent
        return time.monotonic() >= self._next or self._sent >= self.every_bytes

    def look(self, directory: Path) -> tuple[str, str] | None:
        """Look now: None, or (severity, message) once per crossing, a warning and then an
        error; `free` is what the file system has left (unchanged if it cannot be asked)."""
        self._next, self._sent = time.monotonic() + self.every_s, 0
        try:
            st = os.statvfs(directory)
        except OSError:
            return None
        self.free = free = st.f_bavail * st.f_frsize
        where = f"{free / 1e6:.0f} MB free on the log's file system ({directory})"
        if free < self.stop_b:
            return "error", self.low(where)
        if free < self.warn_b and not self._warned:
            self._warned = True
            return "warning", f"{where}, below log.warn_free_mb = {self.warn_b / 1e6:g}"
        if free >= self.warn_b:
            self._warned = False
        return None

    def low(self, where: str) -> str:
        """The stop's message."""
        self._next, self.every_bytes = float("inf"), 1 << 62  # said once; stopping
        return f"{where}, below log.stop_free_mb = {self.stop_b / 1e6:g}: stopping safely " \
               f"before the disk is full"


class McapSink(QueueSink):
    name = "mcap"

    def __init__(self, path: str | Path, n_tanks: int, virtual: bool, meta: dict[str, Any],
                 flush_s: float = 0.5, compression: str = "zstd",
                 chunk_size: int = 1 << 20, queue_bytes: int = 16 << 20,
                 stall_s: float = 2.0, split: Split = Split(),
                 disk: DiskGuard | None = None, way_out_s: float = 10.0) -> None:
        st = encoding.layout(fields(n_tanks)).struct
        super().__init__(n_tanks, virtual, queue_bytes=queue_bytes, stall_s=stall_s,
                         rec_bytes=st.size, way_out_s=way_out_s)
        self._pack, self._size = st.pack, st.size
        epoch_ns = time.time_ns()  # the run's start on the wall-clock timeline (log_time)
        self._meta = {**meta, "fields": list(self.fields), "start_epoch_ns": epoch_ns}
        opts: dict[str, Any] = {"virtual": virtual, "epoch_ns": epoch_ns}
        self.path = Path(path)
        if split.on:  # a directory of files: <dir>/<stem>-00000.mcap, ..., index.json
            d = split_dir(path)
            self.path = d / part_name(d.name, 0)
            opts.update(asdict(split), dir=str(d), stem=d.name, first=self.path.name)
        self.directory = self.path.parent
        self.split_on = split.on
        # where the log is, as the start line and the summary say: the file, or the directory
        self.location = f"{self.directory}/" if split.on else str(self.path)
        self._args = (compression, str(flush_s), str(chunk_size), json.dumps(opts))
        self._split, self._chunk = split, chunk_size
        try:
            self.path.parent.mkdir(parents=True, exist_ok=not split.on)
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except OSError as exc:
            where = self.path.parent if isinstance(exc, FileExistsError) and split.on \
                else self.path
            raise SinkError(f"log: cannot create {where}: {exc.strerror or exc}") from None
        self._proc: subprocess.Popen | None = None
        self._pipe = -1  # the write end of the writer's stdin
        self._first = b""
        self.disk = disk
        self.disk_low: str | None = None  # set when free space falls below the stop mark
        self.disk_limit = NO_LIMIT  # self.records past which the disk would go below it

    def start(self, report) -> None:
        """Spawn the writer with the config frame already in its pipe: from its first byte on,
        whenever either process dies, the writer has the config and can seal a readable log
        (a daemon killed while the writer was still starting left it a header and nothing)."""
        r, w = os.pipe()
        try:
            first = self._config_frame(w)
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "rigd.sinks.mcap_writer", str(self._fd), *self._args],
                stdin=r, stdout=subprocess.DEVNULL, pass_fds=(self._fd,),
                close_fds=True,  # not the daemon's stdout: it carries the --json summary
                # its own process group: a Ctrl-C or SIGTERM to the daemon's group must not
                # reach it while it is still importing, before it ignores them (it died there)
                process_group=0)
        except OSError as exc:  # the interpreter cannot be run (EACCES, ENOMEM, EAGAIN)
            os.close(w)
            self._discard()
            raise SinkError(f"log: cannot start the log writer ({sys.executable}): "
                            f"{exc.strerror or exc}") from None
        except BaseException:
            os.close(w)
            raise
        finally:
            os.close(r)
            os.close(self._fd)  # the writer holds its own copy
        self._pipe, self._first = w, first
        super().start(report)
        if self.disk is not None:  # before the first tick: the room the run starts with
            self._check_disk(0, 0)

    def _discard(self) -> None:
        """The empty file created for a writer that never started, and a split log's new
        directory with it: the same --log works again once the cause is fixed."""
        try:
            self.path.unlink()
            if self.split_on:
                self.directory.rmdir()
        except OSError:
            pass

    def _config_frame(self, fd: int) -> bytes:
        """Put the config frame in the empty pipe (made large enough for it, where the kernel
        allows); returns what did not fit, for the feeder to send."""
        data = frame(b"C", json.dumps(self._meta).encode())
        try:
            import fcntl

            if len(data) > 1 << 16:  # never below the default 64 KiB
                fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, min(len(data), 1 << 20))
        except OSError:  # a lower pipe-max-size: the default 64 KiB
            pass
        os.set_blocking(fd, False)
        try:
            n = os.write(fd, data)
        except BlockingIOError:
            n = 0
        finally:
            os.set_blocking(fd, True)
        return data[n:]

    def submit(self, record: tuple) -> None:
        """Pack here, a record at a time (~0.6 us): packing a whole batch on the feeder thread
        would hold the GIL for ~100 us at a stretch, which a tick waiting to run can feel."""
        buf = self._buf
        buf.append(self._pack(*record))
        if len(buf) >= self._batch or record[self._wall] >= self._due:
            self._push(record)
            if self.records > self.disk_limit:
                self._over_limit()

    def _fail(self, exc: BaseException) -> None:
        """A broken pipe means the writer died: say why it did (e.g. the disk is full)."""
        proc = self._proc
        if isinstance(exc, OSError) and proc is not None:
            try:
                rc = proc.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                rc = None
            if rc and rc > 0:
                exc = OSError(rc, f"the log writer stopped writing {self.path}: "
                                  f"{os.strerror(rc)}")
        super()._fail(exc)

    def consumer_progress(self) -> object:
        """The writer process's CPU time (utime + stime, /proc): it grows while the writer
        works, however slowly a loaded machine lets it, and not while it is stopped."""
        if self._proc is None:
            return None
        try:
            with open(f"/proc/{self._proc.pid}/stat", "rb") as f:
                fields = f.read().rsplit(b")", 1)[1].split()
            return int(fields[11]) + int(fields[12])
        except (OSError, IndexError, ValueError):
            return None

    # ---- worker thread -------------------------------------------------------------------
    def _send(self, data: bytes) -> None:
        """Write to the pipe's raw fd: no Python lock is held while a stopped writer keeps the
        pipe full, so an abandoned feeder never blocks the daemon's exit (the fd stays open
        until then: closed while a write waits, its number could be reused)."""
        fd, view = self._pipe, memoryview(data)
        while view:
            if self._abandoned:
                raise SinkError("abandoned")
            view = view[os.write(fd, view):]

    def write_samples(self, batch: list[bytes]) -> None:
        # header and records in one join: frame() would copy the joined batch once more
        self._send(b"".join([FRAME.pack(b"S", len(batch) * self._size), *batch]))
        if self.disk is not None:
            self._check_disk(len(batch) * self._size, self.sent + len(batch))

    def write_batch(self, samples: list[bytes], events: list[tuple[int, tuple]]) -> None:
        """Samples and events in their order, as frames down the pipe in one write."""
        if not events:
            return self.write_samples(samples)
        parts, i, size = [], 0, self._size
        for at, ev in events:
            if at > i:
                parts += [FRAME.pack(b"S", (at - i) * size), *samples[i:at]]
                i = at
            parts.append(self._event_frame(*ev))
        if i < len(samples):
            parts += [FRAME.pack(b"S", (len(samples) - i) * size), *samples[i:]]
        data = b"".join(parts)
        self._send(data)
        if self.disk is not None:
            self._check_disk(len(data), self.sent + len(samples))

    def retune(self, split: Split, disk: DiskGuard | None) -> None:
        """New split, retention and free-space settings while running (a reload); a log begun
        as one file stays one (the caller refuses turning splitting on)."""
        body = json.dumps(asdict(split)).encode()
        if not self.call(lambda: self._send(frame(b"O", body))):
            raise SinkError("log queue full: the new split and retention settings were not "
                            "taken (the run goes on with the old ones)")
        self.disk = disk
        if disk is None:
            self.disk_limit = NO_LIMIT

    def _check_disk(self, sent: int, handed: int) -> None:
        """The free-space guard, on the feeder thread (and once at the start): a warning below
        warn_mb, and below stop_mb `disk_low`, which the supervisor turns into a safe stop
        (exit 4) while the disk can still take the rest of the log. `handed`: samples given
        to the writer so far; each look sets the limit the control side counts against."""
        disk = self.disk
        if not disk.due(sent):
            return
        verdict = disk.look(self.directory)
        if disk.free is not None and self.disk_low is None:
            self.disk_limit = self._room_limit(disk.free, handed)
        if verdict is not None:
            self._disk_low(*verdict)

    def _room_limit(self, free: int, handed: int) -> int:
        """The sample count (self.records) the run may reach with stop_mb still free: what the
        writer has not yet put on disk counts as written, at its uncompressed size plus what
        MCAP and split parts add (pessimistic: compression only adds room)."""
        sp, size = self._split, self._size
        per = size + MSG_B
        room = free - self.disk.stop_b - END_B
        if sp.split_bytes:
            per *= 1 + PART_B / sp.split_bytes
        if sp.on:
            room -= 2 * PART_B  # the part open now may roll at once
        if sp.split_s and self.last_t > 0 and self.records:  # parts per sample, by rig time
            per += PART_B * self.last_t / (self.records * sp.split_s)
        unwritten = min(handed, (chunk_bytes(self._chunk, sp.split_bytes) + READ_B) // size)
        return handed - unwritten + int(room / per)

    def _over_limit(self) -> None:
        """The control side handed over more than the last look left room for: disk_low now,
        not when the writer, behind the loop, gets there (the disk would be full by then)."""
        d = self.disk
        free = d.free or 0
        self._disk_low("error", d.low(f"{free / 1e6:.1f} MB free on the log's file system "
                                      f"({self.directory}) at its last look, with "
                                      f"{self.records - self.sent} samples queued for it since"))

    def _disk_low(self, severity: str, message: str) -> None:
        if severity == "error":
            if self.disk_low is not None:
                return
            self.disk_low, self.disk_limit = message, NO_LIMIT
        self.say(severity, "disk_low", message)

    def write_event(self, t: float, severity: str, code: str, message: str) -> None:
        self._send(self._event_frame(t, severity, code, message))

    @staticmethod
    def _event_frame(t: float, severity: str, code: str, message: str) -> bytes:
        body = EV_HEAD.pack(encoding.log_time_ns(t), time.time_ns())
        return frame(b"E", body + encoding.encode_event(t, severity, code, message))

    def open_worker(self) -> None:
        if self._first:  # the config frame's rest, where the pipe could not hold it whole
            self._send(self._first)

    def close_worker(self) -> None:
        """The end frame, then the writer seals the file; waited for until close()'s deadline
        (at least 1 s): a writer still sealing after that finishes on its own, and says so."""
        proc = self._proc
        try:
            end = {"closed": "true", "samples": self.records, "dropped": self.dropped,
                   "dropped_events": self.dropped_events}
            self._send(frame(b"Z", json.dumps(end).encode()))
            os.close(self._pipe)
        finally:
            try:
                rc = proc.wait(timeout=max(1.0, self._deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.say("warning", "mcap_sealing", f"the log writer is still sealing "
                         f"{self.path}; it finishes on its own (pid {proc.pid})")
                return
        if rc != 0:
            raise SinkError(f"log writer process exited with code {rc}; {self.path} may be "
                            f"incomplete (`rigd recover` repairs it)")
