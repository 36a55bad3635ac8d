"""Chaos on the links: the daemon (`rigd --config config/hil-*.toml --json`, a real process)
against `rigd emulate` (a real process) for each protocol, and the emulator SIGKILLed (the
device dies: its link vanishes) or SIGSTOPped (the device hangs: the link stays, nothing
answers) mid-run, past the step at 1 s with the pumps running. Each run is judged from the
daemon's exit code, stderr, JSON summary and MCAP log read back. tests/drivers/test_hil_chaos.py
asserts it; run this file to print the table (one run per case):

    .venv/bin/python -m tests.support.chaos_links

`bound_s` is the driver's link_fault_bound_s() (its timeout and retries: the time to raise the
fault and try safe_state) plus one loop period; `exit_s` is the wall time from the signal to
the daemon's exit, which also holds closing the log and the interpreter's exit.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

NAMES = ("serial", "modbus-tcp", "modbus-rtu", "can-slcan")
# signal -> (what it plays, the error code the driver must report)
ACTIONS = {"kill": (signal.SIGKILL, "connection"), "freeze": (signal.SIGSTOP, "timeout")}
EXIT_WAIT_S = 60.0  # a safety net for a hung daemon, not a timing figure


def bound_s(name: str, sets: list[str]) -> float:
    """The driver's own bound on detecting a dead link and trying safe_state, plus a period."""
    from rigd.config import load
    from rigd.drivers.emulators.process import hil_config

    cfg = load(hil_config(name), sets)
    return cfg.driver.link_fault_bound_s() + 1.0 / cfg.loop.rate_hz


def run_case(name: str, action: str, tmp: Path) -> dict:
    """One run: the emulator signalled with the pumps on; returns what was measured."""
    from rigd.drivers.emulators.process import EmulatorProcess, hil_config, private_sets, \
        rigd_args
    from rigd.logs.parts import read_log

    log_path = tmp / f"{name}-{action}.mcap"
    sets = private_sets(name, str(tmp)) + ["rig.duration_s=60", f'log.path="{log_path}"']
    cfg = hil_config(name)
    sig, code = ACTIONS[action]
    row: dict = {"case": f"{name} {action}", "expect_code": f"driver_{code}",
                 "bound_s": bound_s(name, sets)}
    with EmulatorProcess(cfg, sets) as emu:
        daemon = subprocess.Popen(rigd_args([], cfg, sets) + ["--json"], cwd=ROOT, text=True,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            if not emu.wait_for("pumps on", 30.0):
                raise RuntimeError(f"the pumps never came on:\n{emu.output}")
            time.sleep(0.3)
            os.kill(emu.proc.pid, sig)
            t_sig = time.monotonic()
            out, err = daemon.communicate(timeout=EXIT_WAIT_S)
            row["exit_s"] = time.monotonic() - t_sig
        finally:
            if daemon.poll() is None:
                daemon.kill()
                daemon.communicate()
            if action == "freeze":  # thaw it: its watchdog finds the commands stopped
                os.kill(emu.proc.pid, signal.SIGCONT)
                row["watchdog"] = emu.wait_for("watchdog:", 10.0)
    row.update(exit_code=daemon.returncode, stderr=err, traceback="Traceback" in err)
    try:
        row["summary"] = json.loads(out)
    except ValueError:
        row["summary"] = None
    log = read_log(log_path)
    s = log.samples
    errors = [e for e in log.events if e[1] == "error"]
    row.update(samples=len(s), log_closed=log.end is not None and log.end.get("closed") == "true",
               losses=log.losses(), last_error=errors[-1][2] if errors else None,
               last_u=[float(s["u1"][-1]), float(s["u2"][-1])] if len(s) else None,
               indexed_samples=_indexed_samples(log_path))
    return row


def _indexed_samples(path: Path) -> int:
    """Samples the mcap library's own indexed reader counts (the log's summary section)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {cid: ch.topic for cid, ch in summary.channels.items()}
    counts = summary.statistics.channel_message_counts
    return next((n for cid, n in counts.items() if topics[cid] == "/rig/sample"), 0)


def main() -> None:
    import tempfile

    print("| case | exit | exit_s (bound_s) | samples in the log | driver event | log |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for name in NAMES:
            for action in ACTIONS:
                r = run_case(name, action, Path(d))
                log = "closed" if r["log_closed"] and not r["losses"] else "; ".join(r["losses"])
                print(f"| {r['case']} | {r['exit_code']} | {r['exit_s']:.2f} "
                      f"({r['bound_s']:.2f}) | {r['samples']} | {r['last_error']} | {log} |",
                      flush=True)


if __name__ == "__main__":
    main()
