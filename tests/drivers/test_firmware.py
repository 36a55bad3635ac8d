"""The real serial DAQ firmware (tools/rigdaq, compiled) on simavr, as real processes: `rigd
emulate --config config/hil-firmware.toml` and the daemon or a pyserial client on its pty.
What only the firmware can show: its registers (OCR1A/OCR1B set by W), its 12-bit output
range, and the daemon's fault paths when the wire itself goes mute, noisy or corrupt, or the
cable is pulled. The HIL scenario's tracking is tests/drivers/test_hil_drivers.py[firmware]; the
SIGKILLed daemon (the firmware's watchdog zeroes OCR1A/OCR1B within 0.5 s plus a tick of the
host's last byte, on the MCU's own clock, so machine load cannot move it),
tests/drivers/test_hil_faults.py[firmware]; the protocol's rules, tests/drivers/test_protocol.py[firmware].
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

from rigd.drivers.emulators.process import EmulatorProcess, hil_config, private_sets, rigd_args
from rigd.drivers.serial import protocol
from rigd.errors import EXIT_DRIVER, EXIT_OK, EXIT_USAGE
from support.procs import reaped, stop

ROOT = Path(__file__).resolve().parents[2]
CFG = hil_config("firmware")
pytestmark = pytest.mark.usefixtures("firmware_build")


def sets_for(tmp: Path, *extra: str) -> list[str]:
    return private_sets("firmware", str(tmp)) + ["log.enabled=false", *extra]


def daemon(sets: list[str], timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(rigd_args([], CFG, sets) + ["--json"], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def test_w_counts_land_in_ocr1a_ocr1b_and_reach_the_pumps(tmp_path):
    import serial

    sets = sets_for(tmp_path)
    with EmulatorProcess(CFG, sets) as emu:
        port = sets[0].split("=", 1)[1].strip('"')
        with serial.serial_for_url(port, baudrate=115200, timeout=2.0) as ser:
            ser.write(protocol.encode("W", 1, 4096, 0))  # past the 12-bit PWM: refused
            assert protocol.decode(ser.read_until(b"\n")) == ["E", "1", "ARG"]
            ser.write(protocol.encode("W", 2, 2048, 1000))
            assert protocol.decode(ser.read_until(b"\n"))[:2] == ["A", "2"]
            line = emu.wait_for("pumps on", 10.0)
    # 2048 / 4095 of 5 V through the x2.4 amplifier: 6.001 V; 1000 counts: 2.930 V
    assert line and "pumps on [6.001, 2.930] V (OCR1A 2048, OCR1B 1000, ICR1 4095)" in line, \
        emu.output


# (fault on the wire, the daemon's error, who zeroes the pumps): the host's safe-state W still
# reaches the firmware while only the device's bytes are garbled; a pulled cable leaves it to
# the firmware's watchdog
CASES = [("silent", "timeout", "host"), ("garbage", "protocol", "host"),
         ("bad_checksum", "protocol", "host"), ("lost", "connection", "watchdog")]


@pytest.mark.parametrize("mode,code,zeroed_by", CASES, ids=[c[0] for c in CASES])
def test_link_fault_ends_in_exit_3_and_pumps_off(tmp_path, mode, code, zeroed_by):
    # the fault comes 1.5 s of MCU time after the host's first bytes; a loaded machine's
    # simavr runs behind the wall clock, so the run leaves it room (it ends at the fault)
    sets = sets_for(tmp_path, "rig.duration_s=20.0", f'emulator.fault.mode="{mode}"',
                    "emulator.fault.after_s=1.5")
    with EmulatorProcess(CFG, sets) as emu:
        out = daemon(sets)
        if zeroed_by == "watchdog":
            assert emu.wait_for("watchdog:", 10.0), emu.output
    assert out.returncode == EXIT_DRIVER, out.stderr
    s = json.loads(out.stdout)
    errors = [e for e in s["events"] if e["severity"] == "error"]
    assert errors and errors[-1]["code"] == f"driver_{code}", s["events"]
    # it ended at the fault (1.5 s of MCU time after the host's first bytes, which come at
    # the driver's open: a slow start-up moves it nearer rig time 0)
    assert 0.0 < s["rig_time_s"] < 19.0, s["rig_time_s"]
    log = emu.output
    assert "pumps on" in log.split("fault:")[0], log  # running when the fault came
    assert f"pumps [0.000, 0.000] V (zeroed by {zeroed_by})" in log, log


def test_every_fault_the_firmware_accepts_has_a_case():
    """No accepted mode is a silent no-op (FAULT_MODES, as tests/drivers/test_hil_faults.py holds the
    Python emulators to it)."""
    from rigd.drivers.emulators.config import FAULT_MODES

    assert set(FAULT_MODES["firmware"]) == {c[0] for c in CASES} | {"burst"}


def test_burst_of_garbage_is_resynchronised(tmp_path):
    """A burst of garbage on the wire mid-run: the daemon resynchronises and runs on, no fault,
    until it is stopped. The burst comes at the MCU's 1.2 s, which on a loaded machine is
    seconds of wall time later (simavr falls behind): the daemon runs until the emulator has
    said it, then 1 s of wall time more, then SIGINT (a clean stop, exit 0)."""
    sets = sets_for(tmp_path, "rig.duration_s=60", 'emulator.fault.mode="burst"',
                    "emulator.fault.after_s=1.2")
    with EmulatorProcess(CFG, sets) as emu:
        with reaped(subprocess.Popen(rigd_args([], CFG, sets) + ["--json"], cwd=ROOT, text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)) as p:
            burst = emu.wait_for("burst of garbage", 50.0)
            time.sleep(1.0)
            out, err = stop(p, signal.SIGINT, 30)
    assert burst is not None, emu.output
    assert p.returncode == EXIT_OK, err
    summary = json.loads(out)
    assert summary["stop_reason"] == "stopped by SIGINT", summary["stop_reason"]
    assert [e for e in summary["events"] if e["severity"] == "error"] == [], summary["events"]
    assert "pumps [0.000, 0.000] V (zeroed by host)" in emu.output, emu.output


def test_emulate_refuses_a_fault_the_firmware_cannot_have(tmp_path):
    out = subprocess.run(rigd_args(["emulate"], CFG, sets_for(
        tmp_path, 'emulator.fault.mode="error"')) + ["--duration", "1"],
        capture_output=True, text=True, timeout=30, cwd=ROOT)
    assert out.returncode == EXIT_USAGE, out.stdout + out.stderr
    assert "'error': a firmware device cannot inject it" in out.stderr, out.stderr
