"""Benchmark of rigd study, every figure beside its target in one run:

    .venv/bin/python tools/bench_study.py [--runs 1000] [--scaling-runs 12] [--json OUT]

1. ticks/s of one worker process on summary-only runs of the default job (the run's own
   figure: ticks / wall of the loop), and what a row costs around the run (config from text,
   summary, record);
2. pool scaling: the same runs on 1 process and on one per core (speed-up / cores);
3. Dask's overhead: those runs on a LocalCluster on loopback (one single-threaded worker per
   core) against the local pool (2 and 3 on warm workers, their start-up timed apart, the
   pools alternating, best of --rounds);
4. the wall time of a `rigd study` of --runs plants of the default job (the rig's k1..k4
   +-20 %), end to end: expansion, runs, table, report, plots.
The machine's load average is printed with the figures: on a shared machine they move with it.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rigd.study.executors import DaskPool, LocalPool, cores  # noqa: E402
from rigd.study.worker import run_row  # noqa: E402

SIM = ROOT / "config" / "sim.toml"


def _tasks(n: int, duration: float | None = None):
    text = SIM.read_text()
    extra = (f"rig.duration_s={duration}",) if duration else ()
    return [(i, (text, str(SIM), (*extra, f"driver.tanks[0].k_odd={-0.1795 * (0.9 + 0.2 * i / n)}"),
                 None)) for i in range(n)]


def per_process(n: int) -> dict:
    """n runs in this process, one after another (as a worker does)."""
    out = []
    for _, args in _tasks(n):
        t0 = time.perf_counter()
        rec = run_row(*args)
        total = time.perf_counter() - t0
        out.append((rec["ticks_per_s"], total - rec["ticks"] / rec["ticks_per_s"], rec["ticks"]))
    return {"ticks_per_s": statistics.median(x[0] for x in out),
            "overhead_ms": 1e3 * statistics.median(x[1] for x in out), "ticks": out[0][2]}


def warm(pool, n: int):
    """The pool with its n workers started and rigd imported in each (a study pays that once,
    not per run: timed apart)."""
    t0 = time.perf_counter()
    assert sum(1 for _ in pool.run(run_row, _tasks(n, duration=1.0))) == n
    return pool, time.perf_counter() - t0


def timed(pool, tasks) -> float:
    t0 = time.perf_counter()
    got = sum(1 for _ in pool.run(run_row, tasks))
    assert got == len(tasks)
    return time.perf_counter() - t0


def compare(pools: dict, tasks, rounds: int) -> dict[str, float]:
    """Each warm pool on the same tasks, alternating for `rounds`; the best wall of each (the
    machine is shared: the best round is the least disturbed)."""
    best = {k: float("inf") for k in pools}
    for _ in range(rounds):
        for k, p in pools.items():
            best[k] = min(best[k], timed(p, tasks))
    return best


def study_wall(runs: int, jobs: int) -> float:
    with tempfile.TemporaryDirectory() as d:
        s = Path(d) / "default.toml"
        s.write_text(f'[study]\nbase = "{SIM}"\n[random]\nsamples = {runs}\nseed = 1\n'
                     + "".join(f'[[random.vary]]\nkey = "driver.tanks[{i}].{k}"\n'
                               'dist = "uniform"\nlow = 0.8\nhigh = 1.2\nrelative = true\n'
                               for i in (0, 1) for k in ("k_odd", "k_even")))
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", "rigd", "study", "--config", str(s),
                            "--out", str(Path(d) / "out"), "--jobs", str(jobs),
                            "--no-progress"], capture_output=True, text=True, cwd=d)
        wall = time.perf_counter() - t0
        if p.returncode:
            raise SystemExit(f"bench: the study failed: {p.stderr[-2000:]}")
        return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=1000, help="plants of the study timed in 4")
    ap.add_argument("--scaling-runs", type=int, default=0, help="runs of 2 and 3 (default: "
                    "8 per core)")
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds of 2 and 3")
    ap.add_argument("--json", metavar="OUT", help="write the figures as JSON")
    a = ap.parse_args()
    n = cores()
    m = a.scaling_runs or 8 * n
    load0 = os.getloadavg()
    rows = []
    pp = per_process(3)
    rows.append(("ticks/s per process, summary-only default job (median of 3)",
                 f"{pp['ticks_per_s']:,.0f}", ">= 250,000",
                 f"{pp['ticks_per_s'] / 250_000:.2f}x of target"))
    rows.append(("cost of a row around its run (config from text, summary, record)",
                 f"{pp['overhead_ms']:.1f} ms", "",
                 f"{pp['overhead_ms'] / 1e3 / (pp['ticks'] / pp['ticks_per_s']) * 100:.2f} % "
                 "of the run"))
    from distributed import LocalCluster

    tasks = _tasks(m)
    one, s1 = warm(LocalPool(1), 1)
    many, sn = warm(LocalPool(n), n)
    t0 = time.perf_counter()
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, worker_dashboard_address=None,
                      silence_logs=logging.CRITICAL) as cluster:
        dask, sd = warm(DaskPool(cluster.scheduler_address), n)
        sd += time.perf_counter() - t0
        best = compare({"one": one, "many": many, "dask": dask}, tasks, a.rounds)
        dask.close()
    one.close()
    many.close()
    t1, tn, td = best["one"], best["many"], best["dask"]
    rows.append((f"pool scaling, {m} runs: 1 process {t1:.1f} s, {n} processes {tn:.1f} s "
                 f"(best of {a.rounds}; start-up {s1:.1f} / {sn:.1f} s apart)",
                 f"{t1 / tn:.2f}x on {n} cores", f">= {0.9 * n:.1f}x",
                 f"{t1 / tn / n:.2f} of the cores"))
    rows.append((f"Dask LocalCluster ({n} single-threaded workers) against the pool, {m} runs: "
                 f"{td:.1f} s vs {tn:.1f} s (best of {a.rounds}; cluster start {sd:.1f} s apart)",
                 f"{100 * (td / tn - 1):+.1f} %", "<= +15 %", f"{td / tn:.3f}x"))
    tw = study_wall(a.runs, n)
    rows.append((f"rigd study of {a.runs} runs of the default job on {n} cores, end to end",
                 f"{tw:.0f} s", "<= 300 s" if a.runs == 1000 else "",
                 f"{tw / a.runs:.3f} s a run"))
    load1 = os.getloadavg()
    print(f"rigd study benchmark: {n} cores, load average {load0[0]:.2f} at the start, "
          f"{load1[0]:.2f} at the end\n")
    print("| figure | rigd | target | ratio |\n|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    if a.json:
        Path(a.json).write_text(json.dumps({"cores": n, "load": [load0, load1], "rows": rows},
                                           indent=1))


if __name__ == "__main__":
    main()
