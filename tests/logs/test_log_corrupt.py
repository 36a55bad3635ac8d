"""Damaged logs (issue 10): chunk CRCs checked, every record checked for plausibility, what
fails skipped, counted and said; replay, recover and identify never raise, hang or return a
silently wrong result. The logs are real `rigd` runs (tests/support/log_chaos.py BASES); the fuzz is
tests/support/log_chaos.py, here 1,000 cases, and each defect it was built against has a test."""

import json
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from rigd import cli
from rigd.logs.parts import read_log

ROOT = Path(__file__).resolve().parents[2]
from support import log_chaos as chaos

ZSTD, LZ4, NONE = "zstd-2tank-wall", "lz4-1tank-1khz-trip", "none-2tank-wall-nan"


@pytest.fixture(scope="module")
def bases(tmp_path_factory, request):
    """The clean logs, made once a session: under pytest-xdist in the directory every worker
    of this session shares (the parent of its own), so the fuzz's blocks judge the same logs."""
    root = tmp_path_factory.getbasetemp()
    return chaos.shared_bases(root.parent if hasattr(request.config, "workerinput") else root)


@pytest.fixture(scope="module")
def cleans(bases):
    return {name: chaos.clean(p) for name, p in bases.items()}


def replay(path):
    code, out, err = chaos.run_cli(["replay", str(path), "--json"])
    assert "Traceback" not in err
    return code, (json.loads(out) if code == 0 else None), err


def write(tmp_path, data, name="bad.mcap"):
    p = tmp_path / name
    p.write_bytes(data)
    return p


def said(summary, err, path, words):
    """The loss is in the JSON and on stderr, in these words."""
    lines = [x for x in summary["log_losses"] if words in x]
    return bool(lines) and all(f"{path}: {x}" in err for x in lines)


BLOCKS = 4  # the fuzz as four tests: case i in block i % 4 (see FuzzBlock)


class FuzzBlock:
    """One of BLOCKS tests that together are the fuzz's 1,000 cases (each case its own seeded
    generator, so the same corruption in any block) and its 36 rigd processes (the first 12
    cases, three to a block): tools/test.sh's loadscope gives each class to a worker of its
    own, so the blocks run side by side. Each prints its figures, and the run prints their sum
    (tests/conftest.py) for docs/safety.md."""

    block = 0

    def test_corruption_fuzz_1000_cases(self, bases, cleans, capsys, tmp_path):
        """0 tracebacks, 0 hangs, 0 silently wrong results over this block's corrupt logs; the
        files of failing cases are kept, beside the real logs they came from."""
        t = chaos.run(1000, 12, seed=1, bases=bases, cleans=cleans, keep=tmp_path,
                      block=(self.block, BLOCKS))
        chaos.TOTAL.add(t.to_dict())
        with capsys.disabled():
            print(f"\nlog corruption fuzz, block {self.block} of {BLOCKS}:\n"
                  + chaos.report(t, t.wall_s))
        assert t.cases == 1000 // BLOCKS and set(t.kinds) == set(chaos.KINDS)
        assert t.processes == 36 // BLOCKS
        assert (t.tracebacks, t.hangs, t.silently_wrong, t.unclear) == (0, 0, 0, 0), (
            f"files in {tmp_path}, logs in {next(iter(bases.values())).parent}", t.failures[:5])
        for outcome in ("replay same as clean", "replay differs, says what was lost",
                        "replay refused", "recover differs, says what was lost"):
            assert t.outcomes[outcome] > 0, outcome  # the fuzz reaches every kind of outcome


class TestFuzzBlock0(FuzzBlock):
    block = 0


class TestFuzzBlock1(FuzzBlock):
    block = 1


class TestFuzzBlock2(FuzzBlock):
    block = 2


class TestFuzzBlock3(FuzzBlock):
    block = 3


