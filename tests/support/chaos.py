"""Chaos: every way a run can be made to end badly, each as a real daemon process, judged from
outside (exit code, wall time, stderr) and from its MCAP log read back. tests/chaos/test_chaos.py
asserts each case; run this file for the table docs/safety.md shows:

    .venv/bin/python -m tests.support.chaos [--only NAME ...]

The misbehaving parts are real: a hostile driver plugin (tests/support/hostile_driver.py, installed
as `rigd_hostile` through a dist-info entry point on a temp path), signals sent to the daemon
at each phase, and the MCAP writer process stopped (SIGSTOP) or killed. The hostile driver
notes when it started misbehaving and every 0 V command it got (time.monotonic, as this tool
uses), so "fault -> 0 V" is measured at the driver. Adding a case is one CASES entry.

The table's last rows are the link cases of tests/support/chaos_links.py (an emulator process SIGKILLed
or SIGSTOPped under the daemon, per protocol), so that one command prints every case;
`--no-links` leaves them out. There the 0 V is the device's own watchdog (nothing reaches a
dead or hung device), so the time column is the one to the daemon's exit, against the driver's
own bound.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[2]

# the defaults of [safety] watchdog_s and shutdown_s and [log] stall_s (the config below
# leaves them be, so the same cases run against an older rigd)
WATCHDOG_S, SHUTDOWN_S, STALL_S, RATE_HZ = 1.0, 10.0, 2.0, 100.0
TICK_S = 1.0 / RATE_HZ
CLOSE_S = 2.0  # the service's last state (rigd.service.daemon.CLOSE_S)
WAY_OUT_S = 3 * WATCHDOG_S + CLOSE_S + SHUTDOWN_S  # rigd.run.way_out_s with these settings
CONFIG = f"""
[rig]
duration_s = 30.0
[loop]
rate_hz = {RATE_HZ}
clock = "wall"
[driver]
kind = "hostile"
"""


class Daemon:
    """One rigd process against the hostile driver, in its own session; what it left."""

    def __init__(self, work: Path, sets: tuple[str, ...], clock: str,
                 config: str = CONFIG) -> None:
        self.work, self.log, self.trace = work, work / "run.mcap", work / "trace.jsonl"
        cfg = work / "chaos.toml"
        cfg.write_text(config)
        cmd = [sys.executable, "-m", "rigd", "--config", str(cfg), "--json", "--log",
               str(self.log), "--set", f'driver.trace="{self.trace}"',
               "--set", f"loop.clock={clock}"]
        for s in sets:
            cmd += ["--set", s]
        env = self.env = {**os.environ, "PYTHONPATH": f"{work}:{ROOT}"}
        self.t_start = time.monotonic()
        # files, not pipes: the log writer inherits stderr, and a stopped one would hold a
        # pipe open after the daemon's exit
        self._out, self._err = open(work / "stdout", "w+"), open(work / "stderr", "w+")
        self.proc = subprocess.Popen(cmd, cwd=work, env=env, stdout=self._out,
                                     stderr=self._err, text=True, start_new_session=True)
        self.t_exit: float | None = None
        self.out = self.err = ""
        self.t_action: float | None = None  # when the case did its deed (signals, writer)
        self.t_last: float | None = None  # its last deed (a second signal), timed to the exit
        self.stopped_writer: int | None = None  # a writer this case stopped (SIGCONT after)
        self._waiter = threading.Thread(target=self._wait, daemon=True)
        self._waiter.start()

    def _wait(self) -> None:
        self.proc.wait()
        self.t_exit = time.monotonic()
        for f in (self._out, self._err):
            f.seek(0)
        self.out, self.err = self._out.read(), self._err.read()

    def alive(self) -> bool:
        return self.t_exit is None

    def notes(self) -> list[dict]:
        try:
            return [json.loads(x) for x in self.trace.read_text().splitlines() if x.strip()]
        except FileNotFoundError:
            return []

    def until(self, cond: Callable[[], bool], timeout_s: float = 60.0) -> None:
        t_end = time.monotonic() + timeout_s
        while not cond():
            if not self.alive() or time.monotonic() > t_end:
                raise RuntimeError(f"the daemon never got there (exit {self.proc.returncode}): "
                                   f"{(self.work / 'stderr').read_text()[-500:]}")
            time.sleep(0.02)

    def noted(self, what: str) -> bool:
        return any(n["what"] == what for n in self.notes())

    def samples(self) -> int:
        from rigd.logs.parts import read_log

        try:
            return len(read_log(self.log).samples)
        except Exception:  # noqa: BLE001 - the header may be half written
            return 0

    def writer(self) -> int:
        for task in Path(f"/proc/{self.proc.pid}/task").glob("*"):
            for kid in (task / "children").read_text().split():
                if "mcap_writer" in Path(f"/proc/{kid}/cmdline").read_text():
                    return int(kid)
        raise RuntimeError("no MCAP writer process")

    def signal(self, sig: int, group: bool = False) -> None:
        """sig to the daemon, or (group) to its process group, the log writer too: how a
        Ctrl-C or a closed terminal arrives."""
        if self.t_action is None:
            self.t_action = time.monotonic()
        (os.killpg if group else os.kill)(self.proc.pid, sig)

    def finish(self, timeout_s: float) -> bool:
        """Wait for the exit; False (and the process group killed) if it hangs."""
        self._waiter.join(timeout_s)
        if self._waiter.is_alive():
            os.killpg(self.proc.pid, signal.SIGKILL)
            self._waiter.join(30)
            return False
        return True


# ---- what a case does to the running daemon -----------------------------------------------
def running(d: Daemon, n: int = 100) -> None:
    """Wait until the log holds n samples (1 s at 100 Hz)."""
    d.until(lambda: d.samples() >= n)


def sig_mid_run(sig: int, group: bool = False) -> Callable[[Daemon], None]:
    def act(d: Daemon) -> None:
        running(d)
        d.signal(sig, group)
    return act


def hangup_then_stop(d: Daemon) -> None:
    """A closed terminal's SIGHUP to the group: a reload, the run goes on; then a SIGTERM."""
    running(d)
    os.killpg(d.proc.pid, signal.SIGHUP)
    time.sleep(1.0)
    if not d.alive():
        raise RuntimeError(f"SIGHUP ended the run (exit {d.proc.returncode})")
    d.signal(signal.SIGTERM)


