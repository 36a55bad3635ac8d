"""Timing as data: the block-folded histograms, the per-phase figures in the record and the
summary, and late ticks counted (never dropped) under a fake-time stall."""

import os
import random
from pathlib import Path

import numpy as np
import pytest

from rigd import build
from rigd.runtime.clock import WallClock
from rigd.config import load
from rigd.runtime.record import fields
from rigd.summary import render, summarise
from rigd.runtime.timing import HIST_EDGES_US, PHASES, Histogram, TickTimes

from conftest import run_both_ways
from support.fakes import FakeTime, Keep, StallingDriver


def test_vector_fold_puts_every_value_in_the_same_bucket_as_add():
    rng = random.Random(1)
    ns = [0, 1, 99, 100, 101, 5_000, 10**11] + [int(10 ** rng.uniform(0, 9)) for _ in range(5000)]
    one, many = Histogram(), Histogram()
    for v in ns:
        one.add(v * 1e-3)
    many.add_ns(np.array(ns, dtype=np.int64))
    assert many.counts == one.counts and many.n == one.n
    assert many.max_us == one.max_us and many.total_us == pytest.approx(one.total_us)


def test_negative_lateness_counts_as_zero():
    h = Histogram()
    h.add_ns(np.array([-5_000, 0, 2_000], dtype=np.int64))
    assert h.n == 3 and h.counts[0] == 2 and h.max_us == 2.0


def test_tick_times_fold_partial_blocks_and_keep_columns_apart():
    tt = TickTimes(block=4)
    j = 0
    for k in range(10):  # 2 full blocks and a partial one
        tt.buf[j:j + tt.COLS] = tt.buf.__class__("q", [k * 1000 + c for c in range(tt.COLS)])
        j += tt.COLS
        if j == tt.size:
            tt.fold(j)
            j = 0
    tt.fold(j)
    assert all(h.n == 10 for h in tt.hist.values())
    assert tt.hist["lateness"].max_us == 9.0 and tt.hist["sink"].max_us == 9.005


def _numpy_figures(ns: np.ndarray) -> tuple:
    """What numpy made of a column before the fold was rigd's own loop (34a70f5..1fff05b): its
    count, bucket counts, max and np.sum, the figures the fold must still give to the bit."""
    us = np.maximum(ns, 0) * 1e-3
    b = (np.log(np.maximum(us, 0.1) / 0.1) * (120 / np.log(10.0))).astype(np.int64) + 1
    b[us < 0.1] = 0
    counts = np.bincount(np.minimum(b, len(Histogram().counts) - 1),
                         minlength=len(Histogram().counts))
    return len(ns), counts.tolist(), float(us.max()), float(us.sum()).hex()


def _fold_is_add_ns(block: np.ndarray, case) -> None:
    """The loop's fold of block, replay's add_ns of each column alone and numpy's figures of
    that column agree: the same counts, maxima and sums to the last bit (numpy's pairwise sum
    of each column alone)."""
    tt = TickTimes(block=1024)
    tt.buf[:block.size] = tt.buf.__class__("q", block.ravel().tolist())
    tt.fold(block.size)
    for c, name in enumerate(TickTimes.NAMES):
        h = Histogram()
        h.add_ns(block[:, c])  # a strided view, as replay may hand it
        got = tt.hist[name]
        assert (got.n, got.counts, got.max_us) == (h.n, h.counts, h.max_us), (case, name)
        assert got.total_us.hex() == h.total_us.hex(), (case, name)
        assert (h.n, h.counts, h.max_us, h.total_us.hex()) == _numpy_figures(block[:, c]), \
            (case, name)


def test_add_ns_takes_a_read_only_column_as_a_log_gives_it():
    block = np.random.default_rng(3).integers(-50, 10**6, size=(300, 6), dtype=np.int64)
    block.flags.writeable = False
    h = Histogram()
    h.add_ns(block[:, 2])
    assert (h.n, h.counts, h.max_us, h.total_us.hex()) == _numpy_figures(block[:, 2])


