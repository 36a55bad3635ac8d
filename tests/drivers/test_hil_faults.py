"""Link faults end to end, per driver: the daemon's run path (rigd.run.execute, as the CLI
calls it) against the device emulator over the real protocol stack, the fault injected by the
emulator. Each must end with an error event, exit code 3 and the pumps at 0 V (commanded by
the daemon where the link still carries it, else by the device's own watchdog). Device absent
at start and SIGKILL of the daemon go through the real CLI processes, the SIGKILL against the
real serial firmware too (its faults of the wire: tests/drivers/test_firmware.py)."""

from __future__ import annotations

import gc
import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from rigd.drivers.emulators import make
from rigd.drivers.emulators.config import FAULT_MODES, FaultMode
from rigd.drivers.emulators.process import EmulatorProcess, hil_config, private_sets, rigd_args
from rigd.config import ConfigError, load
from rigd.errors import EXIT_DRIVER, EXIT_OK
from rigd.run import execute

ROOT = Path(__file__).resolve().parents[2]


def _sets(name: str, tmp: Path, *extra: str) -> list[str]:
    return private_sets(name, str(tmp)) + list(extra)  # can: the test plays the node itself


def cfg_for(name: str, tmp: Path, *extra: str):
    return load(hil_config(name), _sets(name, tmp, "log.enabled=false", "rig.duration_s=4.0",
                                        *extra))


def run_with_fault(name: str, tmp: Path, mode: str, after_s: float = 1.2, *extra: str):
    """The HIL scenario with a fault from after_s (past the step at 1 s: pumps running)."""
    cfg = cfg_for(name, tmp, f'emulator.fault.mode="{mode}"',
                  f"emulator.fault.after_s={after_s}", "emulator.watchdog_s=0.3",
                  *extra)
    lines: list[str] = []
    emu = make(cfg.driver, cfg.rig.tanks, log=lines.append, emulator=cfg.emulator)
    # the test process's heap (pytest's, every earlier test's) frozen out of collection, as a
    # daemon's is rigd's alone: the run's start-up collection holds the GIL, and over ~100 k
    # objects on a loaded machine it starved the in-process CAN node's frames past
    # driver.timeout_s before tick 1 (a link fault at start, not the one injected)
    gc.collect()
    gc.freeze()
    emu.start()
    try:
        _, res = execute(cfg, progress=False, handle_signals=False)
        deadline = time.monotonic() + cfg.emulator.watchdog_s + 1.0
        while any(emu.rig.pumps) and time.monotonic() < deadline:
            time.sleep(0.02)  # the watchdog is the last line of defence
    finally:
        emu.stop()
    return res, emu.rig, lines


# (driver, fault, error code, who zeroes the pumps: the daemon over the link, or the watchdog)
CASES = [
    ("serial", "silent", "timeout", "watchdog"),
    ("serial", "garbage", "protocol", "watchdog"),
    ("serial", "bad_checksum", "protocol", "host"),
    ("serial", "error", "protocol", "watchdog"),
    ("serial", "lost", "connection", "watchdog"),
    ("modbus-tcp", "silent", "timeout", "watchdog"),
    ("modbus-tcp", "exception", "protocol", "watchdog"),
    ("modbus-tcp", "lost", "connection", "watchdog"),
    # junk on the wire after the request was served: the 0 V write got through too
    ("modbus-tcp", "garbage", "protocol", "host"),
    ("modbus-tcp", "burst", "protocol", "host"),  # retries = 0: one bad reply is a fault
    ("modbus-rtu", "silent", "timeout", "watchdog"),
    ("modbus-rtu", "exception", "protocol", "watchdog"),
    ("modbus-rtu", "lost", "connection", "watchdog"),
    ("modbus-rtu", "garbage", "protocol", "host"),
    ("modbus-rtu", "burst", "protocol", "host"),
    ("modbus-rtu", "bad_checksum", "protocol", "host"),
    ("can", "silent", "timeout", "host"),
    ("can", "malformed", "protocol", "host"),
    ("can", "lost", "timeout", "watchdog"),
    ("can", "garbage", "protocol", "host"),  # a junk sensor frame is malformed (or range)
    ("can", "burst", "protocol", "host"),
]
SURVIVED = {("serial", "burst"), ("modbus-tcp", "burst"), ("modbus-rtu", "burst")}  # below