def twice_in_block(d: Daemon) -> None:
    """Ctrl-C twice while the driver's read blocks (before the watchdog's bound)."""
    d.until(lambda: d.noted("fault"))
    d.signal(signal.SIGINT, group=True)
    time.sleep(0.2)
    d.t_last = time.monotonic()
    os.killpg(d.proc.pid, signal.SIGINT)


def sig_in_open(d: Daemon) -> None:
    d.until(lambda: d.noted("open"))
    time.sleep(0.3)  # well inside the 30 s open
    d.signal(signal.SIGTERM)


def second_sig_in_ramp(d: Daemon) -> None:
    running(d)
    d.signal(signal.SIGTERM)
    time.sleep(1.0)  # a second into a ramp of 1000 s
    d.t_action = d.t_last = time.monotonic()
    os.kill(d.proc.pid, signal.SIGTERM)


def second_sig_in_close(d: Daemon) -> None:
    """Stop the writer so the log's close waits, ask the daemon to stop, then press again."""
    running(d)
    w = d.writer()
    os.kill(w, signal.SIGSTOP)
    d.stopped_writer = w
    d.signal(signal.SIGTERM)
    time.sleep(0.5)
    d.t_last = time.monotonic()
    os.kill(d.proc.pid, signal.SIGTERM)


def stop_writer(d: Daemon) -> None:
    running(d)
    d.stopped_writer = d.writer()
    d.t_action = time.monotonic()
    os.kill(d.stopped_writer, signal.SIGSTOP)


def kill_writer(d: Daemon) -> None:
    running(d)
    w = d.writer()
    d.t_action = time.monotonic()
    os.kill(w, signal.SIGKILL)