def test_add_ns_refuses_what_is_not_one_row_of_8_byte_integers():
    with pytest.raises(TypeError, match="8-byte signed integers, got 1 dimension.s. of format 'd'"):
        Histogram().add_ns(np.zeros(4))
    with pytest.raises(TypeError, match="got 2 dimension"):
        Histogram().add_ns(np.zeros((5, 2), dtype=np.int64))


def test_the_folds_guards_hold_in_both_builds():
    """What the compiled loop indexes unchecked is checked first: a fold past the buffer
    stops at its end, fewer than a row folds nothing, bucket counts of the wrong length are
    refused."""
    tt = TickTimes(block=4)
    tt.buf[:] = tt.buf.__class__("q", range(1000, 1000 + tt.size))
    tt.fold(3)
    assert all(h.n == 0 for h in tt.hist.values())
    tt.fold(10 * tt.size)
    assert all(h.n == 4 for h in tt.hist.values())
    with pytest.raises(ValueError, match="bucket counts, got 3"):
        Histogram().merge(1, 1.0, 1.0, tt.buf.__class__("q", [1, 0, 0]))


BUILDS_FIGURES = """
import json, numpy as np, rigd.runtime.timing as T
def numpy_figures(ns):  # as _numpy_figures in tests/runtime/test_rt_timing.py
    us = np.maximum(ns, 0) * 1e-3
    b = (np.log(np.maximum(us, 0.1) / 0.1) * (120 / np.log(10.0))).astype(np.int64) + 1
    b[us < 0.1] = 0
    nb = len(T.Histogram().counts)
    return [len(ns), np.bincount(np.minimum(b, nb - 1), minlength=nb).tolist(),
            float(us.max()), float(us.sum()).hex()]
rng, bad = np.random.default_rng(5), []
for rows in (1, 7, 8, 9, 129, 1000, 1024):
    block = rng.integers(-50, 10**8, size=(rows, T.TickTimes.COLS), dtype=np.int64)
    block[:, 0] = 0  # a virtual clock's lateness: all in bucket 0
    tt = T.TickTimes(block=1024)
    tt.buf[:block.size] = tt.buf.__class__("q", block.ravel().tolist())
    tt.fold(block.size)
    for c, name in enumerate(T.TickTimes.NAMES):
        h, f = T.Histogram(), tt.hist[name]
        h.add_ns(block[:, c])
        want = numpy_figures(block[:, c])
        for got in ([h.n, h.counts, h.max_us, h.total_us.hex()],
                    [f.n, f.counts, f.max_us, f.total_us.hex()]):
            if got != want:
                bad.append([rows, name])
print(json.dumps({"file": T.__file__, "bad": bad}))
"""


@pytest.mark.parametrize("pure", [False, True], ids=["compiled", "pure"])
def test_both_builds_fold_to_numpys_figures(pure):
    """The pure build's numpy fold and the compiled C loop, each in its own interpreter, give
    numpy's figures (this module's other tests run the build pytest imported)."""
    got = run_both_ways(BUILDS_FIGURES, pure, timeout=120)
    assert got["file"].endswith(".py" if pure else ".so") and got["bad"] == [], got


def test_tick_times_fold_is_bit_identical_to_add_ns_per_column():
    """The loop folds every column at once; replay takes each column with add_ns."""
    rng = np.random.default_rng(7)
    for rows in (1, 7, 8, 9, 15, 16, 17, 127, 128, 129, 136, 255, 257, 513, 1000, 1024):
        for scale in (10**3, 10**5, 10**9):
            block = rng.integers(-50, scale, size=(rows, TickTimes.COLS), dtype=np.int64)
            _fold_is_add_ns(block, (rows, scale))


def test_tick_times_fold_of_columns_under_a_tenth_of_a_us_is_add_ns_too():
    """A column all under 0.1 us (a virtual clock's lateness, the sink column without sinks)
    skips the log: its counts, max and sum are still add_ns's, beside live columns."""
    rng = np.random.default_rng(11)
    for rows in (1, 9, 129, 1024):
        for dead in ((0, 5), (0, 1, 2, 3, 4, 5), (3,)):
            block = rng.integers(-50, 10**6, size=(rows, TickTimes.COLS), dtype=np.int64)
            for c in dead:
                block[:, c] = rng.integers(-50, 100, size=rows) if c % 2 else 0
            _fold_is_add_ns(block, (rows, dead))


