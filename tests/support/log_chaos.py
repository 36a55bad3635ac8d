"""Corrupt real rigd logs the ways a disk, a copy or a crash can, run `rigd replay`, `rigd
recover` and `rigd identify` on each, and count tracebacks, hangs and silently wrong results.
tests/logs/test_log_corrupt.py runs it and asserts zeros; run it to print the figures:

    .venv/bin/python -m tests.support.log_chaos [--cases 1200] [--procs 12] [--seed 1] [--case N]

The logs are real: three 5 s runs of `rigd` (BASES: zstd, lz4 and uncompressed chunks; one and
two tanks; the wall and the virtual clock; a clean end, a trip, a sensor fault logging NaN
levels). A case picks a log and a corruption (KINDS) with its own seeded generator, so case N
of a seed is the same corruption of them (`--case N` reruns one; the runs are real, so each
run of this tool has new logs: `--keep DIR` keeps the failing files and their logs, and
`--logs DIR` takes the logs from such a DIR again).

Every case runs the three commands in this process through rigd.cli.main (what the `rigd`
script calls), each with a wall-time bound; `--procs` cases also run as real `rigd` processes.
Judged against the clean log (read by the mcap library's own indexed reader):
- traceback: an exception escapes a command, or a process prints one or exits with a code
  other than 0 and 2;
- hang: a command still running after HANG_S;
- unclear error: exit 2 without naming the file;
- silently wrong: exit 0 with a result that differs from the clean log's (the replay summary,
  the identify figures, the replay summary of the recovered copy) while the output does not say
  what was lost (`log_losses` in the JSON, each line on stderr; for recover, stderr and the
  copy's own replay); a sample or event read that is not the clean log's (a wrong value let
  through) unless the log says its chunk was unverified; a recovered copy the mcap indexed
  reader cannot read or whose replay differs from the damaged input's.
Not covered, by nature: a value changed together with its chunk's CRC is a different log, not a
damaged one (a NaN level is also a real sensor fault); forged values are tried only in fields
the MCAP header repeats (seq, t, wall_ns), which the reader cross-checks.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import random
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from collections import Counter
from dataclasses import dataclass, field, fields
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

HANG_S = 60.0  # per command: generous, the machine may be loaded
BASES = {  # name: `rigd` arguments of a real 5 s run (exit code 0 or 4: a trip is a real end)
    "zstd-2tank-wall": ["--set", "loop.clock=wall", "--set", "log.flush_s=0.1"],
    "lz4-1tank-1khz-trip": [
        "--set", "loop.rate_hz=1000", "--set", "rig.tanks=1", "--set", "log.compression=lz4",
        "--set", "log.flush_s=0.001", "--set", "open_loop.until_s=1",
        "--set", 'driver.faults=[{target="sensor1", kind="garbage", at_s=1.5}]'],
    "none-2tank-wall-nan": [
        "--set", "loop.clock=wall", "--set", "log.flush_s=0.1", "--set", "log.compression=none",
        "--set", "open_loop.until_s=1", "--set", "safety.policy=hold",
        "--set", 'driver.faults=[{target="sensor1", kind="off", at_s=2, for_s=1}]'],
}
_REC = struct.Struct("<BQ")
_CHUNK = struct.Struct("<QQQII")
OP_CHUNK, OP_MESSAGE_INDEX, OP_MESSAGE, OP_DATA_END = 0x06, 0x07, 0x05, 0x0F
VALUES = (float("nan"), float("inf"), float("-inf"), 1.66e308, -1.66e308, 0.0, -1.0, 1e9)


# ---- the clean logs --------------------------------------------------------------------------
def make_bases(directory: Path) -> dict[str, Path]:
    """Run the BASES daemons at once (real `rigd` processes on the simulated rig)."""
    procs = {}
    for name, args in BASES.items():
        path = directory / f"{name}.mcap"
        procs[name] = (path, subprocess.Popen(
            [sys.executable, "-m", "rigd", "--duration", "5", "--log", str(path), "--json",
             *args], cwd=directory, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE))
    for name, (path, p) in procs.items():
        _, err = p.communicate(timeout=300)
        if p.returncode not in (0, 4) or not path.exists():
            raise RuntimeError(f"base log {name}: rigd exited {p.returncode}: {err.decode()}")
    return {name: path for name, (path, _) in procs.items()}


def shared_bases(directory: Path) -> dict[str, Path]:
    """make_bases once for every process that asks with this directory (pytest-xdist's
    workers: one set of clean logs a session, made by the first to ask, under an flock; the
    logs are only ever read)."""
    import fcntl

    directory.mkdir(parents=True, exist_ok=True)
    logs, done = directory / "log-chaos-bases", directory / "log-chaos-bases.done"
    with open(directory / "log-chaos-bases.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            shutil.rmtree(logs, ignore_errors=True)  # what a failed first attempt left
            logs.mkdir()
            make_bases(logs)
            done.touch()
    return {name: logs / f"{name}.mcap" for name in BASES}


@dataclass
class Clean:
    """A clean log: its bytes, record map and what each command makes of it."""

    path: Path
    data: bytes
    records: list[tuple[int, int, int]]  # top level: opcode, start, end
    chunks: list[tuple[int, int]]  # (index of the chunk in records, of its last index record)
    comp: str
    sample_ch: int
    stride: int  # of a whole sample record inside a chunk
    fields: dict[str, int]  # sample field: offset in the whole record
    rows: dict[int, bytes]  # seq: payload, from the mcap library's indexed reader
    events: Counter
    replay: dict
    identify: dict | None
    sample_chunks: list[int] = field(default_factory=list)  # chunks holding samples (by k)


def clean(path: Path) -> Clean:
    from mcap.reader import make_reader

    from rigd.sinks import encoding

    data = path.read_bytes()
    records, pos = [], 8
    while pos < len(data) - 8:
        op, ln = _REC.unpack_from(data, pos)
        records.append((op, pos, pos + 9 + ln))
        pos += 9 + ln
        if op == 0x02:
            break
    chunks = []
    for i, (op, _, _) in enumerate(records):
        if op == OP_CHUNK:
            j = i
            while j + 1 < len(records) and records[j + 1][0] == OP_MESSAGE_INDEX:
                j += 1
            chunks.append((i, j))
    rows, events = {}, Counter()
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            if channel.topic == "/rig/sample":
                sample_ch, lay = channel.id, encoding.parse_schema(schema.data.decode())
                o_seq = 4 + lay.offsets[lay.names.index("seq")]
                rows[struct.unpack_from("<Q", msg.data, o_seq)[0]] = msg.data[4:]
            elif channel.topic == "/rig/event":
                events[encoding.decode_event(msg.data)] += 1
    comp = summary.chunk_indexes[0].compression
    offs = {n: 9 + 22 + 4 + o for n, o in zip(lay.names, lay.offsets)}
    c = Clean(path, data, records, chunks, comp, sample_ch, 9 + 22 + 4 + lay.size, offs, rows,
              events, {}, None)
    c.sample_chunks = [k for k, (i, _) in enumerate(chunks)
                       if _sample_offsets(c, _chunk(data, *records[i][1:])[2])]
    code, out, err = run_cli(["replay", str(path), "--json"])
    assert code == 0 and not json.loads(out)["log_losses"], err
    c.replay = json.loads(out)
    code, out, err = run_cli(["identify", str(path), "--json"])
    c.identify = json.loads(out) if code == 0 else None
    return c


# ---- corruptions -----------------------------------------------------------------------------
def _chunk(data: bytes, start: int, end: int) -> tuple[tuple, bytes, bytes]:
    """(header fields, compression, decompressed records) of the chunk record at start."""
    t0, t1, usize, crc, clen = _CHUNK.unpack_from(data, start + 9)
    comp = data[start + 9 + 32:start + 9 + 32 + clen]
    body = data[start + 9 + 32 + clen + 8:end]
    if comp == b"zstd":
        import zstandard

        recs = zstandard.decompress(body, max_output_size=usize)
    elif comp == b"lz4":
        import lz4.frame

        recs = lz4.frame.decompress(body)
    else:
        recs = body
    return (t0, t1, usize, crc), comp, recs


def _chunk_record(head: tuple, comp: bytes, recs: bytes, crc: int) -> bytes:
    """A chunk record holding recs, with the given CRC (the true one, a stale one, or 0)."""
    if comp == b"zstd":
        import zstandard

        body = zstandard.compress(recs)
    elif comp == b"lz4":
        import lz4.frame

        body = lz4.frame.compress(recs)
    else:
        body = recs
    payload = (_CHUNK.pack(head[0], head[1], len(recs), crc, len(comp)) + comp
               + struct.pack("<Q", len(body)) + body)
    return _REC.pack(OP_CHUNK, len(payload)) + payload


def _sample_offsets(c: Clean, recs: bytes) -> list[int]:
    """Offsets of the sample records inside decompressed chunk records."""
    out, off = [], 0
    while off + 9 <= len(recs):
        op, ln = _REC.unpack_from(recs, off)
        if op == OP_MESSAGE and struct.unpack_from("<H", recs, off + 9)[0] == c.sample_ch:
            out.append(off)
        off += 9 + ln
    return out


def _sample_chunks(c: Clean) -> list[int]:
    """The chunks (by k) that hold samples: found once, in clean(), not per case."""
    return c.sample_chunks


def _rewrite_chunk(c: Clean, rng: random.Random, edit, crc_mode: str) -> tuple[bytes, str]:
    """Edit one sample chunk's records; store it with its old CRC ("stale": damage that
    decodes), none ("zero") or a fresh one ("fresh": a writer that wrote it so)."""
    k = rng.choice(_sample_chunks(c))
    _, s, e = c.records[c.chunks[k][0]]
    head, comp, recs = _chunk(c.data, s, e)
    new, what = edit(bytearray(recs), _sample_offsets(c, recs))
    crc = {"stale": head[3], "zero": 0, "fresh": zlib.crc32(new)}[crc_mode]
    return c.data[:s] + _chunk_record(head, comp, bytes(new), crc) + c.data[e:], \
        f"chunk {k}: {what}, CRC {crc_mode}"


def k_flip(c, rng):
    """1-16 bytes anywhere set to random values."""
    b = bytearray(c.data)
    n = rng.randint(1, 16)
    for _ in range(n):
        b[rng.randrange(len(b))] = rng.randrange(256)
    return bytes(b), f"{n} random bytes"


def k_bitflip(c, rng):
    """One bit flipped, anywhere."""
    b = bytearray(c.data)
    i = rng.randrange(len(b))
    b[i] ^= 1 << rng.randrange(8)
    return bytes(b), f"bit at byte {i}"


def k_flip_record(c, rng):
    """Bytes flipped inside one record of a chosen kind (chunk header or data, index, metadata,
    summary, footer)."""
    op, s, e = rng.choice(c.records)
    b = bytearray(c.data)
    lo, hi = (s, min(e, s + 60)) if op == OP_CHUNK and rng.random() < 0.5 else (s, e)
    for _ in range(rng.randint(1, 4)):
        b[rng.randrange(lo, hi)] ^= rng.randrange(1, 256)
    return bytes(b), f"in record op {op:#x} at {s}"


def k_truncate(c, rng):
    """Cut at a record boundary, inside a record header, a chunk header, a chunk's data, or
    anywhere (down to 0 bytes)."""
    op, s, e = rng.choice(c.records)
    where = rng.choice(("boundary", "record header", "chunk header", "inside", "anywhere"))
    at = {"boundary": s, "record header": s + rng.randint(1, 8),
          "chunk header": s + rng.randint(9, 9 + 44), "inside": rng.randrange(s, e),
          "anywhere": rng.randrange(len(c.data))}[where]
    return c.data[:min(at, len(c.data) - 1)], f"cut at {at} ({where})"


def k_zero(c, rng):
    """A zeroed range: a few bytes, a sector, a page run, or a whole record."""
    if rng.random() < 0.3:
        _, s, e = rng.choice(c.records)
    else:
        s = rng.randrange(len(c.data))
        e = s + rng.choice((rng.randint(1, 8), 512, 4096, rng.randint(9, 65536)))
    e = min(e, len(c.data))
    return c.data[:s] + bytes(e - s) + c.data[e:], f"zeros {s}-{e}"


def k_garbage(c, rng):
    """Random bytes inserted at a record boundary or anywhere."""
    at = rng.choice((rng.choice(c.records)[1], rng.randrange(len(c.data))))
    junk = rng.randbytes(rng.choice((1, 9, rng.randint(2, 4096))))
    return c.data[:at] + junk + c.data[at:], f"{len(junk)} bytes inserted at {at}"


def _group(c: Clean, k: int) -> tuple[int, int]:
    i, j = c.chunks[k]
    return c.records[i][1], c.records[j][2]


def k_dup_chunk(c, rng):
    """A chunk (with its message indexes) written twice: right after itself or later."""
    k = rng.randrange(len(c.chunks))
    s, e = _group(c, k)
    at = rng.choice((e, _group(c, rng.randrange(k, len(c.chunks)))[1]))
    return c.data[:at] + c.data[s:e] + c.data[at:], f"chunk {k} again at {at}"


def k_reorder(c, rng):
    """Two chunks (with their indexes) swapped."""
    if len(c.chunks) < 2:
        return k_dup_chunk(c, rng)
    a, b = sorted(rng.sample(range(len(c.chunks)), 2))
    (s1, e1), (s2, e2) = _group(c, a), _group(c, b)
    d = c.data
    return d[:s1] + d[s2:e2] + d[e1:s2] + d[s1:e1] + d[e2:], f"chunks {a} and {b} swapped"


def k_drop_chunk(c, rng):
    """A chunk (with its indexes) missing: every CRC still holds."""
    k = rng.randrange(len(c.chunks))
    s, e = _group(c, k)
    return c.data[:s] + c.data[e:], f"chunk {k} removed"


def k_length(c, rng):
    """A sample record one to 16 bytes longer or shorter (its length field says so), with the
    chunk's CRC stale or fresh."""
    delta = rng.choice((-1, 1)) * rng.randint(1, 16)

    def edit(recs, offs):
        off = rng.choice(offs)
        ln = _REC.unpack_from(recs, off)[1]
        at = off + 9 + ln - 8
        if delta > 0:
            recs[at:at] = rng.randbytes(delta)
        else:
            del recs[at:at - delta]
        _REC.pack_into(recs, off, OP_MESSAGE, ln + delta)
        return recs, f"sample record at {off} {delta:+d} bytes"
    return _rewrite_chunk(c, rng, edit, rng.choice(("stale", "fresh")))


