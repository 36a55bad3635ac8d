"""Chaos for the log: bursts of 10,000 commands (scheduled, and over the API) against a log
writer held stopped, SIGKILL of the daemon, of its writer or of both at seeded moments from
start-up on, and SIGINT to the process group at those moments. Each run is a real daemon
process on the simulated rig, every wait bounded. Judged from outside: no traceback from any
process, no hang, every loss counted and reported alike by the live summary and by `rigd
replay`, the last logged sample at 0 V wherever the daemon ended the run, and a log killed at
any moment readable (replay) or recoverable (`rigd recover`, then replay)."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from rigd.api.client import Client
from rigd.api.protocol import MAX_BATCH
from rigd.logs.read import Log
from rigd.logs.parts import read_log

ROOT = Path(__file__).resolve().parents[2]
RIGD = [sys.executable, "-m", "rigd"]
BOUND_S = 120.0  # a hang, not a speed claim: every run here ends in seconds when well
BURST = 10_000


class Daemon:
    """A daemon in its own session (its writer too), stdout and stderr to files (a stopped
    writer would hold a pipe open), its control socket in the test's own runtime dir."""

    def __init__(self, tmp: Path, *sets: str, config: str | None = None) -> None:
        self.tmp, self.log = tmp, tmp / "run.mcap"
        runtime = tmp / "xdg"
        runtime.mkdir(mode=0o700, exist_ok=True)
        self.env = {**os.environ, "XDG_RUNTIME_DIR": str(runtime), "PYTHONPATH": str(ROOT)}
        argv = [*RIGD, "run", "--json", "--log", str(self.log), "--set", "loop.clock=wall",
                *[a for s in sets for a in ("--set", s)]]
        if config is not None:
            argv += ["--config", config]
        self.out, self.err = open(tmp / "stdout", "w+"), open(tmp / "stderr", "w+")
        self.t0 = time.monotonic()
        self.proc = subprocess.Popen(argv, cwd=tmp, env=self.env, stdout=self.out,
                                     stderr=self.err, start_new_session=True)
        self.socket = runtime / "rigd" / f"{self.proc.pid}.sock"

    def session(self) -> list[int]:
        """Every live process of its session but the daemon: its log writer."""
        out = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                f = stat.read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue
            pid = int(stat.parent.name)
            if f[3] == str(self.proc.pid) and f[0] != "Z" and pid != self.proc.pid:
                out.append(pid)
        return out

    def writer(self, timeout_s: float = 60.0) -> int:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            kids = self.session()
            if kids:
                return kids[0]
            assert self.proc.poll() is None, self.stderr()
            time.sleep(0.01)
        raise AssertionError("no log writer")

    def until_t(self, t: float, timeout_s: float = 60.0) -> None:
        """Until the loop's rig time reaches t, asked over the API on one connection (the log
        may be held, and connection churn is not what this tests)."""
        end = time.monotonic() + timeout_s
        while not self.socket.exists():  # the file appears once the socket listens
            assert self.proc.poll() is None and time.monotonic() < end, self.stderr()
            time.sleep(0.02)
        with Client(self.socket, timeout_s=timeout_s) as c:
            while c.call("status")["t"] < t:
                assert self.proc.poll() is None and time.monotonic() < end, self.stderr()
                time.sleep(0.05)

    def until_dropped(self, timeout_s: float = 60.0) -> None:
        """Until `status` says the log dropped samples: a held writer's queue and pipe fill at
        a pace the machine's load sets (a config frame over 64 KiB widens the pipe, up to
        1 MiB), so the test waits for the loss it judges rather than for a rig time."""
        end = time.monotonic() + timeout_s
        with Client(self.socket, timeout_s=timeout_s) as c:
            while not (st := c.call("status"))["log_dropped"]["samples"]:
                assert st["state"] == "running", f"the run is {st['state']}, nothing dropped"
                assert self.proc.poll() is None and time.monotonic() < end, self.stderr()
                time.sleep(0.05)

    def wait(self, timeout_s: float = BOUND_S) -> int:
        """The daemon's exit and then its writer's (each bounded: a hang fails the test)."""
        try:
            rc = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f"the daemon hung\n{self.stderr()[-2000:]}") from None
        end = time.monotonic() + timeout_s
        while self.session():
            assert time.monotonic() < end, "the log writer hung"
            time.sleep(0.05)
        return rc

    def kill(self) -> None:
        for pid in [self.proc.pid, *self.session()]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.proc.wait(30)

    def stderr(self) -> str:
        self.err.seek(0)
        return self.err.read()

    def summary(self) -> dict:
        self.out.seek(0)
        return json.loads(self.out.read())


def rigd(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*RIGD, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=BOUND_S, env={**os.environ, "PYTHONPATH": str(ROOT)})


def no_traceback(*texts: str) -> None:
    for text in texts:
        assert "Traceback" not in text and "struct.error" not in text, text[-3000:]


