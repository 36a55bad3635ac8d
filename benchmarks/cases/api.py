"""The control endpoint's costs, side by side in one run (docs/operation.md, "Costs"):

    .venv/bin/python -m benchmarks api [--commands N] [--seconds S] [--rounds R] [--churn-only]

1. Command to effect: a client sends set_reference N times at random phases against a daemon on
   the wall clock (100 Hz and 1 kHz); the latency of each is from just before its send
   (time.time_ns) to the wall_ns of the first logged sample carrying it (the MCAP log, after
   the run), p50 and p99, beside one period + 1 ms (the target). The reply's round trip too.
2. The tick's extra cost with the endpoint idle. Under a shared machine's load a 0.3 us
   difference drowns in a 10 us tick, so it is counted, not timed: valgrind's instruction count
   (cachegrind, PYTHONHASHSEED=0) of the Table 3 loop at 1 kHz with a sink, for 5 and 15 s of
   rig time, without commands, with the idle hook alone, and with the hook and the tap (what an
   idle endpoint adds to the tick); the per-tick difference, and in us at the native run's ns
   per instruction. Beside it, timed: the same run on the virtual clock with [api] off and on
   (the server thread listening, no client), log on and off, best of R rounds. Target: <= 0.3
   us.
3. 1 kHz lateness p99 on the wall clock with no client, and with a client polling status at
   50 Hz, S seconds each, alternating for R rounds (the order swapped each round): at normal
   scheduling, where a shared machine's own noise may hide the client or swamp the figure,
   and at the lab's 1 kHz settings (SCHED_FIFO 80 and mlock, where permitted), where what is
   left is the daemon's own. Target: within 1.2x (a p99 under FLOOR_US read as FLOOR_US).
4. Connection churn: 1 kHz lateness p99 with no client, with the owner polling status at 50
   Hz, with the owner connecting, saying hello and closing in a loop, and with 50
   unauthenticated connections churning the TCP port and the page's (each closed and opened
   again in turn, never a hello or a request; as uid 65534 where this runs as root), side by
   side in one run, the same endpoint (Unix, TCP and page) in each, the cases alternating over
   R rounds; each client process at nice 19, as in the report that found the cost. Target:
   within 1.2x of no client.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from benchmarks import ROOT
from rigd.api.client import Client
from rigd.logs.parts import read_log

RIGD = [sys.executable, "-m", "rigd"]


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q / 100 * (len(xs) - 1))))]


class Daemon:
    def __init__(self, tmp: Path, sets: list[str], json_out: bool = False) -> None:
        self.xdg = Path(tempfile.mkdtemp(dir=tmp))
        os.chmod(self.xdg, 0o700)
        self.log = self.xdg / "run.mcap"
        env = {**os.environ, "XDG_RUNTIME_DIR": str(self.xdg)}
        argv = [*RIGD, "run", "--log", str(self.log), "--set", "loop.progress_s=0"]
        for s in sets:
            argv += ["--set", s]
        if json_out:
            argv.append("--json")
        self.proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.sock = self.xdg / "rigd" / f"{self.proc.pid}.sock"

    def ready(self, timeout_s: float = 60.0) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise SystemExit(f"daemon ended: {self.proc.stderr.read()[-500:]}")
            if self.sock.exists():
                try:
                    with Client(self.sock) as c:
                        if c.call("status")["sample"]:
                            return
                except OSError:
                    pass
            time.sleep(0.1)
        raise SystemExit(f"daemon not ready: {self.proc.stderr.read()[-500:]}")

    def finish(self, timeout_s: float = 120.0, stop: bool = True) -> dict | None:
        """The run's summary (--json); stop: end it now with SIGTERM, else wait for its end."""
        if stop and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        out, err = self.proc.communicate(timeout=timeout_s)
        return json.loads(out) if out.strip().startswith("{") else None


