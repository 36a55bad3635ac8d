"""Benchmark of the logging and viewing sinks. Prints, side by side with baselines:

1. offline throughput of the Table 3 scenario (1 kHz, 150 s = 150,001 ticks) through the full
   loop: no sinks (baseline) vs the measured MCAP designs — a JSON writer thread (the issue's
   default), a CDR writer thread, and rigd's CDR writer process — and with the Rerun sink;
2. sink cost on the control thread (us/tick): the loop's own `sink` phase (record tuple +
   submit) on the wall clock at 1 kHz, MCAP alone and MCAP + Rerun (target < 10 us each);
3. MCAP writer process throughput (messages/s) and bytes per sample on disk;
4. a 1-hour 100 Hz log (360,000 samples): mcap's raw indexed iteration (baseline) vs
   `replay --json` (read + summary) vs `replay --rerun save:PATH`, as ratios (target: <= 2x).

Run: .venv/bin/python -m benchmarks sinks [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from benchmarks import ROOT
from rigd import build
from rigd.config import load
from rigd.runtime.loop import Loop
from rigd.runtime.parts import LoopParts
from rigd.sinks.base import QueueSink

TABLE3 = ROOT / "config" / "paper-table3.toml"


class ThreadMcap(QueueSink):
    """Alternative design: mcap.Writer on a worker thread of the daemon (json or cdr)."""

    name = "mcap_thread"

    def __init__(self, path: Path, n: int, encoding_: str) -> None:
        super().__init__(n, True, batch=1024, batch_s=0.1)
        self.path, self.enc = path, encoding_

    def open_worker(self) -> None:
        from mcap.writer import Writer

        from rigd.sinks import encoding

        self.f = open(self.path, "wb")
        self.w = Writer(self.f)
        self.w.start()
        if self.enc == "json":
            sid = self.w.register_schema("rigd.Sample", "jsonschema", b'{"type":"object"}')
            self.ch = self.w.register_channel("/rig/sample", "json", sid)
        else:
            lay = encoding.layout(self.fields)
            sid = self.w.register_schema("rigd/msg/Sample", "ros2msg",
                                         lay.schema_text().encode())
            self.ch = self.w.register_channel("/rig/sample", "cdr", sid)
            self.pack = lay.struct.pack

    def write_samples(self, batch: list[tuple]) -> None:
        from rigd.sinks.encoding import CDR_LE

        add, ch, names, it = self.w.add_message, self.ch, self.fields, self._t
        wi = self._wall
        if self.enc == "json":
            for r in batch:
                add(ch, int(r[it] * 1e9), json.dumps(dict(zip(names, r))).encode(), r[wi], 0)
        else:
            pack = self.pack
            for r in batch:
                add(ch, int(r[it] * 1e9), CDR_LE + pack(*r), r[wi], 0)

    def close_worker(self) -> None:
        self.w.finish()
        self.f.close()


def run_loop(cfg, sinks) -> tuple[float, int, object, float, float]:
    """Ticks/s of cfg through Loop with the given (unstarted) sinks, the run, and CPU time per
    tick [us] of this process (loop + sink threads) and of its children (a writer process)."""
    import resource
    driver = build.driver(cfg)
    driver.open()
    driver.activate()
    law = build.law(cfg)
    loop = Loop(LoopParts(driver, law, build.references(cfg), build.clock(cfg),
                          cfg.rig.duration_s, 1.0 / cfg.loop.rate_hz, build.tank_stats(cfg),
                          list(sinks), supervisor=build.supervisor(cfg, law)))
    ch0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0, c0 = time.perf_counter(), time.process_time()
    for s in sinks:
        s.start(loop.event)
    res = loop.run()
    for s in reversed(sinks):
        s.close()
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    ch1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    child = (ch1.ru_utime + ch1.ru_stime) - (ch0.ru_utime + ch0.ru_stime)
    driver.close()
    return res.ticks / dt, res.ticks, res, cpu / res.ticks * 1e6, child / res.ticks * 1e6


def offline(tmp: Path, duration: float) -> dict[str, float]:
    from rigd.sinks.mcap import McapSink
    from rigd.sinks.rerun import RerunSink
    from rigd.sinks.rerun_mode import parse

    base = ["log.enabled=false", f"rig.duration_s={duration}"]
    cfg = load(TABLE3, base)
    out = {}
    meta = {"config": cfg.model_dump(mode="json", by_alias=True)}
    designs = {
        "no sinks (baseline)": lambda i: [],
        "MCAP json, writer thread": lambda i: [ThreadMcap(tmp / f"j{i}.mcap", 1, "json")],
        "MCAP cdr, writer thread": lambda i: [ThreadMcap(tmp / f"c{i}.mcap", 1, "cdr")],
        "MCAP cdr, writer process (rigd)": lambda i: [McapSink(tmp / f"p{i}.mcap", 1, True,
                                                               meta)],
        "MCAP process + Rerun save": lambda i: [
            McapSink(tmp / f"q{i}.mcap", 1, True, meta),
            RerunSink(parse(f"save:{tmp}/r{i}.rrd"), 1, True, every=20)],
    }
    for name, make in designs.items():
        best = (0.0, 1e9, 1e9)
        for i in range(2):  # best of two: the VM's noise only ever slows a run down
            rate, ticks, _, cpu, child = run_loop(cfg, make(i))
            best = (max(best[0], rate), min(best[1], cpu), min(best[2], child))
        out[name] = best
    out["_ticks"] = ticks
    out["_bytes_per_sample_1khz"] = (tmp / "p0.mcap").stat().st_size / ticks
    return out


class NoOp:
    """Baseline sink: the loop builds the record tuple, the sink does nothing with it."""

    def submit(self, record: tuple) -> None:
        pass

    def event(self, *args) -> None:
        pass

    def start(self, report) -> None:
        pass

    def close(self) -> None:
        pass


def wall_sink_cost(tmp: Path, seconds: float) -> dict[str, dict]:
    """The loop's sink phase at 1 kHz on the wall clock: what the control thread pays."""

    out = {}
    rrd = f"rerun.mode='save:{tmp}/w.rrd'"
    for name, extra in (("no-op sink: record tuple only (baseline)", ["log.enabled=false"]),
                        ("MCAP", []), ("Rerun save, 50 Hz", ["log.enabled=false", rrd]),
                        ("MCAP + Rerun save", [rrd])):
        log = tmp / f"wall-{len(out)}.mcap"
        cfg = load(TABLE3, [f"rig.duration_s={seconds}", "loop.clock=wall",
                            f"log.path='{log}'", *extra])
        own = build.sinks(cfg) or [NoOp()]
        res = run_loop(cfg, own)[2]
        h = res.phases["sink"]
        out[name] = {**h.summary(), "mean": h.total_us / max(h.n, 1), "late": res.late_ticks,
                     "ticks": res.ticks}
    return out