@dataclass(frozen=True)
class Case:
    name: str
    sets: tuple[str, ...] = ()  # --set overrides (the hostile driver's mode, ...)
    act: Callable[[Daemon], None] | None = None  # None: the driver misbehaves by itself
    exit_code: int = 3
    event: str = ""  # an event code the run must have (in the log, or in the summary)
    zero_last: bool = True  # the log's last sample has the pumps at 0 V
    bound: str = "1 tick"  # the stated bound from the fault to 0 V
    bound_s: float = TICK_S
    clock: str = "wall"
    config: str = CONFIG  # the daemon's TOML (another driver: its own config)
    # run before the daemon starts, given the work dir (e.g. an emulator for a real protocol's
    # driver); what it returns (processes) is killed when the case is over
    before: Callable[[Path], list[subprocess.Popen]] | None = None
    summary: bool = True  # the daemon prints its summary (not on the watchdog's last resort)
    log_reader: str = "rigd"  # "mcap": also through the mcap package's own indexed reader
    sealed: str | None = "daemon"  # who closed the log: the daemon, its writer (let go of
    # after the daemon's end: log_unclosed), or nobody (cut short)
    note: str = ""


def mode(m: str, *more: str) -> tuple[str, ...]:
    return (f'driver.mode="{m}"', *more)


WD = f"watchdog_s + 1 tick ({WATCHDOG_S + TICK_S:g} s)"
NEXT = "the next tick"  # a stop is taken at the top of the next tick, which sends 0 V
CASES = [
    Case("driver raises KeyError in read", mode("raise"), event="driver_exception",
         log_reader="mcap"),
    Case("driver read blocks forever", mode("block_read"), event="driver_timeout", bound=WD,
         bound_s=WATCHDOG_S + TICK_S),
    Case("driver read blocks forever, virtual clock", mode("block_read"),
         event="driver_timeout", bound=WD, bound_s=WATCHDOG_S + TICK_S, clock="virtual"),
    Case("driver write blocks forever", mode("block_write"), event="driver_timeout", bound=WD,
         bound_s=WATCHDOG_S + TICK_S),
    Case("driver read blocks, watchdog signal masked", mode("block_masked"),
         event="driver_timeout", bound=WD, bound_s=WATCHDOG_S + TICK_S, summary=False,
         note="the watchdog's last resort: sinks closed, exit 3, no summary"),
    Case("driver read and safe_state block", mode("block_safe"), event="safe_state_failed",
         zero_last=False, bound="unreachable", bound_s=float("inf"),
         note="pumps cannot be reached: no 0 V sample, the event says so"),
    Case("driver read returns None", mode("none"), event="driver_contract"),
    Case("driver read returns too few levels", mode("short"), event="driver_contract"),
    Case("driver read returns str levels", mode("wrong_type"), event="driver_contract"),
    Case("driver read returns a NaN time", mode("nan_time"), event="driver_contract"),
    Case("driver read's time runs backwards", mode("backwards"), event="driver_contract"),
    Case("driver close blocks on the way out", mode("slow_close", "rig.duration_s=1.5"),
         exit_code=0, event="driver_close_failed", bound="0 V at the run's last tick",
         bound_s=float("inf"), note="close abandoned after watchdog_s"),
    Case("SIGTERM during a slow driver open", ("driver.open_s=30",), sig_in_open, exit_code=0,
         event="stopped", zero_last=False, bound="no tick run", bound_s=float("inf"),
         note="driver closed; the log holds the config and the stop"),
    Case("SIGINT (Ctrl-C, to the group) mid-run", (), sig_mid_run(signal.SIGINT, True),
         exit_code=0, event="stopped", log_reader="mcap", bound=NEXT, bound_s=2 * TICK_S),
    Case("SIGHUP (terminal closed, to the group) mid-run", (), hangup_then_stop, exit_code=0,
         event="reloaded", bound=f"{NEXT} after a SIGTERM 1 s later", bound_s=2 * TICK_S,
         note="a reload, not a stop: the run goes on"),
    Case("SIGQUIT mid-run", (), sig_mid_run(signal.SIGQUIT), exit_code=0, event="stopped",
         bound=NEXT, bound_s=2 * TICK_S),
    Case("Ctrl-C twice while read blocks", mode("block_read"), twice_in_block, exit_code=0,
         event="stopped", bound="at the 2nd signal", bound_s=float("inf"),
         note="the 2nd stops the stuck loop before the watchdog's bound"),
    Case("second SIGTERM during a 60 s ramp", ("safety.ramp_down_s=60",),
         second_sig_in_ramp, exit_code=0, event="ramp_down", bound=f"{NEXT} after the 2nd",
         bound_s=2 * TICK_S),
    Case("second SIGTERM while the log closes", (), second_sig_in_close, exit_code=0,
         event="mcap_abandoned", zero_last=False, bound="exit at once", bound_s=float("inf"),
         note="writer stopped, so the close waits; the 2nd signal abandons it"),
    Case("log writer stopped (SIGSTOP) mid-run", (), stop_writer, exit_code=4,
         event="safety_log_failed", zero_last=False,
         bound="the 64 KiB pipe fills (~3 s here), then stall_s", bound_s=float("inf"),
         sealed="writer", note="the log ends where the writer stopped; 0 V reached the pumps"),
    Case("log writer killed mid-run", (), kill_writer, exit_code=4, event="mcap_lost",
         zero_last=False, bound="64 ticks + 1 s", bound_s=64 * TICK_S + 1.0, sealed=None,
         note="the log ends where the writer died; 0 V reached the pumps"),
]


