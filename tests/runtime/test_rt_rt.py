"""rigd.runtime.rt: each real-time setting applied for real (this process), read back from the kernel,
and undone; a setting the kernel refuses becomes a warning, not a failure."""

import ctypes
import gc
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import tomllib
import weakref
from pathlib import Path

import pytest
import tomli_w

from rigd.config import load
from rigd.runtime.rt import PR_GET_TIMERSLACK, GcPolicy, Realtime, RtSettings, _libc
from rigd.run import execute


def _slack() -> int:
    return _libc().prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)


def _vmlck_kb() -> int:
    for line in open("/proc/self/status"):
        if line.startswith("VmLck:"):
            return int(line.split()[1])
    raise AssertionError("no VmLck in /proc/self/status")


def test_gc_policy_collects_only_in_enough_slack_and_not_too_often():
    done = []
    clock = iter(range(0, 10**9, 1000))
    p = GcPolicy(every_s=1.0, budget_us=300.0, collect=done.append,
                 time_ns=lambda: next(clock))
    p.idle(0, 200_000)  # 200 us of slack: too little
    assert done == []
    p.idle(0, 500_000)
    assert done == [0]  # the young generation alone
    p.idle(500_000_000, 10**9)  # 0.5 s later: not due yet
    p.idle(1_000_000_000, 10**9)
    assert done == [0, 0]
    assert p.report()["collections"] == 2 and p.report()["max_us"] == 1.0


class _Node:
    """An object a cycle can be made of, and a weak reference taken to."""


def _cycle() -> weakref.ref:
    """Garbage in a cycle (only a collection frees it), seen through a weak reference."""
    node = _Node()
    node.me = node
    return weakref.ref(node)


def test_gc_freeze_is_applied_for_the_run_and_undone():
    assert gc.isenabled()
    before = _cycle()
    rt = Realtime(RtSettings(gc="freeze"), wall=False)
    assert rt.apply() == []
    try:
        assert before() is None  # start-up's garbage collected
        assert not gc.isenabled() and rt.gc_policy is not None
    finally:
        rt.restore()
    assert gc.isenabled()


def test_what_the_process_froze_before_a_run_stays_frozen_after_it():
    """The config's models are frozen as they are imported (rigd.config.frozen_import): a
    run's undo that unfroze them made every later run's start-up collection scan them."""
    gc.collect()
    gc.freeze()
    before = gc.get_freeze_count()
    rt = Realtime(RtSettings(gc="freeze"), wall=False)
    rt.apply()
    try:
        during = _cycle()  # garbage the run makes: no automatic collection, the one after it
        assert during() is not None
    finally:
        rt.restore()
    assert gc.get_freeze_count() == before and during() is None


def test_timer_slack_and_affinity_are_set_and_restored():
    before_slack, before_cpus = _slack(), os.sched_getaffinity(0)
    rt = Realtime(RtSettings(timer_slack_ns=1, cpus=(0,), gc="normal"), wall=True)
    assert rt.apply() == []
    try:
        assert _slack() == 1
        assert os.sched_getaffinity(0) == {0}
        assert rt.report()["applied"] == {"timer_slack_ns": 1, "cpus": [0]}
    finally:
        rt.restore()
    assert _slack() == before_slack and os.sched_getaffinity(0) == before_cpus


def test_sched_fifo_where_permitted_and_a_warning_where_not():
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)  # a sink thread started before the run
    worker.start()
    rt = Realtime(RtSettings(priority=10, timer_slack_ns=0, gc="normal"), wall=True)
    warnings = rt.apply()
    try:
        if warnings:  # not root: the run goes on with a warning that says what and why
            code, message = warnings[0]
            assert code == "rt_priority" and "loop.priority" in message
            assert os.sched_getscheduler(0) == os.SCHED_OTHER
        else:
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
            assert os.sched_getparam(0).sched_priority == 10
            # the worker too: else it can be starved holding the GIL the tick waits for
            assert os.sched_getscheduler(worker.native_id) == os.SCHED_FIFO
    finally:
        rt.restore()
        stop.set()
        worker.join()
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_a_priority_the_kernel_refuses_is_a_warning():
    rt = Realtime(RtSettings(priority=100, timer_slack_ns=0, gc="normal"), wall=True)  # > 99
    warnings = rt.apply()
    rt.restore()
    assert [c for c, _ in warnings] == ["rt_priority"]
    assert "not applied" in warnings[0][1] and "priority" not in rt.applied
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_mlockall_locks_memory_and_unlocks_it():
    rt = Realtime(RtSettings(mlock=True, timer_slack_ns=0, gc="normal"), wall=True)
    warnings = rt.apply()
    try:
        if warnings:
            assert warnings[0][0] == "rt_mlock" and _vmlck_kb() == 0
        else:
            assert _vmlck_kb() > 0
    finally:
        rt.restore()
    assert _vmlck_kb() == 0