def k_value(c, rng):
    """Fields of 1-8 samples replaced by NaN, inf, huge, 0, -1 or 1e9: with the chunk's CRC
    stale (damage), zeroed (no CRC) or, for seq/t/wall_ns only, fresh (forged)."""
    mode = rng.choice(("stale", "zero", "fresh"))
    names = ["seq", "t", "wall_ns"] if mode == "fresh" else list(c.fields)
    name, v = rng.choice(names), rng.choice(VALUES)

    def edit(recs, offs):
        for off in rng.sample(offs, min(len(offs), rng.randint(1, 8))):
            at = off + c.fields[name]
            if name in ("seq", "k", "wall_ns"):
                recs[at:at + 8] = (int(v) if abs(v) < 2**62 else 2**63 - 1).to_bytes(
                    8, "little", signed=True)
            elif name in ("saturated", "held", "closed_loop"):
                recs[at] = rng.randrange(256)
            else:
                recs[at:at + 8] = struct.pack("<d", v)
        return recs, f"{name} = {v!r}"
    return _rewrite_chunk(c, rng, edit, mode)


KINDS = {f.__name__[2:]: f for f in (k_flip, k_bitflip, k_flip_record, k_truncate, k_zero,
                                      k_garbage, k_dup_chunk, k_reorder, k_drop_chunk,
                                      k_length, k_value)}