def _set(c, name, value):
    """A chunk edit: one sample's field set to value."""
    def edit(recs, offs):
        at = offs[len(offs) // 2] + c.fields[name]
        recs[at:at + 8] = struct.pack("<d", value)
        return recs, f"{name} = {value}"
    return edit


@pytest.mark.parametrize("base", [ZSTD, LZ4, NONE])
def test_a_changed_value_fails_its_chunks_crc(base, cleans, tmp_path):
    """The issue's `max|u1| = 1.66e308` with exit 0: one u1 changed inside a chunk (the
    compressed stream still decodes) is now a CRC mismatch: the chunk is skipped and said."""
    c = cleans[base]
    data, _ = chaos._rewrite_chunk(c, chaos.random.Random(3), _set(c, "u1", 1.66e308), "stale")
    p = write(tmp_path, data)
    code, s, err = replay(p)
    assert code == 0
    assert s["tanks"][0]["u_max"] == c.replay["tanks"][0]["u_max"] <= 12.0
    assert s["log_skipped"]["chunks"] == 1 and s["ticks"] < c.replay["ticks"]
    assert said(s, err, p, "damaged chunk(s) skipped (CRC mismatch")


def test_a_sample_record_of_the_wrong_length_is_skipped(cleans, tmp_path):
    """A record 8 bytes too long in a chunk whose CRC matches (a writer that wrote it so):
    np.frombuffer raised 'buffer size must be a multiple of element size'; now that one sample
    is skipped and counted, and the rest of its chunk is read."""
    c = cleans[ZSTD]

    def edit(recs, offs):
        off = offs[3]
        ln = chaos._REC.unpack_from(recs, off)[1]
        recs[off + 9 + ln:off + 9 + ln] = bytes(8)
        chaos._REC.pack_into(recs, off, chaos.OP_MESSAGE, ln + 8)
        return recs, "+8"
    data, _ = chaos._rewrite_chunk(c, chaos.random.Random(1), edit, "fresh")
    p = write(tmp_path, data)
    code, s, err = replay(p)
    assert code == 0 and s["ticks"] == c.replay["ticks"] - 1
    assert s["log_skipped"]["samples"] == 1 and said(s, err, p, "implausible sample(s)")


@pytest.mark.parametrize("kind, words", [("dup", "duplicated or out-of-order chunk"),
                                         ("swap", "duplicated or out-of-order chunk")])
def test_duplicated_or_reordered_chunks(kind, words, cleans, tmp_path):
    """A chunk written twice is read once (the summary is the clean one); two chunks swapped
    lose the older one, and say so (they counted twice, or made seq run backwards)."""
    c = cleans[ZSTD]
    k = chaos._sample_chunks(c)[5]
    s1, e1 = chaos._group(c, k)
    if kind == "dup":
        data = c.data[:e1] + c.data[s1:e1] + c.data[e1:]
    else:
        s2, e2 = chaos._group(c, k + 1)
        data = c.data[:s1] + c.data[s2:e2] + c.data[e1:s2] + c.data[s1:e1] + c.data[e2:]
    p = write(tmp_path, data)
    code, s, err = replay(p)
    assert code == 0 and s["log_skipped"]["stale_chunks"] == 1 and said(s, err, p, words)
    log = read_log(p)
    assert list(log.samples["seq"]) == sorted(set(log.samples["seq"]))  # rising, no repeat
    if kind == "dup":
        assert chaos.same(s, c.replay)
    else:
        assert 0 < c.replay["ticks"] - s["ticks"] < 30  # one chunk of 0.1 s lost, no more


def test_a_damaged_record_length_loses_one_chunk_not_the_rest(cleans, tmp_path):
    """A flipped length field made everything after it unreadable; the reader now finds the
    next chunk and goes on."""
    c = cleans[ZSTD]
    mid = chaos._sample_chunks(c)  # a chunk in the middle: neither the start's events nor the
    i, _ = c.chunks[mid[len(mid) // 2]]  # ending's, however the writer chunked the run
    _, start, _ = c.records[i]
    b = bytearray(c.data)
    b[start + 2] ^= 0x40  # the record length, +16 KiB
    p = write(tmp_path, bytes(b))
    code, s, err = replay(p)
    assert code == 0 and 0 < c.replay["ticks"] - s["ticks"] < 30
    assert said(s, err, p, "bytes of damaged records skipped")
    assert s["events"] == c.replay["events"] and s["stop_reason"] == c.replay["stop_reason"]


def test_a_chunk_missing_whole_is_noticed(cleans, tmp_path):
    """Every CRC intact, a chunk gone: the summary section's counts (under the footer's CRC)
    and its offsets say so; the missing samples are not blamed on the sink queue."""
    c = cleans[NONE]
    last = len(c.chunks) - 1  # the last chunk: the run's final events
    s1, e1 = chaos._group(c, last)
    p = write(tmp_path, c.data[:s1] + c.data[e1:])
    code, s, err = replay(p)
    assert code == 0 and s["events"] != c.replay["events"]
    assert said(s, err, p, "events the file's summary lists are missing")
    s1, e1 = chaos._group(c, chaos._sample_chunks(c)[4])
    p = write(tmp_path, c.data[:s1] + c.data[e1:], "gap.mcap")
    code, s, err = replay(p)
    assert code == 0 and said(s, err, p, "samples missing inside the log")
    assert not any("queue" in x for x in s["log_losses"])


def test_cut_at_every_kind_of_point(cleans, tmp_path):
    """A log cut at every record boundary and inside each record's header and body: replay
    keeps only the clean log's samples and says what is lost; recover says it too (it used to
    say 'input was complete' or name only the byte)."""
    c = cleans[ZSTD]
    cuts = sorted({x for _, s, e in c.records for x in (s, s + 1, s + 9, (s + e) // 2)})
    for n, at in enumerate(cuts):
        p = write(tmp_path, c.data[:at], f"cut{n}.mcap")
        code, s, err = replay(p)
        if code == 2:
            assert str(p) in err and at < c.records[2][2]  # only a cut in the first chunk
            continue
        log = read_log(p)
        raw, size = log.samples.tobytes(), log.samples.dtype.itemsize
        assert all(c.rows[q] == raw[i * size:(i + 1) * size]
                   for i, q in enumerate(log.samples["seq"].tolist()))
        if not chaos.same(s, c.replay):
            assert s["log_losses"] and all(f"{p}: {x}" in err for x in s["log_losses"])
        if n % 7 == 0:  # recover a sample of them
            out = tmp_path / f"rec{n}.mcap"
            rc, _, rerr = chaos.run_cli(["recover", str(p), "-o", str(out)])
            assert rc == 0 and all(f"{p}: {x}" in rerr for x in s["log_losses"])
            assert ("nothing was lost" in rerr) == (not s["log_losses"])


def test_recover_reports_what_it_dropped(cleans, tmp_path):
    """A damaged chunk: recover names the loss (not 'input was complete'), the copy is valid
    MCAP with CRCs and indexes, and its own replay says where it came from and what was lost."""
    c = cleans[LZ4]
    data, _ = chaos._rewrite_chunk(c, chaos.random.Random(2), _set(c, "u1", float("nan")),
                                   "stale")
    p, out = write(tmp_path, data), tmp_path / "good.mcap"
    code, _, err = chaos.run_cli(["recover", str(p), "-o", str(out)])
    assert code == 0 and f"{p}: 1 damaged chunk(s) skipped" in err
    assert "nothing was lost" not in err and "complete" not in err
    with open(out, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        n = sum(1 for _, ch, _ in reader.iter_messages() if ch.topic == "/rig/sample")
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert "damaged chunk" in meta["rigd_recovered"]["losses"]
    code, s, rerr = replay(out)
    assert code == 0 and s["ticks"] == n < c.replay["ticks"]
    assert said(s, rerr, out, "made by `rigd recover`")
    assert chaos.same(s, replay(p)[1])


def test_replay_says_a_log_is_still_being_written(tmp_path):
    """The writer holds an flock on the file while it writes: replay of a live log says so
    (it said 'daemon and writer killed?'), and of the same log once closed, nothing."""
    path = tmp_path / "live.mcap"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "rigd", "--duration", "120", "--set",
                             "loop.clock=wall", "--log", str(path)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(600):  # a safety net of 60 s, not a timing test
            assert proc.poll() is None
            if path.exists() and path.stat().st_size > 2000:
                code, s, err = replay(path)
                if code == 0 and s["ticks"] > 50:
                    break
            time.sleep(0.1)
        else:
            pytest.fail("the live log never held 50 samples")
        assert said(s, err, path, "still being written") and "killed" not in err
        assert "still being written" in s["stop_reason"]
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0
    finally:
        proc.kill()
        proc.wait()
    code, s, err = replay(path)
    assert code == 0 and s["log_losses"] == [] and "stopped" in s["stop_reason"]


def test_identify_with_a_pump_that_stayed_at_0_V(tmp_path, capsys):
    """Tank 2 drains with its pump at 0 V throughout: k4 cannot be identified (it raised
    ZeroDivisionError); k3 still is, and the snippet leaves k4 out, saying why."""
    log = tmp_path / "pump0.mcap"
    assert cli.main(["run", "--duration", "30", "--log", str(log), "--json",
                     "--set", "open_loop.u=[0.9234, 0]", "--set", "driver.coupling.mode=off",
                     "--set", 'reference.tank2={kind="constant", value=0}',
                     "--set", "driver.tanks=[{h0=1}, {h0=8}]", "--set", "model.x0=[1, 8]"]) == 0
    capsys.readouterr()
    assert cli.main(["identify", str(log), "--json"]) == 0
    tank2 = json.loads(capsys.readouterr().out)["tanks"][1]
    assert tank2["identifiable"] == [True, False] and tank2["estimator"]["k"][1] is None
    assert tank2["least_squares"]["k"][0] == pytest.approx(-0.1795, rel=0.02)
    assert cli.main(["identify", str(log)]) == 0
    out = capsys.readouterr().out
    assert "k3 = -0.17" in out and "# k4: not identifiable" in out
    assert "k_even (pump at 0 V throughout) is not identifiable" in out


def test_identify_uses_the_longest_clean_segment(cleans, capsys):
    """A sensor that read NaN for 1 s: identify used to blame the estimator's gain ('diverged
    even with p = ...'); it now fits the longest run of finite samples and says which."""
    c = cleans[NONE]
    assert cli.main(["identify", str(c.path), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    t1 = r["tanks"][0]
    assert 100 < t1["samples"] < r["samples"] and t1["estimator"]["k"][0] == pytest.approx(
        -0.1795, rel=0.05)
    assert cli.main(["identify", str(c.path)]) == 0
    assert f"identified over {t1['samples']} of {r['samples']}" in capsys.readouterr().out


@pytest.mark.parametrize("field", ["dropped", "samples", "closed"])
def test_an_implausible_log_end_record_is_said_not_raised(field, bases, tmp_path):
    """The log-end metadata lies outside the chunks' CRCs: a byte of its value flipped to NUL
    (the fuzz found `dropped = '\\x00'`: replay and recover raised ValueError) is said and
    left out; nothing raises."""
    data = bases[ZSTD].read_bytes()
    key = field.encode()
    i = data.rindex(struct.pack("<I", len(key)) + key) + 4 + len(key)
    n = struct.unpack_from("<I", data, i)[0]
    p = write(tmp_path, data[:i + 4] + b"\x00" + data[i + 5:])
    assert n >= 1
    code, s, err = replay(p)
    assert code == 0 and said(s, err, p, "the log-end metadata record is implausible")
    out = tmp_path / "good.mcap"
    code, _, err = chaos.run_cli(["recover", str(p), "-o", str(out)])
    assert code == 0 and "implausible" in err and "Traceback" not in err
