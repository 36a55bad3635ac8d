"""rigd study: the study file's expansion, real runs on the local pool and on a Dask
LocalCluster (the same table bit for bit), the rerun command of a row, resume after SIGINT,
and rows that fail (an exception, a worker process that dies) recorded without ending the
study. Tiny studies: short runs, few rows."""

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from rigd.study import plan

from support.fakes import plugin_dist

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "config" / "sim.toml"
TIMING = ["wall_s", "ticks_per_s", "cpu_s"]


def _study(tmp_path, body: str, name: str = "s") -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(f'[study]\nbase = "{SIM}"\n' + textwrap.dedent(body))
    return p


SMALL = """
set = ["rig.duration_s=60", "metrics.window_s=[40.0, 60.0]"]
[[grid]]
key = "controller.kind"
values = ["ablsmc", "asmc", "pi"]
[random]
samples = 2
seed = 7
[[random.vary]]
key = "driver.tanks[1].k_odd"
dist = "uniform"
low = 0.8
high = 1.2
relative = true
[[random.vary]]
keys = ["driver.tanks[0].noise_std", "driver.tanks[1].noise_std"]
dist = "uniform"
low = 0.0
high = 0.05
"""


def _rigd(args, cwd, timeout=300, env=None, **kw):
    return subprocess.run([sys.executable, "-m", "rigd", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=timeout, env=env or os.environ, **kw)


def test_rows_share_each_plant_across_the_grid_and_are_deterministic(tmp_path):
    s = plan.load(_study(tmp_path, SMALL))
    assert len(s.rows) == 6 and [r.sample for r in s.rows] == [0, 0, 0, 1, 1, 1]
    first = [r for r in s.rows if r.sample == 0]
    assert len({json.dumps(r.params, sort_keys=True) for r in first}) == 1  # one plant, 3 laws
    assert {r.cell["controller.kind"] for r in first} == {"ablsmc", "asmc", "pi"}
    k = first[0].params["driver.tanks[1].k_odd"]
    assert -0.1795 * 1.2 <= k <= -0.1795 * 0.8  # relative to the base value
    p = first[0].params
    assert p["driver.tanks[0].noise_std"] == p["driver.tanks[1].noise_std"]  # keys: one draw
    again = plan.load(_study(tmp_path, SMALL))
    assert [r.sets for r in again.rows] == [r.sets for r in s.rows]
    more = plan.load(_study(tmp_path, SMALL.replace("samples = 2", "samples = 3")))
    assert [r.sets for r in more.rows[:6]] == [r.sets for r in s.rows]  # samples added at the end
    cfg = s.config(s.rows[4])
    assert cfg.controller.kind == "asmc" and cfg.driver.tanks[1].k_odd == \
        s.rows[4].params["driver.tanks[1].k_odd"]


def test_a_bad_study_names_the_file_the_key_or_the_row(tmp_path):
    with pytest.raises(plan.StudyError, match=r"s\.toml: grid\[0\]\.valuez: unknown key"):
        plan.load(_study(tmp_path, '[[grid]]\nkey = "x"\nvaluez = [1]\n'))
    with pytest.raises(plan.StudyError, match="random.vary: 'driver.nope' is not a key"):
        plan.load(_study(tmp_path, '[random]\nsamples = 1\n[[random.vary]]\nkey = "driver.nope"'
                         '\ndist = "uniform"\nlow = 1\nhigh = 2\nrelative = true\n'))
    # a sampled value out of its bounds stops the study before any run, naming the row
    with pytest.raises(plan.StudyError, match=r"row \d+ \(sample \d+\):[\s\S]*noise_std"):
        plan.load(_study(tmp_path, '[random]\nsamples = 20\n[[random.vary]]\n'
                         'key = "driver.tanks[0].noise_std"\ndist = "normal"\nmean = 0.0\n'
                         'std = 0.05\n'))
    p = _rigd(["study", "--config", str(_study(tmp_path, '[[grid]]\nkey = "controller.kind"\n'
                                                          'values = ["nope"]\n'))], tmp_path)
    assert p.returncode == 2 and "row 0 (controller.kind=nope)" in p.stderr, p.stderr


def _table(path):
    import pyarrow.parquet as pq

    return pq.read_table(path)


def test_local_pool_and_dask_give_the_same_table_and_each_row_reruns_alone(tmp_path):
    from distributed import LocalCluster

    study = _study(tmp_path, SMALL)
    local = _rigd(["study", "--config", str(study), "--out", "local", "--jobs", "2"], tmp_path)
    assert local.returncode == 0, local.stderr
    assert "6 runs, 0 already done, 6 to run on 2 local processes" in local.stderr
    assert "rigd study:" in local.stderr and "run/s" in local.stderr  # the progress bar (tqdm)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, worker_dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        dask = _rigd(["study", "--config", str(study), "--out", "dask", "--scheduler",
                      cluster.scheduler_address], tmp_path)
    assert dask.returncode == 0, dask.stderr
    assert "on Dask scheduler tcp://127.0.0.1:" in dask.stderr
    a, b = _table(tmp_path / "local" / "results.parquet"), _table(tmp_path / "dask" /
                                                                  "results.parquet")
    assert a.num_rows == 6 and a.column("status").to_pylist() == ["ok"] * 6
    assert a.drop_columns(TIMING).equals(b.drop_columns(TIMING))  # bit for bit
    assert (tmp_path / "local" / "results.csv").read_text().count("\n") == 7
    for png in ("box.png", "pareto.png"):
        assert (tmp_path / "local" / png).stat().st_size > 10_000
    report = (tmp_path / "local" / "REPORT.md").read_text()
    assert "| asmc |" in report and "tank 2 median" in report and "best" in report
    assert local.stdout == report + "\n"  # the report is printed too
    # the row's command, run on its own, gives the row's figures exactly
    row = a.slice(4, 1).to_pylist()[0]
    cmd = row["command"].split(" ", 1)[1]
    import shlex

    alone = _rigd([*shlex.split(cmd), "--json", "--no-log"], tmp_path)
    assert alone.returncode == 0, alone.stderr
    s = json.loads(alone.stdout)
    for t in s["tanks"]:
        for m in ("ss_erms", "u_norm2", "u_max", "u_tv"):
            assert t[m] == row[f"tank{t['tank']}.{m}"]


