"""rigd's real-time benchmark: one command, one table, rigd side by side with its baselines.

    bash tools/bench.sh            # full: 60 s per lateness case, a 10 min soak at 1 kHz (~27 min)
    bash tools/bench.sh --short    # the same table in ~3 min (5 s cases, a 30 s soak)
    .venv/bin/python -m benchmarks realtime [--short] [--json OUT.json] [--only SECTION ...]

Sections (each prints rows of: figure | rigd | baseline | ratio | target | verdict):
  help      `rigd --help` start-up time, against `python -c pass`;
  lateness  loop lateness at 100 Hz and 1 kHz on the wall clock: a naive time.sleep(period)
            loop and a plain absolute-deadline sleep loop (each in a fresh interpreter), rigd
            with its defaults (sleep-then-spin, timer slack, gc frozen), and rigd with
            SCHED_FIFO + mlockall under both overrun policies (skip: a stall is one late tick
            and its missed deadlines are counted as skipped; catch_up: every missed deadline
            runs, late); the rigd runs are the daemon itself (`rigd --json`) with its MCAP log;
            CPU use of the daemon (its process; + the MCAP writer process);
  compute   per-tick compute of each of the five controllers (the loop's `update` phase: the
            reference, DO + controller + the safety supervisor), from the daemon's own timing;
  offline   Table 3 (150 s at 1 kHz, ABLSMC) through the full loop on the virtual clock with
            MCAP logging, ticks/s, against python-control's input_output_response on the same
            closed loop (benchmarks/pycontrol.py; its ||u||2 is checked equal first);
  sinks     MCAP and Rerun sink cost on the control thread (us per tick, from the throughput
            with and without the sink, and the loop's `sink` phase);
  soak      1 kHz on the wall clock for 10 min: every tick counted (late, skipped), the MCAP
            log read back with the mcap reader, one /rig/sample per tick, seq without a gap.
Figures are wall-clock measurements: the machine's load is printed with them. Best-of-n is
used where a figure is a speed (noise only ever slows a run down); lateness is never filtered.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import ROOT
from benchmarks.mcap_counts import counts
from rigd.control import controllers

TABLE3 = str(ROOT / "config" / "paper-table3.toml")
KINDS = controllers.kinds()
ROWS: list[dict] = []


def row(section: str, figure: str, rigd: float | None, base: float | None = None,
        ratio: float | None = None, target: str = "", ok: bool | None = None,
        unit: str = "", note: str = "") -> None:
    r = {"section": section, "figure": figure, "rigd": rigd, "baseline": base, "ratio": ratio,
         "target": target, "ok": ok, "unit": unit, "note": note}
    ROWS.append(r)
    f = (lambda v: "" if v is None else f"{v:,.3g}" if abs(v) < 100 else f"{v:,.0f}")
    verdict = "" if ok is None else ("PASS" if ok else "FAIL")
    print(f"| {section} | {figure} | {f(rigd)} {unit} | {f(base)} | "
          f"{'' if ratio is None else f'{ratio:,.1f}x'} | {target} | {verdict} | {note} |",
          flush=True)


def load_note() -> str:
    la = os.getloadavg()
    return f"load {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}"


def rigd_json(sets: list[str], duration_s: float, log: str | None, extra: tuple = (),
              pure: bool = False) -> dict:
    """Run the daemon (`python -m rigd`) on Table 3 with --set overrides; its --json summary,
    plus the CPU time of it and its children (the MCAP writer) from rusage. pure: RIGD_PURE=1,
    the tick's modules from source even where compiled (rigd/accel.py)."""
    cmd = [sys.executable, "-m", "rigd", "--config", TABLE3, "--duration", str(duration_s),
           "--json", *(("--log", log) if log else ("--no-log",)), *extra]
    for s in sets:
        cmd += ["--set", s]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                       env={**os.environ, "RIGD_PURE": "1" if pure else "0"})
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if not p.stdout.strip():  # no summary at all (a usage error, a crash)
        raise RuntimeError(f"{' '.join(cmd)} exited {p.returncode}: {p.stderr.strip()[-800:]}")
    s = json.loads(p.stdout)  # a fault exit (3, 4) still prints its summary: reported as is
    s["tree_cpu_s"] = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return s


def _codes(s: dict) -> str:
    """The run's warning/error events by code, with counts; and a fault exit."""
    from collections import Counter

    n = Counter(e["code"] for e in s["events"] if e["severity"] != "info")
    out = ", ".join(f"{c} x{k}" for c, k in n.items())
    return out + (f"; exit {s['exit_code']}" if s["exit_code"] else "")