# ---- running and judging ---------------------------------------------------------------------
class Hang(BaseException):
    """A command ran past HANG_S (raised by the alarm; not an Exception, so nothing eats it)."""


def _alarm(signum, frame):
    raise Hang()


_PARSER = []


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """What rigd.cli.main does (parse, then the command's main) in this process, with the
    parser built once (it costs more than replaying a 5 s log), stdout and stderr captured,
    bounded by HANG_S."""
    from rigd import cli

    if not _PARSER:
        _PARSER.append(cli.parser())
    out, err = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, HANG_S)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            args = _PARSER[0].parse_args(argv)
            code = args.func(args)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    return code, out.getvalue(), err.getvalue()


def run_proc(argv: list[str]) -> tuple[int, str, str]:
    """The same as a real `rigd` process (python -m rigd), killed after HANG_S."""
    try:
        p = subprocess.run([sys.executable, "-m", "rigd", *argv], capture_output=True,
                           text=True, timeout=HANG_S, cwd=ROOT)
    except subprocess.TimeoutExpired:
        raise Hang() from None
    if "Traceback" in p.stderr:
        raise RuntimeError(p.stderr)
    return p.returncode, p.stdout, p.stderr


def same(a: dict, b: dict, *keys: str) -> bool:
    """Equal but for keys (by default what replay says about the log itself and its path)."""
    keys = keys or ("log_losses", "log_skipped", "log")  # "log": where it is
    return {k: v for k, v in a.items() if k not in keys} == {
        k: v for k, v in b.items() if k not in keys}