def writer_throughput(tmp: Path, n: int) -> float:
    """Messages/s of the writer process alone: pre-packed samples down its pipe."""
    from rigd.runtime.record import fields
    from rigd.sinks import encoding
    from rigd.sinks.mcap import McapSink

    f = fields(2)
    recs = [tuple(float(v) if f[j] not in encoding.INT_TYPES else
                  (i if j == 0 else 0) for j, v in enumerate(range(len(f)))) for i in range(n)]
    s = McapSink(tmp / "tp.mcap", 2, True, {"config": {}})
    t0 = time.perf_counter()
    s.start(None)
    for r in recs:
        s.submit(r)
    s.close()
    return n / (time.perf_counter() - t0)


def hour_log(tmp: Path, seconds: float) -> dict[str, float]:
    """Replay timings on a 100 Hz log of `seconds` rig time (3600 s = 360,000 samples)."""
    from mcap.reader import make_reader

    from rigd.logs.parts import read_log
    from rigd.logs.recompute import summary_of
    from rigd.logs.replay import to_rerun
    from rigd.run import execute

    path = tmp / "hour.mcap"
    cfg = load(None, [f"rig.duration_s={seconds}", f"log.path='{path}'",
                      "driver.coupling.mode=off"])
    execute(cfg, progress=False, handle_signals=False)
    t0 = time.perf_counter()
    with open(path, "rb") as f:
        n = sum(1 for _ in make_reader(f).iter_messages())
    raw = time.perf_counter() - t0
    t0 = time.perf_counter()
    log = read_log(path)
    json.dumps(summary_of(log))
    rep = time.perf_counter() - t0
    t0 = time.perf_counter()
    to_rerun(read_log(path), f"save:{tmp}/hour.rrd")
    rr = time.perf_counter() - t0
    return {"messages": n, "samples": len(log.samples), "raw_s": raw, "replay_json_s": rep,
            "replay_rerun_s": rr, "bytes_per_sample": path.stat().st_size / len(log.samples)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (smoke test)")
    a = ap.parse_args(argv)
    os.environ.setdefault("RERUN_ANALYTICS", "off")  # before the Rerun sink imports rerun
    q = a.quick
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        off = offline(tmp, 15.0 if q else 150.0)
        base, bcpu, _ = off["no sinks (baseline)"]
        print(f"1. offline Table 3 scenario through the full loop, {off['_ticks']:,} ticks "
              f"(best of 2). ticks/s needs a free core for a writer process; the daemon's "
              f"CPU per tick does not depend on the machine's load")
        print("| design | ticks/s | vs no sinks | daemon CPU us/tick | vs no sinks | "
              "writer process CPU us/tick |\n|---|---|---|---|---|---|")
        for k, v in off.items():
            if not k.startswith("_"):
                print(f"| {k} | {v[0]:,.0f} | {v[0] / base:.2f} | {v[1]:.1f} | "
                      f"{v[1] / bcpu:.2f} | {v[2]:.1f} |")
        wall = wall_sink_cost(tmp, 2.0 if q else 10.0)
        print("\n2. control-thread sink cost, loop `sink` phase (record tuple + submit), "
              "1 kHz wall clock [us/tick]")
        print("| sinks | p50 | p99 | max | mean | late ticks / ticks |\n|---|---|---|---|---|---|")
        for k, v in wall.items():
            print(f"| {k} | {v['p50']:.2f} | {v['p99']:.2f} | {v['max']:.1f} | {v['mean']:.2f}"
                  f" | {v['late']} / {v['ticks']} |")
        tp = writer_throughput(tmp, 50_000 if q else 300_000)
        print(f"\n3. MCAP writer process: {tp:,.0f} messages/s (pipe -> mcap.Writer -> zstd); "
              f"{off['_bytes_per_sample_1khz']:.1f} bytes/sample on disk (1 tank, 1 kHz)")
        h = hour_log(tmp, 360.0 if q else 3600.0)
        print(f"\n4. 100 Hz log of {h['samples']:,} samples ({h['bytes_per_sample']:.1f} "
              f"bytes/sample, 2 tanks)")
        print("| task | s | vs raw iteration |\n|---|---|---|")
        for k, name in (("raw_s", "mcap indexed reader, raw iter_messages (baseline)"),
                        ("replay_json_s", "replay --json (read + summary)"),
                        ("replay_rerun_s", "replay --rerun save:PATH")):
            print(f"| {name} | {h[k]:.2f} | {h[k] / h['raw_s']:.2f} |")
    return 0
