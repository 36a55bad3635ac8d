"""Benchmark of rigd study, every figure beside its target in one run:

    .venv/bin/python -m benchmarks study [--runs 1000] [--scaling-runs 12] [--json OUT]
    .venv/bin/python -m benchmarks study --baseline DIR [--repeat 2] ...
    .venv/bin/python -m benchmarks study --base REV [--repeat 2] ...
    .venv/bin/python -m benchmarks study --robustness SAMPLES [--base REV] [--repeat 2]

1. ticks/s of one worker process on summary-only runs of the default job (the run's own
   figure: ticks / wall of the loop), and what a row costs around the run (config from text,
   summary, record), in this process after one warm row, as a worker runs them;
2. pool scaling: the same runs on 1 process and on one per core (speed-up / cores), beside
   what the machine's cores give a bare Python loop on 1 and n processes (its ceiling), and
   rigd's runs on 1 and n processes with no pool between (the ceiling for this work);
3. Dask's overhead: those runs on a LocalCluster on loopback (one single-threaded worker per
   core) against the local pool, with Dask's default worker settings and with the workers'
   statistical profiler off (distributed.worker.profile.enabled = False: docs/studies.md
   recommends it) (2 and 3 on warm workers, every worker having run a row, their start-up
   timed apart, the pools alternating, best of --rounds; no task key is submitted twice; 2
   with no cluster alive, 3 with both clusters alive for the pool and Dask alike);
4. the wall time of a `rigd study` of --runs plants of the default job (the rig's k1..k4
   +-20 %), end to end: expansion, runs, table, report, plots.
--baseline DIR: the same figures of the rigd checkout DIR (compiled: `python
DIR/tools/compile.py`) and of this one, each in its own process (PYTHONPATH=DIR: its pools'
workers and its `rigd study` import DIR's rigd; rigd.drivers stays the venv's, so DIR's
drivers/ must equal this checkout's), the two alternating --repeat times; each figure's best
over the repeats (its range beside it) and after / before. --base REV: the same against the
checkout at REV, unpacked and compiled by benchmarks/trees.py (its rigd.drivers its own).
Each leg runs this file as a script, so that the first rigd on its path is PYTHONPATH's.
The machine's load average is printed with the figures: on a shared machine they move with it.
--robustness SAMPLES: instead, the shipped robustness study at SAMPLES plants, end to end, this
checkout and (--base/--baseline) the baseline alternating: wall and CPU time, their ratio, and
the same results table in every leg (benchmarks/robustness.py).
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rigd.study.executors import DaskPool, LocalPool, cores
from rigd.study.worker import run_row

# this checkout; not benchmarks.ROOT: a leg runs this file as a script, benchmarks not on its path
ROOT = Path(__file__).resolve().parents[2]

SIM = ROOT / "config" / "sim.toml"
_keys = itertools.count()  # every task its own key (a key submitted twice may be answered
# with the first result by a Dask client that still holds it: rigd before 5e183f2)


def _tasks(n: int, duration: float | None = None):
    text = SIM.read_text()
    extra = (f"rig.duration_s={duration}",) if duration else ()
    return [(next(_keys), (text, str(SIM), (*extra, f"driver.tanks[0].k_odd="
                           f"{-0.1795 * (0.9 + 0.2 * i / n)}"), None)) for i in range(n)]


def _warm_row() -> None:
    """One short row first, untimed, as a worker's first row warms it."""
    (_, args), = _tasks(1, duration=1.0)
    run_row(*args)


def per_process(n: int) -> dict:
    """n runs in this process, one after another, after a warm row (as a worker does)."""
    _warm_row()
    out = []
    for _, args in _tasks(n):
        t0 = time.perf_counter()
        rec = run_row(*args)
        total = time.perf_counter() - t0
        out.append((rec["ticks_per_s"], total - rec["ticks"] / rec["ticks_per_s"], rec["ticks"]))
    return {"ticks_per_s": statistics.median(x[0] for x in out),
            "overhead_ms": 1e3 * statistics.median(x[1] for x in out), "ticks": out[0][2]}


def _warm_pid(*args) -> int:
    """One short row, then the pid of the worker that ran it."""
    run_row(*args)
    return os.getpid()