@pytest.mark.parametrize("name,mode,code,zeroed_by", CASES,
                         ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_fault_mid_run_ends_in_exit_3_and_pumps_off(name, mode, code, zeroed_by, tmp_path):
    res, rig, lines = run_with_fault(name, tmp_path, mode)
    assert res.exit_code == EXIT_DRIVER, res.stop_reason
    errors = [e for e in res.events if e.severity == "error"]
    assert errors and errors[-1].code == f"driver_{code}", res.events
    assert 1.1 < res.rig_time_s < 3.0, res.rig_time_s  # it ended at the fault, not at the end
    assert rig.pumps == [0.0, 0.0]
    log = "\n".join(lines)
    assert rig.commands > 50 and "-> [0.000, 0.000]" not in log.split("first command")[0], log
    assert rig.zeroed_by == zeroed_by, log  # host: the daemon's safe_state() got through
    if zeroed_by == "watchdog":
        assert rig.trips >= 1 and "watchdog: no command" in log, log


def test_serial_resynchronises_after_a_burst_of_garbage(tmp_path):
    res, rig, lines = run_with_fault("serial", tmp_path, "burst", 0.3, "rig.duration_s=1.5")
    assert res.exit_code == EXIT_OK, res.stop_reason
    assert any("burst" in line for line in lines)
    assert rig.zeroed_by == "host" and rig.pumps == [0.0, 0.0]


@pytest.mark.parametrize("name", ["modbus-tcp", "modbus-rtu"])
def test_modbus_with_a_retry_rides_out_a_burst_of_junk(name, tmp_path):
    """One reply replaced by junk: with retries = 1 the re-sent request is answered."""
    cfg = cfg_for(name, tmp_path, 'emulator.fault.mode="burst"',
                  "emulator.fault.after_s=0.3", "rig.duration_s=1.5", "driver.retries=1")
    lines: list[str] = []
    emu = make(cfg.driver, cfg.rig.tanks, log=lines.append, emulator=cfg.emulator)
    emu.start()
    try:
        loop, res = execute(cfg, progress=False, handle_signals=False)
    finally:
        emu.stop()
    assert res.exit_code == EXIT_OK, res.stop_reason
    assert any("one reply replaced by junk" in line for line in lines), lines
    assert loop.driver.resyncs == 1  # the junk was met, and recovered from by one re-send
    assert emu.rig.zeroed_by == "host" and emu.rig.pumps == [0.0, 0.0]


def test_every_fault_a_protocol_accepts_is_injected_and_tested():
    """No accepted mode is a silent no-op: each pair of FAULT_MODES has a case above that
    shows its effect on the daemon (the firmware's: tests/drivers/test_firmware.py)."""
    listed = {(p, m) for p, modes in FAULT_MODES.items() for m in modes if p != "firmware"}
    tested = {(c[0], c[1]) for c in CASES} | SURVIVED
    assert listed == tested


REFUSED = [(p, m) for p, modes in FAULT_MODES.items() for m in FaultMode.__args__
           if m != "none" and m not in modes]


@pytest.mark.parametrize("name,mode", REFUSED, ids=[f"{p}-{m}" for p, m in REFUSED])
def test_a_fault_the_protocol_cannot_inject_is_a_config_error(name, mode, tmp_path):
    with pytest.raises(ConfigError) as err:
        cfg_for(name, tmp_path, f'emulator.fault.mode="{mode}"')
    supported = ", ".join(FAULT_MODES[name])
    assert (f"emulator.fault.mode: {mode!r}: a {name} device cannot inject it; "
            f"{name} supports: none, {supported}") in str(err.value)


def test_rigd_emulate_refuses_such_a_fault_before_publishing(tmp_path):
    sets = private_sets("serial", str(tmp_path)) + ['emulator.fault.mode="exception"']
    out = subprocess.run(rigd_args(["emulate"], hil_config("serial"), sets), timeout=60,
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 2 and "serial supports: none, silent" in out.stderr, out.stderr
    assert list(tmp_path.iterdir()) == []  # no pty published, no lock taken


@pytest.mark.parametrize("name", ["serial", "modbus-tcp", "modbus-rtu", "can", "can-slcan"])
def test_device_absent_at_start(name, tmp_path):
    """No device: a clear error naming the link, exit 3, no tick recorded."""
    sets = _sets(name, tmp_path, f'log.dir="{tmp_path}/logs"')
    out = subprocess.run(rigd_args([], hil_config(name), sets) + ["--json"],
                         capture_output=True, text=True, timeout=30, cwd=ROOT)
    assert out.returncode == EXIT_DRIVER, out.stderr
    s = json.loads(out.stdout)
    assert s["ticks"] == 0 and s["events"][-1]["code"] == "driver_connection"
    where = {"serial": "daq", "modbus-tcp": "127.0.0.1", "modbus-rtu": "rtu", "can": "0x101",
             "can-slcan": "slcan"}
    assert where[name] in out.stderr and "at start" in out.stderr, out.stderr
    from mcap.reader import make_reader

    for log in (tmp_path / "logs").glob("*.mcap"):  # the log may hold the event, no samples
        with open(log, "rb") as f:
            topics = [ch.topic for _, ch, _ in make_reader(f).iter_messages()]
        assert "/rig/sample" not in topics, topics


@pytest.mark.parametrize("name", ["serial", "firmware", "modbus-tcp", "modbus-rtu",
                                  "can-slcan"])
def test_emulator_watchdog_zeroes_pumps_when_daemon_is_killed(name, tmp_path, request):
    if name == "firmware":  # the real sketch on simavr: its own watchdog, on its own clock
        request.getfixturevalue("firmware_build")
    cfg = hil_config(name)
    sets = private_sets(name, str(tmp_path)) + ["log.enabled=false", "rig.duration_s=60"]
    with EmulatorProcess(cfg, sets) as emu:
        daemon = subprocess.Popen(rigd_args([], cfg, sets), stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL, cwd=ROOT)
        try:
            assert emu.wait_for("pumps on", 20.0), emu.output  # past the step at 1 s
            time.sleep(0.3)
            os.kill(daemon.pid, signal.SIGKILL)
            daemon.wait(10)
            line = emu.wait_for("watchdog:", 10.0)  # 0.5 s after the kill; generous
        finally:
            if daemon.poll() is None:
                os.kill(daemon.pid, signal.SIGKILL)
                daemon.wait(10)
    assert line is not None, emu.output
    before = line.split("pumps [")[1].split("]")[0]
    assert any(float(v) > 0.0 for v in before.split(",")), line  # they were running
    assert line.endswith("-> [0.000, 0.000] V"), line
    if name == "firmware":  # seen on the MCU: its registers, timed by its cycle count
        quiet = float(re.search(r"firmware ([0-9.]+) s after the host's last byte",
                                line).group(1))
        tick = 1.0 / load(cfg).loop.rate_hz
        assert 0.5 - tick <= quiet <= 0.5 + tick + 0.001, line  # 1 ms: the emulator's step
        assert "OCR1A 0, OCR1B 0" in line and "L LED on" in line, line


def test_can_node_watchdog_zeroes_pumps_when_commands_stop(tmp_path):
    """The CAN node's watchdog (in-process: a virtual bus cannot outlive the daemon's process,
    so the daemon's death is played by a driver that stops sending)."""
    from rigd.drivers.can.driver import CanDriver

    cfg = cfg_for("can", tmp_path)
    lines: list[str] = []
    node = make(cfg.driver, 2, log=lines.append, emulator=cfg.emulator)
    node.start()
    drv = CanDriver(cfg.driver, 2)
    try:
        drv.open()
        drv.activate()
        for _ in range(5):
            drv.write(0.0, [6.0, 3.0])
            time.sleep(0.01)
        assert node.rig.pumps == pytest.approx([6.0, 3.0], abs=1e-3)
        deadline = time.monotonic() + 2.0
        while node.rig.trips == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        drv.close()
        node.stop()
    assert node.rig.trips == 1 and node.rig.zeroed_by == "watchdog", lines
    assert node.rig.pumps == [0.0, 0.0]
    assert any("[6.000, 3.000] V -> [0.000, 0.000] V" in line for line in lines), lines