@dataclass
class Tally:
    cases: int = 0
    commands: int = 0
    processes: int = 0
    tracebacks: int = 0
    hangs: int = 0
    unclear: int = 0
    silently_wrong: int = 0
    outcomes: Counter = field(default_factory=Counter)  # same / reported / refused
    kinds: Counter = field(default_factory=Counter)
    failures: list[str] = field(default_factory=list)
    wall_s: float = 0.0

    def bad(self) -> int:
        return self.tracebacks + self.hangs + self.unclear + self.silently_wrong

    def fail(self, what: str, case: str, detail: str) -> None:
        setattr(self, what, getattr(self, what) + 1)
        self.failures.append(f"{what}: {case}: {detail[-1500:]}")

    def to_dict(self) -> dict:
        """Plain types, as an xdist worker hands them to the controller."""
        return {f.name: dict(v) if isinstance(v, Counter) else v
                for f in fields(self) for v in [getattr(self, f.name)]}

    def add(self, other: dict) -> None:
        """Sum another tally's to_dict() into this one (the blocks of one fuzz)."""
        for name, v in other.items():
            mine = getattr(self, name)
            if isinstance(mine, Counter):
                mine.update(v)
            else:
                setattr(self, name, mine + v)


TOTAL = Tally()  # the blocks this process ran, summed (tests/conftest.py prints them)