def warm(pool, n: int):
    """The pool with its n workers started, rigd imported in each and a first row run by each
    (a study pays that once per worker, not per run: timed apart). Rounds of n short rows until
    every one of the n workers has run one: a worker that spawns late (a spawned process
    imports for ~0.5 s) would otherwise leave the others all of a round's rows and pay its
    start-up in the timed runs (a pool scaling of 1.3-1.5x instead of 1.95x on 2 cores)."""
    t0 = time.perf_counter()
    seen: set[int] = set()
    for _ in range(50):
        seen |= {pid for _, pid in pool.run(_warm_pid, _tasks(n, duration=1.0))}
        if len(seen) >= n:
            return pool, time.perf_counter() - t0
    raise SystemExit(f"benchmarks study: {pool.describe()}: only {len(seen)} of {n} workers ran a "
                     f"row in 50 rounds")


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


def study_wall(runs: int, jobs: int) -> tuple[float, float]:
    """The study's wall time and the CPU time of all its processes (the pool's workers are
    joined by their parent, so RUSAGE_CHILDREN holds them): on a loaded machine the wall
    moves with the load, the CPU time much less."""
    with tempfile.TemporaryDirectory() as d:
        s = Path(d) / "default.toml"
        s.write_text(f'[study]\nbase = "{SIM}"\n[random]\nsamples = {runs}\nseed = 1\n'
                     + "".join(f'[[random.vary]]\nkey = "driver.tanks[{i}].{k}"\n'
                               'dist = "uniform"\nlow = 0.8\nhigh = 1.2\nrelative = true\n'
                               for i in (0, 1) for k in ("k_odd", "k_even")))
        import resource

        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", "rigd", "study", "--config", str(s),
                            "--out", str(Path(d) / "out"), "--jobs", str(jobs),
                            "--no-progress"], capture_output=True, text=True, cwd=d)
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        if p.returncode:
            raise SystemExit(f"bench: the study failed: {p.stderr[-2000:]}")
        return wall, (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)


SPIN = 20_000_000  # iterations of _spin: a second or more of one core


def _spin(n: int) -> tuple[float, float]:
    """Bare Python arithmetic: when it started and ended (time.monotonic: one clock for every
    process on Linux)."""
    t0, x = time.monotonic(), 0
    for i in range(n):
        x += i * i % 7
    return t0, time.monotonic()


def _rows(k: int) -> tuple[float, float]:
    """k runs of the default job one after another in this process, as a worker runs them
    (after a warm row, untimed): when they started and ended."""
    _warm_row()
    t0 = time.monotonic()
    for _, args in _tasks(k):
        run_row(*args)
    return t0, time.monotonic()


def machine_scaling(n: int, rounds: int, fn=_spin, arg: int = SPIN) -> float:
    """What n processes get from this machine's n cores on fn(arg) each, against one alone
    (best of rounds), each given its whole share at once (a multiprocessing pool, but neither
    rigd's pool nor a task per run), timed in the processes (fn returns its start and end; n
    at once span from the first start to the last end, so time that did not overlap counts
    too): on bare Python arithmetic (_spin), the machine's ceiling; on rigd's runs (_rows),
    the ceiling for this work, which the pool's scaling is read against). As the pool's: the
    best time of each leg over the rounds, not the best of the rounds' ratios (a round whose
    one-process leg was disturbed would give more than n)."""
    import multiprocessing

    t1 = tn = float("inf")
    with multiprocessing.get_context("spawn").Pool(n) as pool:
        pool.map(fn, [1] * n, chunksize=1)  # every worker started and warm
        for _ in range(rounds):
            b, e = pool.apply(fn, (arg,))
            got = pool.map(fn, [arg] * n, chunksize=1)
            t1 = min(t1, e - b)
            tn = min(tn, max(e for _, e in got) - min(b for b, _ in got))
    return n * t1 / tn


