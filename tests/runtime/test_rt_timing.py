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


def test_tick_times_fold_is_bit_identical_to_add_ns_per_column():
    """The loop folds every column at once; replay takes each column with add_ns: the same
    counts, maxima and sums to the last bit (numpy's pairwise sum of each column alone)."""
    rng = np.random.default_rng(7)
    for rows in (1, 7, 8, 9, 127, 128, 129, 513, 1024):
        for scale in (10**3, 10**5, 10**9):
            block = rng.integers(-50, scale, size=(rows, TickTimes.COLS), dtype=np.int64)
            tt = TickTimes(block=1024)
            tt.buf[:block.size] = tt.buf.__class__("q", block.ravel().tolist())
            tt.fold(block.size)
            for c, name in enumerate(TickTimes.NAMES):
                h = Histogram()
                h.add_ns(block[:, c].copy())
                got = tt.hist[name]
                assert (got.n, got.counts, got.max_us) == (h.n, h.counts, h.max_us), name
                assert got.total_us.hex() == h.total_us.hex(), (rows, scale, name)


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
