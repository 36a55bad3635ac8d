"""Benchmark of the rig drivers against their device emulators, on this machine.

Per driver: the read+write round trip of one tick (p50 / p99 over --n ticks), and the highest
loop rate from a ladder that the whole daemon loop (wall clock, skip policy) sustains for
--seconds with no late and no skipped tick. Baseline: the in-process sim driver (no I/O);
ratios are driver / baseline. Emulators of serial and Modbus run as `rigd emulate` child
processes (as in a HIL run); the CAN node shares this process (python-can's virtual bus).
`firmware` is the real sketch on simavr at its 115200 baud (config/hil-firmware.toml),
`firmware-500k` the same sketch built with BAUD=500000 (built here if needed).

    .venv/bin/python -m benchmarks drivers [--n 2000] [--seconds 2] [--only serial,can]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
import time

from benchmarks import ROOT
from rigd import build
from rigd.config import load
from rigd.drivers.emulators.process import EmulatorProcess, hil_config, private_sets
from rigd.run import execute

NAMES = ["sim", "serial", "firmware", "firmware-500k", "modbus-tcp", "modbus-rtu", "can"]
LADDER = [100, 150, 200, 300, 500, 1000, 2000, 5000, 10000, 20000]
FAST = ROOT / "build" / "firmware-500000"  # the sketch built with BAUD=500000
BASE = {"sim": "serial", "firmware-500k": "firmware"}  # row -> config/hil-BASE.toml
SETS = {"firmware-500k": [f'driver.emulator.firmware.elf="{FAST}/rigdaq.elf"',
                          "driver.baudrate=500000"]}


def build_fast_firmware() -> None:
    """The firmware-500k row's ELF (set-up builds only the 115200 one); make: if changed."""
    import subprocess

    subprocess.run(["make", "-C", str(ROOT / "tools" / "rigdaq"), "-s", "BAUD=500000",
                    f"OBJDIR={FAST}"], check=True, capture_output=True)


def config(name: str, link: list[str], *extra: str):
    """The HIL scenario of config/hil-NAME.toml on a private link (sim: hil-serial's plant on
    the sim driver; firmware-500k: hil-firmware's with the 500 kbaud build)."""
    base = BASE.get(name, name)
    cfg = load(hil_config(base),
               [*link, "log.enabled=false", "loop.progress_s=0", *SETS.get(name, []), *extra])
    if name == "sim":
        cfg = cfg.model_copy(update={"driver": cfg.driver.emulator.plant})
    return cfg


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def round_trip_us(cfg, n: int) -> tuple[float, float]:
    perf = time.perf_counter_ns
    out = []
    with build.driver(cfg) as drv:  # open; on exit safe_state, deactivate, close
        drv.activate()
        for k in range(n):
            t = k * 1e-3
            t0 = perf()
            drv.read(t)
            drv.write(t, [1.0, 1.0])
            out.append((perf() - t0) * 1e-3)
    return pct(out, 0.5), pct(out, 0.99)


def sustained(res) -> bool:
    """No overrun: no deadline missed by a whole period (skipped tick), at most 1 % of ticks
    late by more than half a period (scheduler noise on a shared 2-core machine)."""
    return not res.exit_code and not res.skipped_ticks and res.late_ticks <= 0.01 * res.ticks


def max_rate(name: str, link: list[str], seconds: float) -> tuple[float, str]:
    best, note = 0.0, ""
    for rate in LADDER:
        cfg = config(name, link, f"loop.rate_hz={rate}", f"rig.duration_s={seconds}",
                     'loop.overrun="skip"', 'loop.clock="wall"')
        for _ in range(2):  # a step fails only if it fails twice
            _, res = execute(cfg, progress=False, handle_signals=False)
            if sustained(res):
                break
        if not sustained(res):
            note = (f"{rate} Hz: {res.late_ticks}/{res.ticks} late, {res.skipped_ticks} "
                    "skipped" + (f", {res.stop_reason}" if res.exit_code else ""))
            break
        best = float(rate)
    return best, note


@contextlib.contextmanager
def emulator(name: str, link: list[str]):
    if name in ("sim", "can"):  # sim: no device; can: the driver starts the node in-process
        yield
        return
    with EmulatorProcess(hil_config(BASE.get(name, name)), [*link, *SETS.get(name, [])]):
        yield


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="ticks per round-trip measurement")
    ap.add_argument("--seconds", type=float, default=2.0, help="rig time per loop-rate step")
    ap.add_argument("--only", default=",".join(NAMES), help="comma-separated driver names")
    args = ap.parse_args(argv)
    rows = []
    names = args.only.split(",")
    if "firmware-500k" in names:
        build_fast_firmware()
    for name in names:
        with tempfile.TemporaryDirectory() as tmp:
            link = private_sets(BASE.get(name, name), tmp)
            with emulator(name, link):
                n = args.n if name != "modbus-rtu" else max(200, args.n // 10)
                p50, p99 = round_trip_us(config(name, link), n)
            with emulator(name, link):  # fresh plant for the loop runs
                rate, note = max_rate(name, link, args.seconds)
        rows.append((name, p50, p99, rate, note))
        print(f"# {name}: done", file=sys.stderr, flush=True)
    base = rows[0] if rows[0][0] == "sim" else None
    load1, load5, _ = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load average {load1:.2f} (1 min) {load5:.2f} "
          "(5 min): other processes share these cores, so rates and p99 are lower bounds")
    print("| driver | read+write p50 [us] | p99 [us] | p50 / sim | max loop rate, no overrun "
          "[Hz] | rate / sim | first failing step |")
    print("|---|---|---|---|---|---|---|")
    for name, p50, p99, rate, note in rows:
        r1 = f"{p50 / base[1]:.0f}x" if base else "-"
        r2 = f"{rate / base[3]:.3f}" if base and base[3] else "-"
        print(f"| {name} | {p50:.1f} | {p99:.1f} | {r1} | {rate:g} | {r2} | {note or 'none'} |")
    return 0