def test_coarse_histogram_bins_sum_to_the_count():
    h = Histogram()
    for us in (0.0, 0.5, 1.0, 3.0, 80.0, 150.0, 4e4, 3e6):
        h.add(us)
    hist = h.histogram()
    assert hist["edges_us"] == list(HIST_EDGES_US)
    assert sum(hist["counts"]) == h.n == 8
    assert hist["counts"][:3] == [2, 1, 1]  # 0 and 0.5 are < 1 us; 1 in [1, 2), 3 in [2, 5)
    assert hist["counts"][-1] == 1  # 3 s is past the last edge


def test_phases_are_in_every_record_and_the_summary(make_loop):
    cfg = load("config/paper-table3.toml", ["rig.duration_s=3", "log.enabled=false"])
    sink = Keep()
    res = make_loop(cfg, sinks=[sink]).run()
    names = fields(1)
    col = {n: [r[names.index(n)] for r in sink.records] for n in
           ("compute_us", "read_us", "update_us", "write_us", "sink_us")}
    assert len(sink.records) == res.ticks == 3001
    assert col["sink_us"][0] == 0.0 and min(col["sink_us"][1:]) > 0.0  # the previous tick's
    for k in (0, 1000, 3000):  # the phases add up to the tick's compute time
        parts = col["read_us"][k] + col["update_us"][k] + col["write_us"][k]
        assert parts == pytest.approx(col["compute_us"][k], abs=0.01)
    s = summarise(cfg, res)
    assert set(s["phases_us"]) == set(PHASES)
    for fig in (s["lateness_us"], s["compute_us"], *s["phases_us"].values()):
        assert {"p50", "p99", "p999", "max"} <= set(fig)
        assert fig["n"] == 3001 and sum(fig["histogram"]["counts"]) == 3001
        assert fig["p50"] <= fig["p99"] <= fig["p999"] <= fig["max"]
    assert s["phases_us"]["update"]["max"] == pytest.approx(max(col["update_us"]), rel=1e-9)
    assert "phases p50/p99/p99.9/max" in render(s) and "lateness histogram" in render(s)


@pytest.mark.parametrize("overrun", ["catch_up", "skip"])
def test_a_stall_is_counted_tick_by_tick_and_nothing_vanishes(overrun, make_loop):
    cfg = load("config/paper-table3.toml", ["rig.duration_s=1", "log.enabled=false"])
    ft = FakeTime(10**12)
    drv = build.driver(cfg)
    drv.open()
    clock = WallClock(1e-3, overrun=overrun, spin_s=0.0, time_ns=ft.time_ns, sleep=ft.sleep)
    loop = make_loop(cfg, StallingDriver(drv, ft, 40, at=100), clock=clock)
    res = loop.run()
    lat = res.lateness
    # tick 99 ends 40 ms late, at deadline 139: deadlines 100 .. 138 have passed by then
    if overrun == "catch_up":  # every deadline ran: 39 late ticks, 39 ms .. 1 ms late
        assert res.ticks == 1001 and res.skipped_ticks == 0
        assert res.late_ticks == 39 and lat.max_us == pytest.approx(39_000, rel=1e-3)
    else:  # the 39 missed deadlines are dropped, counted and reported
        assert res.ticks + res.skipped_ticks == 1001 and res.skipped_ticks == 39
        assert res.late_ticks == 0
        assert any(e.code == "overrun_skip" for e in res.events)
    assert lat.n == res.ticks