# ---- baselines in a fresh interpreter: `-m benchmarks realtime --_loop naive|deadline RATE S` --
def baseline_loop(kind: str, rate: float, secs: float) -> dict:
    from rigd.runtime.timing import Histogram

    period_ns = int(round(1e9 / rate))
    n = int(secs * rate)
    h = Histogram()
    now_f = time.monotonic_ns
    c0, w0 = time.process_time(), now_f()
    if kind == "naive":  # sleep a period after each tick; lateness = the wake-up overshoot
        last = now_f()
        for _ in range(n):
            time.sleep(period_ns * 1e-9)
            now = now_f()
            h.add(max(0, now - last - period_ns) * 1e-3)
            last = now
    else:  # absolute deadlines t0 + k period, plain sleep, no spin, default timer slack
        t0 = now_f()
        for k in range(1, n + 1):
            deadline = t0 + k * period_ns
            rest = deadline - now_f()
            if rest > 0:
                time.sleep(rest * 1e-9)
            h.add(max(0, now_f() - deadline) * 1e-3)
    wall = (now_f() - w0) * 1e-9
    late = sum(c for b, c in enumerate(h.counts) if b and h._upper(b - 1) > 0.5e-3 * period_ns)
    return {**h.summary(), "n": h.n, "late": late, "cpu_pct": 100 * (time.process_time() - c0)
            / wall, "drift_ms": (wall - n * period_ns * 1e-9) * 1e3}


def run_baseline(kind: str, rate: float, secs: float) -> dict:
    p = subprocess.run([sys.executable, "-m", "benchmarks", "realtime", "--_loop", kind,
                        str(rate), str(secs)],
                       capture_output=True, text=True, cwd=ROOT)
    if p.returncode:
        raise RuntimeError(p.stderr[-800:])
    return json.loads(p.stdout)


# ---- sections ---------------------------------------------------------------------------
def sec_help(a) -> None:
    def best(cmd: list[str], n: int = 7) -> float:
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            subprocess.run(cmd, cwd=ROOT, capture_output=True, check=True)
            ts.append(time.perf_counter() - t0)
        return min(ts) * 1e3

    rigd = ROOT / ".venv" / "bin" / "rigd"
    ms = best([str(rigd) if rigd.exists() else sys.executable, *([] if rigd.exists()
               else ["-m", "rigd"]), "--help"])
    py = best([sys.executable, "-c", "pass"])
    row("help", "`rigd --help`, best of 7", ms, py, ms / py, "< 200 ms", ms < 200, "ms",
        "baseline: python -c pass")


def sec_lateness(a) -> None:
    secs = a.case_s
    with tempfile.TemporaryDirectory() as tmp:
        for rate in (100.0, 1000.0):
            cases = {
                "naive sleep(period)": run_baseline("naive", rate, secs),
                "absolute deadline, sleep": run_baseline("deadline", rate, secs),
            }
            rt = ["loop.priority=80", "loop.mlock=true"]
            for i, (name, sets) in enumerate((
                    ("rigd defaults, skip", ["loop.overrun=skip"]),
                    ("rigd FIFO 80 + mlock, skip", ["loop.overrun=skip", *rt]),
                    ("rigd FIFO 80 + mlock, catch_up", ["loop.overrun=catch_up", *rt]))):
                s = rigd_json(["loop.clock=wall", f"loop.rate_hz={rate:g}", *sets], secs,
                              f"{tmp}/lat-{rate:g}-{i}.mcap")
                lat = s["lateness_us"]
                cases[name] = {**{k: lat[k] for k in ("p50", "p99", "p999", "max")},
                               "n": s["ticks"], "late": s["late_ticks"],
                               "skipped": s["skipped_ticks"],
                               "cpu_pct": s["cpu_pct"],
                               "tree_cpu_pct": 100 * s["tree_cpu_s"] / s["wall_time_s"],
                               "warnings": _codes(s)}
            naive = cases["naive sleep(period)"]
            for name, c in cases.items():
                is_rigd = name.startswith("rigd")
                for q in ("p50", "p99", "p999", "max"):
                    target, ok = "", None
                    if is_rigd and rate == 1000.0 and q in ("p50", "p99"):
                        lim = 20.0 if q == "p50" else 100.0
                        target, ok = f"<= {lim:g} us", c[q] <= lim
                    ratio = naive[q] / c[q] if c[q] > 0 and name != "naive sleep(period)" \
                        else None
                    row("lateness", f"{rate:g} Hz {secs:g} s {name}: {q}", c[q],
                        naive[q] if name != "naive sleep(period)" else None, ratio, target, ok,
                        "us", (f"{c['late']} late of {c['n']}" + (
                            f", {c['skipped']} deadlines skipped (counted)" if is_rigd else ""))
                        if q == "max" else "")
                if is_rigd:
                    tgt = "< 5 %" if rate == 100.0 else ""
                    tgt = tgt if name.startswith("rigd defaults") else ""
                    row("cpu", f"{rate:g} Hz {name}: daemon process", c["cpu_pct"],
                        naive["cpu_pct"], None, tgt, c["cpu_pct"] < 5.0 if tgt else None,
                        "% core", f"+ MCAP writer: {c['tree_cpu_pct']:.1f} %; baseline: "
                        f"naive loop's CPU; events: {c['warnings'] or 'none'}")
            print(f"|  | ({load_note()}) |  |  |  |  |  |  |", flush=True)