def replayed(d: Daemon) -> dict:
    p = rigd("replay", "--json", str(d.log), cwd=d.tmp)
    no_traceback(p.stderr)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def assert_losses_alike(d: Daemon, live: dict, again: dict) -> None:
    """Every sample and event the live run had is in the log or counted as dropped, and the
    live summary and replay report the same counts."""
    log = read_log(d.log)
    lost = live["log_dropped"]
    codes = ([e["code"] for e in live["events"]], [e[2] for e in log.events])
    assert again["log_dropped"] == lost, (again["log_dropped"], lost)
    assert len(log.samples) + lost["samples"] == live["ticks"], (len(log.samples), lost, codes)
    assert len(log.events) + lost["events"] == len(live["events"]) + live["events_omitted"], \
        (lost, live["events_omitted"], codes)
    assert again["events_omitted"] == max(0, len(log.events) - 1000)
    assert float(log.samples["u1"][-1]) == 0.0 and float(log.samples["u2"][-1]) == 0.0, \
        (log.samples["u1"][-3:], codes)


def held(d: Daemon, writer: int, resume: threading.Event) -> threading.Thread:
    """Hold the writer stopped (SIGSTOP) until resume is set, then let it go (SIGCONT)."""
    os.kill(writer, signal.SIGSTOP)

    def go():
        resume.wait(BOUND_S)
        os.kill(writer, signal.SIGCONT)

    th = threading.Thread(target=go, daemon=True)
    th.start()
    return th


# the writer held for seconds is slow, not failed (stall_s), and the way out may wait for it;
# a loaded machine may starve the loop of its 1 kHz: it skips the ticks it missed (counted)
# rather than catch up, whose lateness would grow to the watchdog's trip (what these tests
# judge is the log's losses; the command share's bound is held in tests/api)
HOLD = ("loop.rate_hz=1000", "loop.overrun=skip", "log.queue_mb=0.1", "log.stall_s=60",
        "safety.shutdown_s=60")


def test_a_scheduled_burst_against_a_held_writer_counts_every_loss_alike(tmp_path):
    """10,000 marks at one instant while the writer is held: each tick applies its share and
    the run completes (no trip; ticks a starved loop missed are skipped, counted); what the
    full queue drops is counted, said in the log (`mcap_dropped`), and the same in the live
    summary and replay; marks the run's end left unapplied are said too; the log ends with the
    0 V sample and the run's ending."""
    marks = "".join(f'[[commands]]\nat_s=1.0\nmethod="mark"\nparams={{note="m{i}"}}\n'
                    for i in range(BURST))
    cfg = tmp_path / "burst.toml"
    cfg.write_text(marks)
    d = Daemon(tmp_path, *HOLD, "rig.duration_s=10", config=str(cfg))  # room for a slow fill
    try:
        d.until_t(0.5)
        resume = threading.Event()
        held(d, d.writer(), resume)
        d.until_t(2.0)  # the burst under way,
        d.until_dropped()  # and the queue full: `rigd ctl status` says so while it lasts
        st = subprocess.run([*RIGD, "ctl", "status"], cwd=tmp_path, env=d.env, text=True,
                            capture_output=True, timeout=BOUND_S)
        resume.set()
        assert st.returncode == 0 and " events dropped: its queue was full)" in st.stdout, st
        rc = d.wait()
    finally:
        d.kill()
    live, log, codes = ended_dropping(d, rc)  # events too, unless the burst got through
    lost = live["log_dropped"]  # before the queue filled: a matter of the machine's load
    assert "completed" in codes and "api_closed" in codes[-2:]  # then at most the last report
    said = log.events[[i for i, c in enumerate(codes) if c == "mcap_dropped"][-1]][3]
    assert f"({lost['samples']} samples and {lost['events']} events in all" in said
    unapplied = [int(e[3].split()[0]) for e in log.events if e[2] == "schedule_unapplied"]
    assert codes.count("cmd_mark") + lost["events"] + sum(unapplied) >= BURST
    assert_losses_alike(d, live, replayed(d))