NO_IMPORT_WHILE_TICKING = r"""
import http.cookiejar, json, os, sys, threading, time, urllib.request
from rigd.api.client import Client
from rigd.api.paths import default_socket
from rigd.config import load
from rigd.run import execute

n, seen, mine, replies, first = [0], [], set(), [], {}


def hook(ev, args):  # the client below is not the daemon: its imports are its own
    if ev == "import":
        if threading.current_thread().name == "talk":
            mine.add(args[0])
        else:
            seen.append((args[0], n[0]))


sys.addaudithook(hook)

def talk():  # what an operator asks mid-run, each method's first call while ticking, and the
    # page; then past the second timing fold, a stop (the run ends only so)
    try:
        with Client(default_socket()) as c:
            for method, params in (("status", None), ("summary", None), ("mark", {"note": "x"}),
                                   ("set_reference", {"tank": 1, "signal": 9.0}),
                                   ("set_gains", {"nope": 1.0})):
                try:
                    st = c.call(method, params)
                    replies.append(method)
                except Exception as exc:  # the refused one: its error path runs too
                    replies.append(type(exc).__name__)
                if method == "status":  # the page (its token, then its cookie)
                    url = st["page"]
                    web = urllib.request.build_opener(
                        urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar()))
                    for path in (url, url.split("?")[0] + "static/uPlot.iife.min.js"):
                        with web.open(path, timeout=30) as r:
                            replies.append(r.status)
            while n[0] < 3000:
                time.sleep(0.01)
            c.call("stop", None)
    except Exception as exc:  # the run would go on to its end: end here, and say why
        print(json.dumps({"talk failed": repr(exc), "replies": replies, "ticks": n[0]}),
              flush=True)
        os._exit(3)

class Count:
    def submit(self, rec):
        n[0] += 1
        if n[0] == 100:
            first["modules"] = set(sys.modules)
            threading.Thread(target=talk, name="talk", daemon=True).start()
    def event(self, *a):
        pass

cfg = load("config/sim.toml", ["rig.duration_s=60", "loop.rate_hz=1000", "loop.clock=wall",
                               "loop.progress_s=0", "api.enabled=true", "api.web_port=0",
                               f"log.path='{sys.argv[1]}'"])
_, res = execute(cfg, sinks=[Count()], progress=False, handle_signals=False)
after = {m for m, k in seen if k >= n[0]}  # on the way out, after the last tick
print(json.dumps({"ticks": n[0], "exit": res.exit_code, "replies": replies,
                  "late": sorted({m for m, k in seen if 100 <= k < n[0]}),
                  "appeared": sorted(set(sys.modules) - first["modules"] - after - mine)}))
"""


def test_nothing_is_imported_while_the_loop_ticks(tmp_path):
    """An import between two ticks holds the GIL for as long as it takes (numpy: 60-100 ms):
    on the wall clock, a stall of as many ticks. The first timing fold (tick 1024) imported
    numpy, the endpoint's first `summary` imported rigd.summary, and the page's first static
    file asyncio's default executor. A 1 kHz wall-clock run with the log on, the timing folds,
    the gc in the slack, and a client asking the endpoint and the page mid-run, which stops it
    past tick 3000, in a fresh interpreter: from tick 100 (the client's start) to the last, no
    module is imported on any of the daemon's threads (the audit hook), and none appears in
    sys.modules that was not there at tick 100 but for the way out (importlib.import_module
    raises no audit event for the module it names)."""
    import json
    import subprocess
    import sys

    xdg = tmp_path / "xdg"
    xdg.mkdir(mode=0o700)
    p = subprocess.run([sys.executable, "-c", NO_IMPORT_WHILE_TICKING, str(tmp_path / "r.mcap")],
                       capture_output=True, text=True, timeout=150,
                       env={**os.environ, "XDG_RUNTIME_DIR": str(xdg)},
                       cwd=Path(__file__).resolve().parents[2])
    why = f"stdout: {p.stdout[-2000:]}\nstderr: {p.stderr[-2000:]}"
    assert p.returncode == 0, why
    out = json.loads(p.stdout)
    assert out["replies"] == ["status", 200, 200, "summary", "mark", "set_reference",
                              "RpcFailed"], why
    assert out["exit"] == 0 and 3000 <= out["ticks"] < 60_000, why  # ended by the stop
    assert out["late"] == [] and out["appeared"] == [], why