def test_memory_the_process_locked_before_the_run_is_left_to_it():
    """A program that runs rigd's loop and had locked memory of its own: munlockall after the
    run would unlock that too, and mlockall's MCL_FUTURE left on would lock all it maps later.
    rigd leaves its locking alone and says so."""
    libc = _libc()
    page = ctypes.create_string_buffer(4096)
    assert libc.mlock(page, 4096) == 0, os.strerror(ctypes.get_errno())  # within RLIMIT_MEMLOCK
    try:
        assert _vmlck_kb() > 0
        rt = Realtime(RtSettings(mlock=True, timer_slack_ns=0, gc="normal"), wall=True)
        warnings = rt.apply()
        locked = _vmlck_kb()
        rt.restore()
        assert [c for c, _ in warnings] == ["rt_mlock"] and "of its own" in warnings[0][1]
        assert "mlock" not in rt.applied and 0 < locked < 64 and _vmlck_kb() == locked
    finally:
        libc.munlockall()
    assert _vmlck_kb() == 0


def test_process_wide_settings_stay_off_on_the_virtual_clock():
    before = _slack()
    rt = Realtime(RtSettings(timer_slack_ns=1, cpus=(0,), priority=10, gc="normal"),
                  wall=False)
    assert rt.apply() == [] and rt.applied == {}
    rt.restore()
    assert _slack() == before


@pytest.mark.parametrize("clock", ["wall", "device"])
def test_a_wall_run_reports_what_it_applied_and_leaves_the_process_as_it_was(clock):
    before = (_slack(), os.sched_getaffinity(0), gc.isenabled(), sys.getswitchinterval())
    cfg = load("config/paper-table3.toml", [f"loop.clock={clock}", "loop.rate_hz=200",
                                             "rig.duration_s=0.05", "log.enabled=false",
                                             "loop.cpus=[0]"])
    _, res = execute(cfg, progress=False, handle_signals=False)
    # every deadline of the 0.05 s at 200 Hz ticked or, late on a loaded machine, skipped
    assert res.exit_code == 0 and res.ticks + res.skipped_ticks == 11 and res.ticks >= 1
    assert res.rt["applied"]["timer_slack_ns"] == 1 and res.rt["applied"]["cpus"] == [0]
    assert res.rt["applied"]["gc"] == "freeze" and "collections" in res.rt["gc"]
    assert res.rt["applied"]["switch_interval_us"] == 500.0
    assert (_slack(), os.sched_getaffinity(0), gc.isenabled(), sys.getswitchinterval()) == before


LAB = Path(__file__).resolve().parents[2] / "config" / "lab.toml"


def _lab_as_nobody(tmp: Path, caps: tuple[str, ...], name: str) -> dict:
    """config/lab.toml as shipped, on the simulated rig (its [driver] table left out), run by
    user nobody for 1 s of wall time; `caps`: what the user is granted (ambient capabilities,
    where the unit grants the limits: this machine's root may not raise them). No log: its
    writer is a process of its own, and this image's interpreter path is root's alone."""
    raw = tomllib.loads(LAB.read_text())
    raw.pop("driver")
    cfg = tmp / f"{name}.toml"
    cfg.write_text(tomli_w.dumps(raw))
    plus = ",".join(f"+{c}" for c in caps)
    grant = [f"--inh-caps={plus}", f"--ambient-caps={plus}"] if caps else []
    p = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", *grant,
                        sys.executable, "-m", "rigd", "--config", str(cfg), "--json",
                        "--duration", "1", "--no-log"],
                       cwd=tmp, capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": str(LAB.parents[1])})
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr[-2000:]
    return json.loads(p.stdout)


@pytest.fixture
def shared_tmp():
    """A directory user nobody can enter and write (pytest's own are 0700, root's)."""
    d = Path(tempfile.mkdtemp(prefix="rigd-rt-"))
    os.chmod(d, 0o777)
    yield d
    shutil.rmtree(d, ignore_errors=True)


@pytest.mark.skipif(os.geteuid() != 0, reason="runs the daemon as user nobody: needs root")
def test_the_lab_config_runs_sched_fifo_where_granted_and_warns_and_runs_on_where_not(
        shared_tmp):
    """The shipped lab config asks for SCHED_FIFO 80 and mlock: a user without the right gets
    one rt_priority and one rt_mlock warning and a whole run at normal scheduling; a user with
    it (CAP_SYS_NICE and CAP_IPC_LOCK here, the unit's LimitRTPRIO / LimitMEMLOCK on the lab
    PC: the kernel's one check) runs with both applied and no warning."""
    plain = _lab_as_nobody(shared_tmp, (), "plain")
    codes = [e["code"] for e in plain["events"]]
    assert codes.count("rt_priority") == 1 and codes.count("rt_mlock") == 1, codes
    assert "priority" not in plain["rt"]["applied"] and "mlock" not in plain["rt"]["applied"]
    assert plain["exit_code"] == 0 and plain["ticks"] + plain["skipped_ticks"] == 101
    granted = _lab_as_nobody(shared_tmp, ("sys_nice", "ipc_lock"), "granted")
    assert not [e for e in granted["events"] if e["code"].startswith("rt_")], granted["events"]
    assert granted["rt"]["applied"]["priority"] == 80 and granted["rt"]["applied"]["mlock"]