def figures(runs: int, m: int, rounds: int) -> dict:
    """Every figure of this checkout (or PYTHONPATH's rigd), measured in this process."""
    import dask
    from distributed import LocalCluster

    n = cores()
    load0 = os.getloadavg()
    pp = per_process(3)
    one, s1 = warm(LocalPool(1), 1)
    many, sn = warm(LocalPool(n), n)
    # the pool's scaling with nothing else alive: two idle Dask clusters (their schedulers,
    # nannies and workers tick) took 1.80x down to 1.68x on 2 cores, as they take a share of
    # the cores the n-process rounds need and not of the 1-process rounds
    best = compare({"one": one, "many": many}, _tasks(m), rounds)
    one.close()
    kw = dict(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
              dashboard_address=None, worker_dashboard_address=None,
              silence_logs=logging.CRITICAL)
    t0 = time.perf_counter()
    with LocalCluster(**kw) as c1:
        with dask.config.set({"distributed.worker.profile.enabled": False}):
            c2 = LocalCluster(**kw)  # the nanny hands the config to its worker process
        with c2:
            dask1, _ = warm(DaskPool(c1.scheduler_address), n)
            dask2, _ = warm(DaskPool(c2.scheduler_address), n)
            sd = time.perf_counter() - t0
            # Dask against the pool with the same clusters alive for both
            best.update(compare({"beside": many, "dask": dask1, "dask_noprof": dask2},
                                _tasks(m), rounds))
            dask1.close()
            dask2.close()
    many.close()
    tw, tc = study_wall(runs, n)
    k = max(1, m // n)
    return {"machine": machine_scaling(n, rounds),
            "rows_apart": machine_scaling(n, rounds, _rows, k), "rows_k": k, "cores": n,
            "runs": runs, "m": m, "rounds": rounds, **pp, **best, "s1": s1, "sn": sn,
            "sd": sd, "study_s": tw, "study_cpu_s": tc,
            "load": [load0[0], os.getloadavg()[0]],
            "rigd": str(Path(sys.modules["rigd"].__file__).parents[1])}


def table(f: dict) -> list[tuple[str, str, str, float, str]]:
    """(figure, rigd's value, target, the value as a number: bigger is better if the target
    says >=, ratio)."""
    n, m, r = f["cores"], f["m"], f["rounds"]
    run_s = f["ticks"] / f["ticks_per_s"]
    t1, tn = f["one"], f["many"]
    rows = [("ticks/s per process, summary-only default job (median of 3)",
             f"{f['ticks_per_s']:,.0f}", ">= 250,000", f["ticks_per_s"],
             f"{f['ticks_per_s'] / 250_000:.2f}x of target"),
            ("cost of a row around its run (config from text, summary, record)",
             f"{f['overhead_ms']:.1f} ms", "", f["overhead_ms"],
             f"{f['overhead_ms'] / 1e3 / run_s * 100:.2f} % of the run"),
            (f"pool scaling, {m} runs on 1 and {n} processes (best of {r})",
             f"{t1 / tn:.2f}x", f">= {0.9 * n:.1f}x", t1 / tn, f"{t1 / tn / n:.2f} of the cores"),
            (f"the machine's own scaling: bare Python arithmetic, no rigd, on 1 and {n} "
             f"processes, timed in the processes (best of {r})", f"{f['machine']:.2f}x", "",
             f["machine"],
             f"{f['machine'] / n:.2f} of the cores"),
            (f"rigd's runs without rigd's pool: {f['rows_k']} runs in 1 process alone and "
             f"in each of {n} at once, timed in the processes (best of {r})",
             f"{f['rows_apart']:.2f}x", "", f["rows_apart"],
             f"{f['rows_apart'] / n:.2f} of the cores; the pool {t1 / tn / f['rows_apart']:.2f}"
             " of it")]
    for k, how in (("dask", "default workers"), ("dask_noprof", "workers' profiler off")):
        tb = f.get("beside", tn)  # the pool measured beside the clusters (before: with them)
        rows.append((f"Dask LocalCluster ({n} single-threaded workers, {how}) against the "
                     f"pool, {m} runs (best of {r})", f"{100 * (f[k] / tb - 1):+.1f} %",
                     "<= +15 %", 100 * (f[k] / tb - 1), f"{f[k] / tb:.3f}x"))
    rows.append((f"rigd study of {f['runs']} runs of the default job on {n} cores, end to end",
                 f"{f['study_s']:.0f} s", "<= 300 s" if f["runs"] == 1000 else "",
                 f["study_s"], f"{f['study_s'] / f['runs']:.3f} s a run"))
    rows.append((f"the same study's CPU time, all its processes (/ {n}: its wall on {n} idle "
                 "cores)", f"{f['study_cpu_s']:.0f} s", "", f["study_cpu_s"],
                 f"{f['study_cpu_s'] / n:.0f} s / {n}"))
    return rows


def leg(root: Path, a) -> dict:
    """The figures of checkout `root`, in a process of their own (this file as a script: its
    path's first entry is benchmarks/cases/, then PYTHONPATH's root, so root's rigd runs)."""
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "f.json"
        env = {**os.environ, "PYTHONPATH": str(root)}
        subprocess.run([sys.executable, __file__, "--runs", str(a.runs), "--scaling-runs",
                        str(a.scaling_runs), "--rounds", str(a.rounds), "--json", str(out)],
                       env=env, check=True, stdout=subprocess.DEVNULL)
        return json.loads(out.read_text())["figures"]


def against(base: Path, a) -> None:
    """Baseline and this checkout alternating; each figure's best and its range."""
    legs: dict[str, list[dict]] = {"before": [], "after": []}
    for i in range(a.repeat):
        for name, root in (("before", base), ("after", ROOT)):
            print(f"bench: {name} ({root}), {i + 1} of {a.repeat}", file=sys.stderr, flush=True)
            legs[name].append(leg(root, a))
    tabs = {k: [table(f) for f in v] for k, v in legs.items()}
    print(f"rigd study benchmark: {legs['after'][0]['cores']} cores; before = {base}, after = "
          f"{ROOT}; best of {a.repeat} alternating legs each (range in brackets); load "
          "average at each leg's start and end: " + "; ".join(
              f"{k} " + ", ".join(f"{f['load'][0]:.2f}-{f['load'][1]:.2f}" for f in v)
              for k, v in legs.items()) + "\n")
    print("| figure | before | after | target | after / before |\n|---|---|---|---|---|")
    for j, row in enumerate(tabs["after"][0]):
        cells = []
        for k in ("before", "after"):
            vals = [t[j][3] for t in tabs[k]]
            up = row[2].startswith(">=") or row[1].endswith("x")  # a scaling: more is better
            i = max(range(len(vals)), key=lambda x: vals[x] if up else -vals[x])
            span = f" ({tabs[k][vals.index(min(vals))][j][1]} .. " \
                   f"{tabs[k][vals.index(max(vals))][j][1]})" if len(vals) > 1 else ""
            cells.append((tabs[k][i][j][1] + span, vals[i]))
        (b, vb), (c, vc) = cells
        ratio = f"{vc / vb:.3f}" if "%" not in row[1] else f"{vc - vb:+.1f} points"
        print(f"| {row[0]} | {b} | {c} | {row[2]} | {ratio} |")
    if a.json:
        Path(a.json).write_text(json.dumps(legs, indent=1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=1000, help="plants of the study timed in 4")
    ap.add_argument("--scaling-runs", type=int, default=0, help="runs of 2 and 3 (default: "
                    "8 per core)")
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds of 2 and 3")
    other = ap.add_mutually_exclusive_group()
    other.add_argument("--baseline", metavar="DIR", help="a compiled rigd checkout to compare "
                       "against, figure by figure")
    other.add_argument("--base", metavar="REV", help="a revision to compare against (unpacked "
                       "and compiled), figure by figure")
    ap.add_argument("--repeat", type=int, default=2, help="legs of each with --baseline or "
                    "--base")
    ap.add_argument("--json", metavar="OUT", help="write the figures as JSON")
    ap.add_argument("--robustness", type=int, metavar="SAMPLES", help="instead: the robustness "
                    "study at SAMPLES plants (6 runs each) end to end, beside --base/--baseline")
    a = ap.parse_args(argv)
    a.scaling_runs = a.scaling_runs or 8 * cores()
    if a.robustness is not None and a.robustness < 1:
        ap.error("--robustness: at least 1 plant")
    if a.base:
        from benchmarks.trees import baseline

        a.baseline = str(baseline(a.base))
    if a.robustness:
        from benchmarks import robustness

        return robustness.run(a.robustness, Path(a.baseline).resolve() if a.baseline else None,
                              a.repeat, cores())
    if a.baseline:
        against(Path(a.baseline).resolve(), a)
        return 0
    f = figures(a.runs, a.scaling_runs, a.rounds)
    print(f"rigd study benchmark: {f['cores']} cores, rigd from {f['rigd']}, load average "
          f"{f['load'][0]:.2f} at the start, {f['load'][1]:.2f} at the end (pools started "
          f"apart: 1 process {f['s1']:.1f} s, {f['cores']} {f['sn']:.1f} s, the two "
          f"clusters {f['sd']:.1f} s)\n")
    print("| figure | rigd | target | ratio |\n|---|---|---|---|")
    for r in table(f):
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[4]} |")
    if a.json:
        Path(a.json).write_text(json.dumps({"figures": f, "rows": table(f)}, indent=1))
    return 0


if __name__ == "__main__":  # a leg (leg()); else `python -m benchmarks study`
    sys.exit(main())