def test_a_dask_pool_run_again_on_the_same_row_keys_gives_the_new_results():
    """rigd tune runs each trial batch on row keys 0..n: a batch never gets an earlier one's
    results (the client hands back a released future whose key is submitted again)."""
    from distributed import LocalCluster

    from rigd.study import worker
    from rigd.study.executors import DaskPool

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=True, host="127.0.0.1",
                      dashboard_address=None, worker_dashboard_address=None) as cluster:
        pool = DaskPool(cluster.scheduler_address)
        try:
            for call in range(10):
                got = pool.run(worker.failed, [(k, (f"call {call} row {k}",)) for k in range(4)])
                assert {k: r["error"] for k, r in got} == {k: f"call {call} row {k}"
                                                           for k in range(4)}
        finally:
            pool.close()


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_sigint_stops_the_study_and_the_same_command_resumes_it(tmp_path):
    study = _study(tmp_path, """
        set = ["rig.duration_s=400"]
        [[grid]]
        key = "controller.kind"
        values = ["ablsmc", "asmc"]
        [random]
        samples = 6
        seed = 3
        [[random.vary]]
        key = "driver.tanks[0].k_even"
        dist = "uniform"
        low = 0.8
        high = 1.2
        relative = true
        """)
    runs = tmp_path / "out" / "runs"
    args = [sys.executable, "-m", "rigd", "study", "--config", str(study), "--out", "out",
            "--jobs", "2", "--no-progress"]
    # Ctrl-C as at a terminal: a suite started in the background (nohup, `&`) passes SIGINT
    # down ignored, and Python keeps an ignored SIGINT ignored
    p = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, preexec_fn=_default_sigint)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and len(list(runs.glob("*.json"))) < 2:
        time.sleep(0.02)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "interrupted" in err and "resumes" in err, err
    assert "Traceback" not in err
    kept = {f.name: (f.stat().st_ino, f.stat().st_mtime_ns) for f in runs.glob("*.json")}
    assert 2 <= len(kept) < 12, "the study should have stopped before its end"
    assert not list(runs.glob(".*.tmp"))  # nothing half-written
    again = _rigd(args[3:], tmp_path)
    assert again.returncode == 0, again.stderr
    assert f"12 runs, {len(kept)} already done, {12 - len(kept)} to run" in again.stderr
    after = {f.name: (f.stat().st_ino, f.stat().st_mtime_ns) for f in runs.glob("*.json")}
    assert len(after) == 12 and all(after[n] == v for n, v in kept.items())  # not recomputed
    assert _table(tmp_path / "out" / "results.parquet").column("status").to_pylist() == \
        ["ok"] * 12
    other = _study(tmp_path, SMALL)  # another study's rows in the same directory: refused
    clash = _rigd(["study", "--config", str(other), "--out", "out"], tmp_path)
    assert clash.returncode == 2 and "different study" in clash.stderr


HOSTILE = '''
import os
from typing import Literal

from rigd.control.controllers.base import Law, NoAdaptation
from rigd.control.params import Params


class HostileGains(Params):
    mode: Literal["ok", "raise", "die"] = "ok"


class Hostile(NoAdaptation):
    kind = "hostile"

    def __init__(self, g, gains):
        self.g, self.sigma = g, [0.0] * len(g)
        self.set_gains(gains)

    def set_gains(self, gains):
        self.gains, self.mode = gains, gains.mode

    def update(self, e, F, dhat_dot, yr_dot, t_c):
        if t_c > 5.0 and self.mode == "raise":
            raise RuntimeError("hostile law: raised on purpose")
        if t_c > 5.0 and self.mode == "die":
            os._exit(9)  # the worker process dies mid-run
        return [-f / gi - 2.0 * ei for f, gi, ei in zip(F, self.g, e)]

    def record(self):
        return ()


LAW = Law("hostile", "a law that fails on purpose", HostileGains,
          lambda gains, model, period_s: Hostile(model.k_even, gains))
'''