def _said(err: str, path: str, losses: list[str]) -> bool:
    return bool(losses) and all(f"{path}: {x}" in err for x in losses)


def judge_reader(c: Clean, path: Path) -> str | None:
    """A wrong sample or event the reader let through (unless it says it is unverified)."""
    import numpy as np

    from rigd.logs.read import LogError

    from rigd.logs.parts import read_log

    try:
        log = read_log(path)
    except LogError:
        return None
    if getattr(log, "damage", None) is None or log.damage.unverified:  # (older rigd: no damage)
        return None
    s = log.samples
    raw = s.tobytes()
    size = s.dtype.itemsize
    for i, q in enumerate(s["seq"].tolist()):
        if c.rows.get(q) != raw[i * size:(i + 1) * size]:
            return f"sample seq {q} is not the clean log's"
    extra = Counter(log.events) - c.events
    if extra:
        return f"events not in the clean log: {list(extra)[:3]}"
    return None if np.all(np.diff(s["seq"].astype(np.int64)) > 0) else "seq not rising"


def judge(c: Clean, path: Path, run, name: str, t: Tally, tmp: Path) -> None:
    """Run the three commands on path with run (run_cli or run_proc) and tally them."""
    from mcap.reader import make_reader

    p = str(path)

    def call(argv, go=run):
        t.commands += go is run
        try:
            return go(argv)
        except Hang:
            t.fail("hangs", name, " ".join(argv))
        except Exception as exc:  # noqa: BLE001 - an escaped exception is what is counted
            import traceback

            t.fail("tracebacks", name, "".join(traceback.format_exception(exc)))
        return None

    def usable(r, what):
        if r is None:
            return False
        code, out, err = r
        if code == 2:
            if p not in err:
                t.fail("unclear", name, f"{what}: exit 2 without the file's name: {err}")
            t.outcomes[f"{what} refused"] += 1
            return False
        if code != 0:
            t.fail("tracebacks", name, f"{what}: exit {code}: {err}")
            return False
        return True

    r = call(["replay", p, "--json"])
    summary = None
    if usable(r, "replay"):
        summary = json.loads(r[1])
        if same(summary, c.replay):
            t.outcomes["replay same as clean"] += 1
        elif _said(r[2], p, summary["log_losses"]):
            t.outcomes["replay differs, says what was lost"] += 1
        else:
            t.fail("silently_wrong", name, f"replay: {r[2]}")
    if run is run_cli:
        why = call(["read_log", p], lambda _: judge_reader(c, path))
        if why:
            t.fail("silently_wrong", name, why)

    out = tmp / f"recovered-{t.commands}.mcap"
    r = call(["recover", p, "-o", str(out)])
    if usable(r, "recover"):
        try:
            with open(out, "rb") as f:
                n = sum(1 for _, ch, _ in make_reader(f).iter_messages(log_time_order=False)
                        if ch.topic == "/rig/sample")
            rr = run_cli(["replay", str(out), "--json"])
            rec = json.loads(rr[1])
        except Exception as exc:  # noqa: BLE001
            t.fail("silently_wrong", name, f"recover wrote an unreadable copy: {exc!r}")
        else:
            if summary is None or n != rec["ticks"] or not same(rec, summary):
                t.fail("silently_wrong", name, "the recovered copy replays differently")
            elif same(rec, c.replay):
                t.outcomes["recover same as clean"] += 1
            elif _said(r[2], p, summary["log_losses"]) and rec["log_losses"]:
                t.outcomes["recover differs, says what was lost"] += 1
            else:
                t.fail("silently_wrong", name, f"recover: {r[2]}")
        out.unlink(missing_ok=True)

    r = call(["identify", p, "--json"])
    if usable(r, "identify"):
        ident = json.loads(r[1])
        if c.identify is not None and same(ident, c.identify, "log", "log_losses"):
            t.outcomes["identify same as clean"] += 1
        elif _said(r[2], p, ident["log_losses"]):
            t.outcomes["identify differs, says what was lost"] += 1
        else:
            t.fail("silently_wrong", name, f"identify: {r[2]}")