def latency(tmp: Path, rate_hz: float, n: int, sets: list[str]) -> dict:
    d = Daemon(tmp, ["loop.clock=wall", f"loop.rate_hz={rate_hz}", "open_loop.until_s=0",
                     "rig.duration_s=600", "api.rate_per_s=10000",
                     "log.queue_mb=200", *sets])  # a loaded machine's writer: no loss
    d.ready()
    period = 1.0 / rate_hz
    sent, rtt = [], []
    rng = random.Random(1)
    with Client(d.sock) as c:
        for k in range(n):
            time.sleep(period * (1 + rng.random()))  # a random phase against the ticks
            value = 10.0 + 0.001 * (k + 1)
            t0 = time.time_ns()
            c.call("set_reference", {"tank": 1, "signal": value})
            rtt.append((time.time_ns() - t0) * 1e-6)
            sent.append((value, t0))
    d.finish()
    log = read_log(d.log)
    yr, wall = log.samples["yr1"], log.samples["wall_ns"]
    lat = []
    import numpy as np

    for value, t0 in sent:
        idx = np.flatnonzero(yr == value)
        if len(idx):  # else its samples were dropped by a full log queue (counted below)
            lat.append((int(wall[idx[0]]) - t0) * 1e-6)
    return {"rate_hz": rate_hz, "n": len(lat), "lost": n - len(lat), "p50_ms": _pct(lat, 50),
            "p99_ms": _pct(lat, 99), "max_ms": max(lat), "target_ms": period * 1e3 + 1.0,
            "rtt_p50_ms": _pct(rtt, 50), "rtt_p99_ms": _pct(rtt, 99)}


IDLE = r"""
import json, sys, time
from rigd.config import load
from rigd.run import execute
log, rounds = sys.argv[1], int(sys.argv[2])
best = {}
for r in range(rounds):
    for on in ("false", "true"):
        for logged in ("true", "false"):
            cfg = load("config/paper-table3.toml", ["loop.rate_hz=1000", "rig.duration_s=50",
                       f"log.path='{log}-{r}-{on}-{logged}.mcap'", f"log.enabled={logged}",
                       f"api.enabled={on}", "loop.progress_s=0"])
            c0 = time.process_time()
            loop, res = execute(cfg, progress=False, handle_signals=False)
            cpu = time.process_time() - c0
            assert (loop.commands is not None) == (on == "true")
            ph = res.phases
            row = {"update_us": ph["update"].total_us / ph["update"].n,
                   "sink_us": ph["sink"].total_us / ph["sink"].n,
                   "cpu_us": cpu / res.ticks * 1e6}
            key = (on, logged)
            best[key] = {k: min(v, best.get(key, row)[k]) for k, v in row.items()}
print(json.dumps({f"{on},{logged}": v for (on, logged), v in best.items()}))
"""


def idle(tmp: Path, rounds: int) -> dict:
    """Best (least) per-tick figures over rounds, api off and on, log on and off: noise under
    load only ever adds, so the least is the cleanest measure of each."""
    env = {**os.environ, "XDG_RUNTIME_DIR": str(tmp)}
    p = subprocess.run([sys.executable, "-c", IDLE, str(tmp / "idle"), str(rounds)], cwd=ROOT,
                       env=env, capture_output=True, text=True, timeout=1800)
    if p.returncode:
        raise SystemExit(p.stderr[-2000:])
    return json.loads(p.stdout.strip().splitlines()[-1])


COUNT = r"""
import sys
from rigd import build
from rigd.config import load
from rigd.runtime.loop import Loop
from rigd.runtime.parts import LoopParts
mode, dur = sys.argv[1], float(sys.argv[2])
cfg = load("config/paper-table3.toml", ["loop.rate_hz=1000", f"rig.duration_s={dur}",
                                        "log.enabled=false"])
class Drop:  # a sink that takes the record, as the MCAP sink does
    def submit(self, rec): pass
    def event(self, *a): pass
drv = build.driver(cfg)
drv.open()
law = build.law(cfg)
parts = LoopParts(drv, law, build.references(cfg), build.clock(cfg), cfg.rig.duration_s, 1e-3,
                  build.tank_stats(cfg), [Drop()], supervisor=build.supervisor(cfg, law))
c = None
if mode != "off":
    from rigd.api.commands import Controls
    c = Controls(cfg, parts, build.model(cfg))
    if mode == "hook":
        parts.sinks.remove(c.tap)
Loop(parts, c).run()
"""