@dataclass
class Outcome:
    case: Case
    exit_code: int | None
    hung: bool
    traceback: bool
    stderr: str
    summary: dict | None
    events: list[str]  # the run's event codes (the summary's; the log's without a summary)
    log_events: list[str]
    samples: int | None  # in the log, read back
    last_u: list[float] | None  # the last logged sample's pump voltages
    sealed: str | None  # "daemon", "writer" (log_unclosed) or None (cut short, or no log)
    mcap: dict | None  # the mcap package's own reader, where asked
    to_zero_s: float | None  # fault (or the case's deed) -> first 0 V at the driver
    to_exit_s: float | None  # fault (or the case's last deed) -> the daemon's exit
    lost: int | None  # ticks run - samples in the log
    replay: tuple | None  # (stop_reason, exit_code) as `rigd replay` rebuilds them
    zeroed: bool = False  # the driver was sent 0 V at some point
    driver_closed: bool = False
    log_bytes: int = 0


def install_plugin(where: Path) -> None:
    """tests/support/hostile_driver.py as the installed-style distribution rigd_hostile."""
    shutil.copy(ROOT / "tests" / "support" / "hostile_driver.py", where / "rigd_hostile.py")
    dist = where / "rigd_hostile-0.1.dist-info"
    dist.mkdir(exist_ok=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: rigd-hostile\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[rigd.drivers]\nhostile = rigd_hostile:HostileDriver\n")


def run_case(case: Case, work: Path) -> Outcome:
    """Run one case in `work` (a fresh directory) and judge it."""
    from rigd.logs.parts import read_log

    work.mkdir(parents=True, exist_ok=True)
    install_plugin(work)
    helpers = case.before(work) if case.before is not None else []
    d = Daemon(work, case.sets, case.clock, case.config)
    try:
        if case.act is not None:
            case.act(d)
        ok = d.finish(120.0 + WAY_OUT_S)
    finally:
        if d.alive():
            os.killpg(d.proc.pid, signal.SIGKILL)
        for h in helpers:
            if h.poll() is None:
                h.kill()
                h.wait(30)
        if d.stopped_writer is not None:  # let it seal the file, then read it
            try:
                os.kill(d.stopped_writer, signal.SIGCONT)
            except ProcessLookupError:
                pass
    notes = d.notes()
    faults = [n["t"] for n in notes if n["what"] == "fault"]
    t_fault = faults[0] if faults else d.t_action
    zeros = [n["t"] for n in notes if n["what"] == "zero" and t_fault is not None
             and n["t"] >= t_fault]
    summary = None
    if d.out.strip():
        try:
            summary = json.loads(d.out)
        except ValueError:
            summary = None
    log = None
    for _ in range(100):  # a writer let go of (SIGCONT) seals the file on its own
        try:
            log = read_log(d.log)
            if log.end is not None or d.stopped_writer is None:
                break
        except Exception:  # noqa: BLE001 - absent, or not sealed yet
            log = None
        time.sleep(0.1)
    log_events = [e[2] for e in log.events] if log is not None else []
    s = log.samples if log is not None else None
    n = len(s) if s is not None else None
    last_u = None
    if n:
        names = [f for f in s.dtype.names if f.startswith("u") and f[1:].isdigit()]
        last_u = [float(s[f][-1]) for f in names]
    mcap = None
    if case.log_reader == "mcap" and log is not None:
        from .fault_matrix import mcap_view

        mcap = mcap_view(d.log)
    events = [e["code"] for e in summary["events"]] if summary else log_events
    replay = None
    if log is not None:  # `rigd replay`, as a user runs it (the plugin on its path)
        p = subprocess.run([sys.executable, "-m", "rigd", "replay", str(d.log), "--json"],
                           cwd=work, env=d.env, capture_output=True, text=True, timeout=120)
        if p.stdout.strip():
            rep = json.loads(p.stdout)
            replay = (rep["stop_reason"], rep["exit_code"])
    ticks = summary["ticks"] if summary else None
    return Outcome(
        case=case, exit_code=d.proc.returncode, hung=not ok,
        traceback="Traceback" in d.err, stderr=d.err, summary=summary, events=events,
        log_events=log_events, samples=n, last_u=last_u,
        sealed=None if log is None or log.end is None else
        "daemon" if log.end.get("closed") == "true" else "writer", mcap=mcap,
        to_zero_s=(zeros[0] - t_fault) if zeros else None,
        to_exit_s=(d.t_exit - (d.t_last or t_fault)) if t_fault is not None and d.t_exit
        else None,
        lost=(ticks - n) if ticks is not None and n is not None else None, replay=replay,
        driver_closed=any(x["what"] == "closed" for x in notes),
        zeroed=any(x["what"] == "zero" for x in notes),
        log_bytes=d.log.stat().st_size if d.log.exists() else 0)


def table(outcomes: list[Outcome]) -> str:
    rows = ["| case | exit | event | fault -> 0 V [s] (bound) | -> exit [s] | samples lost "
            "| note |", "|---|---|---|---|---|---|---|"]
    f = (lambda v: "-" if v is None else f"{v:.3f}")
    for o in outcomes:
        c = o.case
        lost = "-" if o.lost is None else str(o.lost)
        exit_ = "HUNG" if o.hung else str(o.exit_code)
        rows.append(f"| {c.name} | {exit_} | {c.event} | {f(o.to_zero_s)} ({c.bound}) | "
                    f"{f(o.to_exit_s)} | {lost} | {c.note} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="case names (substrings) to run")
    ap.add_argument("--no-links", action="store_true",
                    help="leave out the emulator cases (tests/support/chaos_links.py)")
    args = ap.parse_args(argv)
    cases = [c for c in CASES if not args.only or any(o in c.name for o in args.only)]
    out, links = [], []
    with tempfile.TemporaryDirectory(prefix="rigd-chaos-") as tmp:
        for i, c in enumerate(cases):
            out.append(run_case(c, Path(tmp) / f"case{i}"))
        if not args.no_links:
            links = link_rows(Path(tmp), args.only)
    la = os.getloadavg()
    print(f"watchdog_s {WATCHDOG_S:g} s, shutdown_s {SHUTDOWN_S:g} s, log.stall_s {STALL_S:g} s, "
          f"{RATE_HZ:g} Hz wall clock; load {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}\n")
    print("\n".join([table(out), *links]))
    return 0


def link_rows(tmp: Path, only: list[str] | None) -> list[str]:
    """tests/support/chaos_links.py's cases as rows of the table: the daemon's exit against the driver's
    bound, the samples lost (ticks run - samples in the log)."""
    from . import chaos_links as links
    what = {"kill": "SIGKILLed", "freeze": "SIGSTOPped"}
    rows = []
    for name in links.NAMES:
        for action in links.ACTIONS:
            label = f"{name} emulator {what[action]} mid-run"
            if only and not any(o in label for o in only):
                continue
            r = links.run_case(name, action, tmp)
            s = r["summary"]
            lost = "-" if s is None else str(s["ticks"] - r["samples"])
            note = ("the device is gone with its link" if action == "kill" else
                    "thawed, the device's watchdog " + ("zeroed the pumps" if r.get("watchdog")
                                                        else "did NOT zero the pumps"))
            rows.append(f"| {label} | {r['exit_code']} | {r['last_error']} | - | "
                        f"{r['exit_s']:.3f} ({r['bound_s']:.2f}) | {lost} | {note} |")
    return rows


if __name__ == "__main__":
    raise SystemExit(main())