def cases(n: int, seed: int, kinds: list[str]) -> list[tuple[int, str, str]]:
    """(case number, base log, kind): every kind and base in turn, so all are covered."""
    names = list(BASES)
    return [(i, names[i % len(names)], kinds[(i // len(names)) % len(kinds)])
            for i in range(n)]


def run(n_cases: int = 1200, n_procs: int = 12, seed: int = 1, only: list[str] | None = None,
        keep: Path | None = None, bases: dict[str, Path] | None = None,
        case: int | None = None, cleans: dict[str, Clean] | None = None,
        block: tuple[int, int] = (0, 1)) -> Tally:
    """The fuzz: n_cases corrupt logs in process, the first n_procs of them also through real
    rigd processes. block (b, n): only the cases i with i % n == b, so n runs of it (one per
    test, spread over pytest-xdist's workers) make the same n_cases cases; each case is its
    own seeded generator, so it is the same corruption in any block."""
    kinds = only or list(KINDS)
    t = Tally()
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="rigd-chaos-") as d:
        tmp = Path(d)
        bases = bases or make_bases(tmp)
        cleans = cleans or {name: clean(p) for name, p in bases.items()}
        todo = cases(n_cases if case is None else case + 1, seed, kinds)
        if case is not None:
            todo = todo[case:]
        todo = [x for x in todo if x[0] % block[1] == block[0]]
        for i, base, kind in todo:
            rng = random.Random(f"{seed}-{i}")
            data, what = KINDS[kind](cleans[base], rng)
            name = f"case {i} ({base}, {kind}: {what})"
            path = tmp / f"case{i}-{kind}.mcap"
            path.write_bytes(data)
            t.cases += 1
            t.kinds[kind] += 1
            bad = t.bad()
            judge(cleans[base], path, run_cli, name, t, tmp)
            if i < n_procs or case is not None:
                before = t.commands
                judge(cleans[base], path, run_proc, name + " [process]", t, tmp)
                t.processes += t.commands - before
            if keep is not None and t.bad() > bad:
                keep.mkdir(parents=True, exist_ok=True)
                path.rename(keep / path.name)
                for p in bases.values():
                    if not (keep / p.name).exists():
                        (keep / p.name).write_bytes(p.read_bytes())
            path.unlink(missing_ok=True)
    t.wall_s = time.monotonic() - t0
    return t


def report(t: Tally, wall_s: float) -> str:
    kinds = ", ".join(f"{k} {t.kinds[k]}" for k in KINDS if k in t.kinds)
    rows = [("corrupt logs (cases)", f"{t.cases:,} from {len(BASES)} real logs, {len(t.kinds)} "
             f"kinds of corruption ({kinds})"),
            ("commands run", f"{t.commands:,} (replay, recover, identify; {t.processes} of "
             f"them as rigd processes)"),
            ("tracebacks", f"{t.tracebacks}"), ("hangs", f"{t.hangs} (bound {HANG_S:g} s)"),
            ("silently wrong", f"{t.silently_wrong}"), ("unclear errors", f"{t.unclear}")]
    rows += [(k, f"{v:,}") for k, v in sorted(t.outcomes.items())]
    rows.append(("wall time", f"{wall_s:.0f} s"))
    lines = ["| figure | value |", "|---|---|", *(f"| {a} | {b} |" for a, b in rows)]
    return "\n".join(lines + [f"\n{x}" for x in t.failures[:20]])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=1200)
    ap.add_argument("--procs", type=int, default=12, help="cases also run as rigd processes")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--only", nargs="+", choices=list(KINDS), help="these kinds only")
    ap.add_argument("--case", type=int, help="run case N alone (in process and as processes)")
    ap.add_argument("--keep", type=Path, help="keep the files of failing cases here")
    ap.add_argument("--logs", type=Path, help="the clean logs from a --keep DIR, not new runs")
    a = ap.parse_args(argv)
    t0 = time.monotonic()
    bases = a.logs and {name: a.logs / f"{name}.mcap" for name in BASES}
    t = run(a.cases, a.procs, a.seed, a.only, a.keep, bases, a.case)
    print(report(t, time.monotonic() - t0))
    return 1 if t.bad() else 0


if __name__ == "__main__":
    sys.exit(main())
