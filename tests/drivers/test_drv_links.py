"""Driver behaviour on real links without the daemon: opening an absent device, a silent
port, resynchronisation on a hand-played firmware, CAN freshness and staleness."""

from __future__ import annotations

import os
import threading
import time

import pytest

from rigd.drivers.base import DriverConnectionError, DriverTimeoutError
from rigd.drivers.can.config import CanDriverConfig
from rigd.drivers.can.driver import CanDriver
from rigd.drivers.emulators import make
from rigd.drivers.modbus.config import ModbusDriverConfig
from rigd.drivers.modbus.driver import ModbusDriver
from rigd.drivers.emulators.process import free_port
from rigd.drivers.emulators.pty_link import close_pty, open_pty
from rigd.drivers.serial import protocol
from rigd.drivers.serial.config import SerialDriverConfig
from rigd.drivers.serial.driver import SerialDriver


def test_serial_absent_port_is_a_connection_error(tmp_path):
    d = SerialDriver(SerialDriverConfig(port=str(tmp_path / "nothing")), 2)
    with pytest.raises(DriverConnectionError, match="nothing: cannot open"):
        d.open()
    d.safe_state()  # never raises, even unopened
    d.close()


def test_serial_port_with_no_firmware_is_a_connection_error(tmp_path):
    master, slave, name = open_pty()
    (tmp_path / "tty").symlink_to(name)
    link = str(tmp_path / "tty")
    d = SerialDriver(SerialDriverConfig(port=link, timeout_s=0.02), 2)
    try:
        with pytest.raises(DriverConnectionError, match="no DAQ answers"):
            d.open()
    finally:
        d.close()
        close_pty((master, slave))


def test_serial_skips_stale_answers_and_garbage(tmp_path):
    """A hand-played firmware answers each read with junk, then an answer to an older request,
    then the right one: the driver must return the right one without a retry."""
    master, slave, name = open_pty()
    (tmp_path / "tty").symlink_to(name)
    link = str(tmp_path / "tty")
    seen: list[bytes] = []

    def firmware():
        buf = b""
        while len(seen) < 2:
            buf += os.read(master, 256)
            while b"\n" in buf:
                line, _, buf = buf.partition(b"\n")
                f = protocol.decode(line)
                seen.append(line)
                if f[0] == "I":
                    os.write(master, protocol.encode("I", f[1], "RIGDAQ", 1, 2, 2))
                else:
                    old = str((int(f[1]) - 1) & 0xFF)
                    os.write(master, b"\x07\x00junk\n" + protocol.encode("D", old, 0, 9, 9)
                             + protocol.encode("D", f[1], 0, 100, 200))

    th = threading.Thread(target=firmware, daemon=True)
    th.start()
    cfg = SerialDriverConfig.model_validate({"port": link, "retries": 0,
                                             "levels": [{"gain": 0.1}, {"gain": 0.1}]})
    d = SerialDriver(cfg, 2)
    try:
        d.open()
        r = d.read(0.0)
    finally:
        d.close()
        th.join(2.0)
        close_pty((master, slave))
    assert r.levels == [pytest.approx(10.0), pytest.approx(20.0)]
    assert d.resyncs == 1 and len(seen) == 2  # one junk line dropped, no re-send


def test_modbus_tcp_nobody_listening_is_a_connection_error():
    d = ModbusDriver(ModbusDriverConfig(host="127.0.0.1", port=free_port(), timeout_s=0.05), 2)
    with pytest.raises(DriverConnectionError, match="127.0.0.1:.*cannot connect"):
        d.open()
    d.close()


def test_can_flags_stale_values_then_times_out():
    cfg = CanDriverConfig.model_validate({
        "interface": "virtual", "channel": f"drv-test-{os.getpid()}", "stale_s": 0.03,
        "timeout_s": 0.6, "emulator": {"fault": {"mode": "silent", "after_s": 0.05}}})
    node = make(cfg, 2, log=lambda m: None)
    node.start()
    d = CanDriver(cfg, 2)
    try:
        d.open()
        d.activate()
        d.write(0.0, [1.0, 1.0])  # starts the node's fault clock
        assert d.read(0.0).stale == [False, False]
        time.sleep(0.15)  # silent since 0.05 s: older than stale_s, younger than timeout_s
        r = d.read(0.1)
        assert r.stale == [True, True] and r.status == "stale"
        time.sleep(0.6)
        with pytest.raises(DriverTimeoutError, match="0x101"):
            d.read(0.2)
    finally:
        d.close()
        node.stop()


def test_serial_boot_s_waits_for_a_board_that_reboots_on_open(tmp_path):
    """An Uno resets when its port opens and hears nothing until its sketch runs: boot_s
    holds the first request back until then (here the board is deaf for 0.25 s)."""
    master, slave, name = open_pty()
    opened = time.monotonic()

    def board():
        buf = b""
        while b"\n" not in buf:
            data = os.read(master, 256)
            if time.monotonic() - opened >= 0.25:  # booted: from now on it listens
                buf += data
        f = protocol.decode(buf.partition(b"\n")[0])
        os.write(master, protocol.encode("I", f[1], "RIGDAQ", 1, 2, 2))

    th = threading.Thread(target=board, daemon=True)
    th.start()
    d = SerialDriver(SerialDriverConfig(port=name, timeout_s=0.05, boot_s=0.3), 2)
    try:
        d.open()  # raises "no DAQ answers" if the I request went out while the board was deaf
    finally:
        d.close()
        th.join(2.0)
        close_pty((master, slave))