def instructions(tmp: Path) -> dict[str, float] | None:
    """Instructions per tick by mode (module docstring), or None without valgrind."""
    import re
    import shutil

    if shutil.which("valgrind") is None:
        return None
    env = {**os.environ, "PYTHONHASHSEED": "0", "XDG_RUNTIME_DIR": str(tmp)}
    out = {}
    for mode in ("off", "hook", "hook+tap"):
        ir = []
        for dur in (5, 15):
            p = subprocess.run(["valgrind", "--tool=cachegrind", "--cache-sim=no",
                                "--cachegrind-out-file=/dev/null", sys.executable, "-c", COUNT,
                                mode, str(dur)], cwd=ROOT, env=env, capture_output=True,
                               text=True, timeout=1800)
            ir.append(int(re.search(r"I\s+refs:\s+([\d,]+)", p.stderr).group(1)
                          .replace(",", "")))
        out[mode] = (ir[1] - ir[0]) / 10000.0  # 10 s of rig time at 1 kHz
    return out


def native_us_per_tick(tmp: Path, rounds: int) -> float:
    """The COUNT run without commands, natively: CPU time per tick (best of rounds, 5 vs 15 s
    differenced like the counts), to turn instructions into time."""
    import resource

    env = {**os.environ, "PYTHONHASHSEED": "0", "XDG_RUNTIME_DIR": str(tmp)}

    def cpu(dur: int) -> float:
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, "-c", COUNT, "off", str(dur)], cwd=ROOT, env=env,
                       check=True, capture_output=True, timeout=600)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        return (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)
    long, short = min(cpu(15) for _ in range(rounds)), min(cpu(5) for _ in range(rounds))
    return (long - short) / 10000.0 * 1e6


def poller(sock: Path, hz: float, stop: threading.Event, count: list[int],
           waits: list[int] | None = None) -> None:
    """status at hz on average, at random phases: a period that is a whole number of ticks
    would put every request at the same phase of the tick, all of them harmless or all
    harmful, as the run's start falls."""
    seen, rng = None, random.Random(len(waits or ()))
    try:
        with Client(sock) as c:
            while not stop.is_set():
                seen = c.call("status")["endpoint"].get("gate_waits")
                count[0] += 1
                time.sleep((0.5 + rng.random()) / hz)
    except OSError:
        pass  # the run ended under it
    if waits is not None and seen is not None:
        waits.append(seen)


SCHEDULING = (("normal", []),  # and the lab's 1 kHz settings (docs/realtime.md):
              ("SCHED_FIFO 80 + mlock", ["loop.priority=80", "loop.mlock=true"]))


FLOOR_US = 1.0  # a ratio of two p99s below a microsecond (the histogram's floor is 0.1 us) is
# a ratio of clock reads, not of lateness


def fifo_permitted() -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except OSError:
        return False
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


def lateness(tmp: Path, seconds: float, rounds: int, sets: list[str]) -> dict:
    """p99 lateness of 1 kHz wall-clock runs without and with a 50 Hz status poller, the two
    alternating (which goes first swaps each round, so a drift in the machine's load does not
    favour either)."""
    rows: dict[str, list[float]] = {"none": [], "status at 50 Hz": []}
    polls, waits = [], []
    for r in range(rounds):
        for case in (list(rows) if r % 2 == 0 else list(rows)[::-1]):
            d = Daemon(tmp, ["loop.clock=wall", "loop.rate_hz=1000", "open_loop.until_s=0",
                             f"rig.duration_s={seconds}", *sets], json_out=True)
            d.ready()
            stop, count = threading.Event(), [0]
            th = None
            if case != "none":
                th = threading.Thread(target=poller, args=(d.sock, 50.0, stop, count, waits))
                th.start()
            s = d.finish(timeout_s=seconds + 120, stop=False)
            stop.set()
            if th is not None:
                th.join(5)
                polls.append(count[0])
            rows[case].append(s["lateness_us"]["p99"])
    return {"rows": rows, "polls": polls, "gate_waits": waits}