def test_an_api_burst_and_a_stop_against_a_held_writer_end_at_0_v(tmp_path):
    """10,000 marks over the API from two clients in batches, then `stop`, all while the
    writer is held: the stop is applied, the log ends with its 0 V sample and ending events,
    and every loss is counted alike live and in replay."""
    d = Daemon(tmp_path, *HOLD, "rig.duration_s=600", "api.rate_per_s=1000000")
    try:
        d.until_t(0.5)
        resume = threading.Event()
        held(d, d.writer(), resume)
        sent = [0, 0]

        def flood(k: int) -> None:  # batches of 32 marks; what the busy loop refused again
            with Client(d.socket, name=f"flood{k}", timeout_s=60.0) as c:
                while sent[k] < BURST // 2:
                    n = min(MAX_BATCH, BURST // 2 - sent[k])
                    batch = [{"jsonrpc": "2.0", "id": i, "method": "mark",
                              "params": {"note": f"c{k} {sent[k] + i}"}} for i in range(n)]
                    c.sock.sendall(json.dumps(batch).encode() + b"\n")
                    sent[k] += sum("result" in r for r in c._line())

        floods = [threading.Thread(target=flood, args=(k,), daemon=True) for k in range(2)]
        for th in floods:
            th.start()
        for th in floods:
            th.join(BOUND_S)
        assert sum(sent) == BURST
        d.until_dropped()
        with Client(d.socket, timeout_s=30.0) as c:
            c.call("stop", {"reason": "chaos"})
        threading.Timer(1.0, resume.set).start()  # the way out waits for the writer
        rc = d.wait()
    finally:
        d.kill()
    live, log, codes = ended_dropping(d, rc)
    assert "stopped" in live["stop_reason"]
    assert {"cmd_stop", "stopped"} <= set(codes) and "api_closed" in codes[-2:]  # reserved
    assert_losses_alike(d, live, replayed(d))


def ended_dropping(d: Daemon, rc: int) -> tuple[dict, Log, list[str]]:
    """A run against a held writer that ended by itself: no traceback, exit 0, samples dropped
    (the held writer filled the queue). Its summary, its log and the log's event codes."""
    no_traceback(d.stderr())
    try:
        live = d.summary()
    except ValueError:  # no summary: the stderr says why
        live = {}
    assert rc == 0, (d.stderr()[-2000:], {k: live.get(k) for k in (
        "late_ticks", "skipped_ticks", "lateness_us", "compute_us", "phases_us", "cpu_pct")})
    assert live["log_dropped"]["samples"] > 0, live["log_dropped"]
    log = read_log(d.log)
    return live, log, [e[2] for e in log.events]


def kill_at(d: Daemon, what: str, at_s: float | None) -> None:
    """At at_s after the spawn (None: the moment its log writer process appears, still
    importing): SIGKILL the daemon, its writer or both, or SIGINT the whole process group (a
    Ctrl-C)."""
    if at_s is None:
        d.writer()
    else:
        time.sleep(max(0.0, d.t0 + at_s - time.monotonic()))
    if what == "sigint":
        os.killpg(d.proc.pid, signal.SIGINT)
        return
    pids = {"daemon": [d.proc.pid], "writer": d.session(),
            "both": [d.proc.pid, *d.session()]}[what]
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


# seeded moments, one in each half second from the spawn to 3 s: start-up (imports, config,
# driver, the writer's start) and the 2 s run after it, wherever a loaded machine puts them
SEED = 22
MOMENTS = [(what, round(random.Random(SEED + i).uniform(0.5 * i, 0.5 * i + 0.5), 2))
           for i, what in enumerate(["both", "sigint", "writer", "daemon", "sigint", "writer"])]
MOMENTS += [(what, None) for what in ("daemon", "writer", "sigint")]  # as the writer starts


@pytest.mark.parametrize("what,at_s", MOMENTS,
                         ids=[f"{w}@{'writer-start' if a is None else f'{a}s'}"
                              for w, a in MOMENTS])
def test_a_kill_at_a_seeded_moment_leaves_a_readable_or_recoverable_log(tmp_path, what, at_s):
    """From start-up on: no traceback from the daemon, its writer or replay; a log with any
    bytes in it replays, or `rigd recover` makes one that does; a Ctrl-C ends the run at 0 V
    with a closed log."""
    d = Daemon(tmp_path, "rig.duration_s=2", "safety.shutdown_s=60")
    try:
        kill_at(d, what, at_s)
        rc = d.wait()
    finally:
        d.kill()
    no_traceback(d.stderr())
    if what == "sigint":
        d.out.seek(0)
        if not d.out.read().strip():  # before rigd's handlers: nothing began; one in the
            # interpreter's own start-up ends it by the signal, as it would any program
            assert rc in (0, -signal.SIGINT) and not d.log.exists(), d.stderr()
            return
        assert rc == 0, d.stderr()[-2000:]
        live = d.summary()
        if live["ticks"]:  # the loop ran: the log closed, ending at 0 V
            assert_losses_alike(d, live, replayed(d))
        return
    if not d.log.exists() or d.log.stat().st_size == 0:
        return  # killed before the writer's first byte: nothing to read
    p = rigd("replay", "--json", str(d.log), cwd=tmp_path)
    no_traceback(p.stderr)
    if p.returncode != 0:
        good = tmp_path / "good.mcap"
        r = rigd("recover", str(d.log), "-o", str(good), cwd=tmp_path)
        no_traceback(r.stderr)
        assert r.returncode == 0, (p.stderr, r.stderr)
        p = rigd("replay", "--json", str(good), cwd=tmp_path)
        no_traceback(p.stderr)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["ticks"] >= 0