def sec_compute(a) -> None:
    for kind in KINDS:
        s = rigd_json(["loop.clock=virtual", f"controller.kind={kind}"], a.compute_s, None)
        up, comp = s["phases_us"]["update"], s["compute_us"]
        ok = up["p50"] <= 15.0 if kind == "ablsmc" else None
        row("compute", f"{kind}: update (ref + DO + law + safety) p50", up["p50"], None, None,
            "<= 15 us" if kind == "ablsmc" else "", ok, "us",
            f"p99 {up['p99']:.1f}; whole tick (read+update+write) p50 {comp['p50']:.1f}")


def _offline(reps: int, log: bool, extra: tuple = (), pure: bool = False) -> tuple[float, dict]:
    """Best ticks/s of `reps` full Table 3 runs on the virtual clock."""
    best, last = 0.0, {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(reps):
            path = f"{tmp}/off-{i}.mcap" if log else None
            s = rigd_json(["loop.clock=virtual"], 150.0, path, extra, pure)
            if log:
                s["mcap_samples"] = counts(path).get("/rig/sample", 0)
            if s["ticks_per_s"] > best:
                best, last = s["ticks_per_s"], s
    return best, last


def sec_offline(a) -> None:
    from benchmarks import pycontrol  # numpy and python-control: not in the baseline loops
    from rigd.config import load

    tps, s = a.offline_log = _offline(a.reps, log=True)
    n, tm = s["ticks"], s["tick_modules"]
    row("offline", f"Table 3, 150 s @ 1 kHz, MCAP on: ticks/s (best of {a.reps})", tps, None,
        None, ">= 100,000", tps >= 1e5, "", f"MCAP holds {s['mcap_samples']} /rig/sample of "
        f"{n} ticks; u_norm2 {s['tanks'][0]['u_norm2']:.2f}; {n / s['cpu_s']:,.0f} ticks per "
        f"CPU-second of the daemon process (the writer process runs beside it); tick modules "
        f"{tm['compiled']} compiled, {tm['source']} from source (tools/compile.py)")
    ptps, ps = _offline(a.reps, log=True, pure=True)
    same_bits = ps["tanks"] == s["tanks"]
    row("offline", "the same, tick modules from source (RIGD_PURE=1): ticks/s", tps, ptps,
        tps / ptps, "same summary", same_bits, "ticks/s", f"compiled / pure; summaries "
        f"{'bit-identical' if same_bits else 'DIFFERENT'}")
    cfg = load(TABLE3, ["log.enabled=false"])
    pc = pycontrol.run(cfg, a.pc_s)
    ref = rigd_json(["loop.clock=virtual"], a.pc_s, None)["tanks"][0]["u_norm2"]
    same = abs(pc["u_norm2"] - ref) <= 1e-9 * abs(ref)
    row("offline", f"python-control input_output_response, same loop, {a.pc_s:g} s: points/s",
        pc["points_per_s"], None, None, "", None, "", f"||u||2 {pc['u_norm2']:.6f} vs rigd's "
        f"{ref:.6f} over the same {a.pc_s:g} s: {'equal' if same else 'DIFFERENT'}")
    ratio = tps / pc["points_per_s"]
    row("offline", "rigd (MCAP on) / python-control", tps, pc["points_per_s"], ratio, ">= 10x",
        ratio >= 10 and same, "ticks/s")


def sec_sinks(a) -> None:
    """Cost on the control thread = daemon-process CPU per tick with the sink minus without
    (the control thread's record + submit, and the sink thread's share of the GIL); the MCAP
    writer is a separate process and not in it. Throughput with a sink is also bounded by how
    fast its consumer drains the queue (virtual clock: back-pressure), reported beside it."""
    base, s0 = _offline(a.reps, log=False)
    cpu0 = 1e6 * s0["cpu_s"] / s0["ticks"]
    row("sinks", f"Table 3 offline, no sink: ticks/s (best of {a.reps})", base, None, None, "",
        None, "", f"daemon CPU {cpu0:.2f} us/tick; tick compute p50 "
        f"{s0['compute_us']['p50']:.1f} us")
    log = getattr(a, "offline_log", None) or _offline(a.reps, log=True)
    with tempfile.TemporaryDirectory() as tmp:
        rr_best, rr = _offline(a.reps, log=False, extra=("--rerun", f"save:{tmp}/bench.rrd"))
    for name, (tps, s) in (("MCAP", log), ("Rerun (save)", (rr_best, rr))):
        us = 1e6 * s["cpu_s"] / s["ticks"] - cpu0
        row("sinks", f"{name} sink: control-thread cost per tick", us, None, None, "< 10 us",
            us < 10.0, "us", f"daemon CPU per tick with it minus without; sink phase p50 "
            f"{s['phases_us']['sink']['p50']:.2f} us; ticks/s with it {tps:,.0f}")


def sec_soak(a) -> None:
    from mcap.reader import make_reader

    with tempfile.TemporaryDirectory() as tmp:
        path = f"{tmp}/soak.mcap"
        s = rigd_json(["loop.clock=wall", "loop.rate_hz=1000", "loop.overrun=catch_up",
                       "loop.priority=80", "loop.mlock=true"], a.soak_s, path)
        expected = int(round(a.soak_s * 1000)) + 1
        seqs = []
        with open(path, "rb") as f:
            for _, ch, msg in make_reader(f).iter_messages(topics=["/rig/sample"]):
                seqs.append(msg.sequence)
    gaps = sum(1 for x, y in zip(seqs, seqs[1:]) if y != x + 1)
    ok = s["ticks"] == expected == len(seqs) and s["skipped_ticks"] == 0 and gaps == 0
    lat = s["lateness_us"]
    row("soak", f"1 kHz wall, {a.soak_s:g} s, catch_up: ticks run / deadlines", s["ticks"],
        expected, None, "all, none dropped", ok, "",
        f"MCAP /rig/sample {len(seqs)}, seq gaps {gaps}, skipped {s['skipped_ticks']}")
    hist = s["lateness_us"]["histogram"]
    over_10ms = sum(c for e, c in zip([0.0] + hist["edges_us"], hist["counts"]) if e >= 1e4)
    row("soak", "late ticks (> 0.5 ms), each counted", s["late_ticks"], None, None, "counted",
        None, "", f"p50/p99/p99.9/max {lat['p50']:.1f}/{lat['p99']:.1f}/{lat['p999']:.1f}/"
        f"{lat['max']:.0f} us; {over_10ms} ticks >= 10 ms late (VM stalls); {load_note()}")
    row("soak", "p99 lateness (catch_up: a stall of d ms makes d late ticks)", lat["p99"],
        None, None, "", None, "us", f"warning events: {_codes(s) or 'none'}")


SECTIONS = {"help": sec_help, "compute": sec_compute, "offline": sec_offline,
            "sinks": sec_sinks, "lateness": sec_lateness, "soak": sec_soak}


def main(argv: list[str]) -> int:
    if argv[:1] == ["--_loop"]:
        print(json.dumps(baseline_loop(argv[1], float(argv[2]), float(argv[3]))))
        return 0
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--short", action="store_true", help="a quick run (~3 min), same table")
    p.add_argument("--only", nargs="+", choices=list(SECTIONS), help="only these sections")
    p.add_argument("--json", metavar="OUT", help="also write the rows as JSON")
    a = p.parse_args(argv)
    a.case_s, a.soak_s = (5.0, 30.0) if a.short else (60.0, 600.0)
    a.compute_s, a.pc_s, a.reps = (20.0, 10.0, 2) if a.short else (150.0, 150.0, 3)
    print(f"# rigd bench ({'short' if a.short else 'full'}): {platform.node()}, "
          f"{os.cpu_count()} cores, Linux {platform.release()}, Python "
          f"{platform.python_version()}, uid {os.getuid()}; {load_note()} at start; "
          f"{time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}")
    print("| section | figure | rigd | baseline | ratio | target | verdict | note |")
    print("|---|---|---|---|---|---|---|---|")
    for name in a.only or list(SECTIONS):
        SECTIONS[name](a)
    print(f"# done; {load_note()} at end")
    if a.json:
        Path(a.json).write_text(json.dumps({"short": a.short, "rows": ROWS}, indent=1))
    failed = [r["figure"] for r in ROWS if r["ok"] is False]
    print(f"# {sum(r['ok'] is True for r in ROWS)} targets met, {len(failed)} missed"
          + (f": {'; '.join(failed)}" if failed else ""))
    return 0