def test_a_failing_run_and_a_dying_worker_are_recorded_and_the_study_goes_on(tmp_path):
    plugin_dist(tmp_path, "rigd_hostile", "LAW", HOSTILE, group="rigd.controllers")
    study = _study(tmp_path, """
        set = ["rig.duration_s=60", "metrics.window_s=[40.0, 60.0]",
               "controller.kind=hostile"]
        [[grid]]
        key = "controller.hostile.mode"
        values = ["ok", "raise", "die", "ok"]
        """)
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}:{ROOT}"}
    p = _rigd(["study", "--config", str(study), "--out", "out", "--jobs", "2"], tmp_path,
              env=env)
    assert p.returncode == 0, p.stderr
    t = _table(tmp_path / "out" / "results.parquet").to_pylist()
    by = {r["id"]: r for r in t}
    assert by[0]["status"] == "ok" and by[3]["status"] == "ok"
    assert math.isfinite(by[0]["tank2.ss_erms"])
    assert by[1]["status"] == "failed" and "raised on purpose" in by[1]["error"]
    assert by[2]["status"] == "failed" and "worker process died" in by[2]["error"]
    assert "2 failed" in p.stderr
    report = (tmp_path / "out" / "REPORT.md").read_text()
    assert "Runs that did not complete (2)" in report and "raised on purpose" in report


TUNE = """
set = ["rig.duration_s=120", "metrics.window_s=[40.0, 120.0]"]
[random]
samples = 2
seed = 1
[[random.vary]]
key = "driver.tanks[0].k_odd"
dist = "uniform"
low = 0.8
high = 1.2
relative = true
[tune]
trials = 4
seed = 3
cost = { ss_erms = 1.0, "tank1.u_norm2" = 0.001 }
limits = { u_max = 12.0 }
holdout = { samples = 1, seed = 99 }
[tune.space.asmc]
C = { low = 0.02, high = 0.5 }
w = { low = 0.2, high = 5.0 }
"""


def test_tune_is_seeded_reports_both_sets_and_writes_a_snippet_that_loads(tmp_path):
    study = _study(tmp_path, TUNE, name="t")
    runs = [_rigd(["tune", "--config", str(study), "--controller", "asmc", "--out", out,
                   "--jobs", "2"], tmp_path) for out in ("a", "b")]
    for p in runs:
        assert p.returncode == 0, p.stderr
    snip_a, snip_b = ((tmp_path / o / "tuned-asmc.toml").read_text() for o in ("a", "b"))
    assert snip_a.split("\n", 1)[1] == snip_b.split("\n", 1)[1]  # the same gains: seeded TPE
    assert "| C | 0.1 |" in runs[0].stdout and "| w | 1.1 |" in runs[0].stdout  # Table 2
    assert "tuning set: 2 runs" in runs[0].stdout and "held-out set: 1 runs" in runs[0].stdout
    trials = _table(tmp_path / "a" / "trials.parquet").to_pylist()
    assert len(trials) == 4 and all(t["complete"] for t in trials)
    # the snippet is a [controller] section the daemon takes
    cfg = tmp_path / "tuned.toml"
    cfg.write_text(snip_a)
    chk = _rigd(["check", "--config", str(cfg)], tmp_path)
    assert chk.returncode == 0, chk.stderr
    from rigd.config import load

    c = load(cfg)
    assert c.controller.kind == "asmc" and 0.02 <= c.controller.asmc.C <= 0.5
    bad = _rigd(["tune", "--config", str(study), "--controller", "dobsmc35"], tmp_path)
    assert bad.returncode == 2 and "no [tune.space.dobsmc35]" in bad.stderr


def test_a_best_gain_at_its_search_bound_is_flagged_and_each_law_names_its_defaults():
    from rigd.control import controllers
    from rigd.study.tune import Range

    r = Range(low=0.02, high=0.5)  # log-uniform
    assert r.at_bound(0.5) == "high" and r.at_bound(0.0201) == "low" and r.at_bound(0.1) == ""
    lin = Range(low=0.0, high=10.0, log=False)
    assert lin.at_bound(9.95) == "high" and lin.at_bound(9.0) == "" and lin.at_bound(0.05) == "low"
    assert Range(choices=[1, 2]).at_bound(2) == ""
    assert controllers.law("asmc").defaults == "Table 2"
    assert controllers.law("pi").defaults != "Table 2"  # PI is not the paper's: not Table 2