CHURN = r"""
import json, os, socket, sys, time
os.nice(19)
kind, a, b = sys.argv[1], sys.argv[2], sys.argv[3]
n = done = 0
if kind == "owner":  # connect, hello, close, again
    hello = json.dumps({"jsonrpc": "2.0", "id": 1, "method": "hello",
                        "params": {"client": "churn"}}).encode() + b"\n"
    while True:
        s = socket.socket(socket.AF_UNIX)
        s.settimeout(5)
        try:
            s.connect(a)
            s.sendall(hello)
            s.recv(65536)
            done += 1
        except OSError:
            pass
        s.close()
else:  # 50 connections to the TCP port and the page's, each in turn closed and opened again
    ports, held = (int(a), int(b)), [None] * 50
    while True:
        i = n % 50
        if held[i] is not None:
            held[i].close()
        s = socket.socket()
        s.settimeout(1)
        try:
            s.connect(("127.0.0.1", ports[i % 2]))
            held[i] = s
        except OSError:
            s.close()
            held[i] = None
        n += 1
"""


def churner(kind: str, a: str, b: str = "0") -> subprocess.Popen:
    """CHURN's client: the owner's on the Unix socket, or uid 65534's (when root) on TCP."""
    who = (["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
           if kind != "owner" and os.getuid() == 0 else [])
    py = os.path.realpath(sys.executable)
    return subprocess.Popen([*who, py, "-I", "-c", CHURN, kind, a, b],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


CHURN_CASES = ("none", "owner polling status at 50 Hz", "owner connect/hello/close loop",
               "50 unauthenticated churning TCP + page")


def churn(tmp: Path, seconds: float, rounds: int, sets: list[str]) -> dict:
    """p99 lateness of 1 kHz wall-clock runs in each CHURN_CASES case, the order rotating each
    round (a drift in the machine's load favours none)."""
    tok = tmp / "churn-token"
    tok.write_text("churn-token-for-the-benchmark-0123\n")
    tok.chmod(0o600)
    rows: dict[str, list[float]] = {c: [] for c in CHURN_CASES}
    for r in range(rounds):
        order = CHURN_CASES[r % 4:] + CHURN_CASES[:r % 4]
        for case in order:
            d = Daemon(tmp, ["loop.clock=wall", "loop.rate_hz=1000", "open_loop.until_s=0",
                             f"rig.duration_s={seconds}", "api.tcp_port=0", "api.web_port=0",
                             f"api.token_file='{tok}'", *sets], json_out=True)
            d.ready()
            with Client(d.sock) as c:
                st = c.call("status")
            tcp, web = st["endpoint"]["tcp_port"], st["page"].split(":")[2].split("/")[0]
            stop, count, th, procs = threading.Event(), [0], None, []
            if case.startswith("owner polling"):
                th = threading.Thread(target=poller, args=(d.sock, 50.0, stop, count))
                th.start()
            elif case.startswith("owner connect"):
                procs.append(churner("owner", str(d.sock)))
            elif case != "none":
                procs.append(churner("tcp", str(tcp), web))
            s = d.finish(timeout_s=seconds + 120, stop=False)
            stop.set()
            for p in procs:
                p.kill()
                p.wait(10)
            if th is not None:
                th.join(5)
            rows[case].append(s["lateness_us"]["p99"])
    return rows


def print_churn(tmp: Path, seconds: float, rounds: int) -> None:
    for name, sets in SCHEDULING:
        print(f"\n## connection churn: 1 kHz lateness p99 [us], wall clock, {name} scheduling, "
              f"{seconds:g} s per run, {rounds} rounds (load {os.getloadavg()[0]:.2f})")
        if sets and not fifo_permitted():
            print("(not permitted here: needs root or CAP_SYS_NICE and CAP_IPC_LOCK)")
            continue
        print_p99s(churn(tmp, seconds, rounds, sets))


def print_p99s(rows: dict[str, list[float]]) -> None:
    """Each client's p99s, their median and its ratio to the run with no client."""
    base = statistics.median(rows["none"])
    print(f"| client | runs | median | ratio to none (p99s under {FLOOR_US:g} us read as "
          f"{FLOOR_US:g}) |")
    print("|---|---|---|---|")
    for case, xs in rows.items():
        print(f"| {case} | {', '.join(f'{x:.1f}' for x in xs)} | {statistics.median(xs):.1f} | "
              f"{max(statistics.median(xs), FLOOR_US) / max(base, FLOOR_US):.2f} |", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--commands", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=20.0, help="per lateness run")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--churn-only", action="store_true", help="only 4. (connection churn)")
    a = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="rigd-bench-api-"))
    os.chmod(tmp, 0o700)
    print(f"# benchmarks api: load {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    if a.churn_only:
        print_churn(tmp, a.seconds, a.rounds)
        return 0
    print("\n## command -> effect (set_reference; wall clock; sim driver)")
    print("| rate | scheduling | n | p50 [ms] | p99 [ms] | max [ms] | target [ms] | "
          "reply p50/p99 [ms] | not in the log |")
    print("|---|---|---|---|---|---|---|---|---|")
    for (name, sets), hz in itertools.product(SCHEDULING, (100.0, 1000.0)):
        if sets and not fifo_permitted():
            continue
        r = latency(tmp, hz, a.commands, sets)
        print(f"| {hz:g} Hz | {name} | {r['n']} | {r['p50_ms']:.2f} | {r['p99_ms']:.2f} | "
              f"{r['max_ms']:.2f} | {r['target_ms']:.2f} | {r['rtt_p50_ms']:.2f}/"
              f"{r['rtt_p99_ms']:.2f} | {r['lost']} |", flush=True)
    print("\n## the tick with the endpoint idle: instructions per tick (cachegrind)")
    ir = instructions(tmp)
    r = idle(tmp, a.rounds)
    ns_per_ir = native_us_per_tick(tmp, a.rounds) * 1e3 / ir["off"] if ir else None
    if ir is None:
        print("(no valgrind: apt-get install valgrind)")
    else:
        print(f"| mode | instructions/tick | added | added [us] at {ns_per_ir:.3f} ns each |")
        print("|---|---|---|---|")
        for mode, n in ir.items():
            print(f"| {mode} | {n:,.0f} | {n - ir['off']:+,.0f} | "
                  f"{(n - ir['off']) * ns_per_ir * 1e-3:+.3f} |")
    print(f"\n## the tick with the endpoint idle, timed (1 kHz Table 3, virtual clock, 50 s of rig "
          f"time a run; best of {a.rounds} rounds)")
    print("| log | per tick [us] | api off | api on (idle) | added |")
    print("|---|---|---|---|---|")
    for logged in ("true", "false"):
        off, on = r[f"false,{logged}"], r[f"true,{logged}"]
        for k in ("update_us", "sink_us", "cpu_us"):
            print(f"| {'on' if logged == 'true' else 'off'} | {k} | {off[k]:.3f} | {on[k]:.3f} "
                  f"| {on[k] - off[k]:+.3f} |")
    for name, sets in SCHEDULING:
        print(f"\n## 1 kHz lateness p99 [us], wall clock, {name} scheduling, {a.seconds:g} s "
              f"per run, {a.rounds} rounds (load {os.getloadavg()[0]:.2f})")
        if sets and not fifo_permitted():
            print("(not permitted here: needs root or CAP_SYS_NICE and CAP_IPC_LOCK)")
            continue
        r = lateness(tmp, a.seconds, a.rounds, sets)
        print_p99s(r["rows"])
        print(f"(status polls answered per run: {r['polls']}; the endpoint stepped aside for the "
              f"tick {r['gate_waits']} times)")
    print_churn(tmp, a.seconds, a.rounds)
    return 0
