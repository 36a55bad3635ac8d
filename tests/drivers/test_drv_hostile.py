"""Hostile and vanishing devices on real links (a pty, a loopback socket, python-can's slcan
interface): every failure reaches the caller as a typed DriverError of the right kind, from
whichever driver call met it, and safe_state() and close() do not raise on a dead link."""

from __future__ import annotations

import json
import os
import socket
import struct
import subprocess
import threading
import time
from pathlib import Path

import pytest

from rigd.drivers.base import DriverConnectionError, DriverProtocolError, DriverTimeoutError
from rigd.drivers.can.config import CanDriverConfig
from rigd.drivers.can.driver import CanDriver
from rigd.drivers.emulators import make
from rigd.drivers.emulators.process import hil_config, rigd_args
from rigd.drivers.emulators.pty_link import close_pty, open_pty
from rigd.drivers.modbus.config import ModbusDriverConfig
from rigd.drivers.modbus.driver import ModbusDriver
from rigd.drivers.serial import protocol
from rigd.drivers.serial.config import SerialDriverConfig
from rigd.drivers.serial.driver import SerialDriver

ROOT = Path(__file__).resolve().parents[2]


class Firmware:
    """A hand-played serial DAQ on a pty published at `link`: answers each request with
    answer(fields) until stopped."""

    def __init__(self, link: Path, answer) -> None:
        self.master, self.slave, name = open_pty()
        link.symlink_to(name)
        self.answer = answer
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        import select

        buf = b""
        while not self._stop.is_set():
            if not select.select([self.master], [], [], 0.02)[0]:
                continue
            buf += os.read(self.master, 256)
            while b"\n" in buf:
                line, _, buf = buf.partition(b"\n")
                os.write(self.master, self.answer(protocol.decode(line)))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        close_pty((self.master, self.slave))


def identify_as(*fields):
    def answer(f):
        return protocol.encode("I", f[1], *fields) if f[0] == "I" else \
            protocol.encode("D", f[1], "zz", 100, 200)  # status flags that are not hex
    return answer


def test_serial_identity_with_junk_counts_is_a_protocol_error(tmp_path):
    fw = Firmware(tmp_path / "daq", identify_as("RIGDAQ", 1, "two", "x"))
    d = SerialDriver(SerialDriverConfig(port=str(tmp_path / "daq")), 2)
    try:
        with pytest.raises(DriverProtocolError, match="not a RIGDAQ device"):
            d.open()
    finally:
        d.close()
        fw.close()


def test_serial_answer_with_junk_status_flags_is_a_protocol_error(tmp_path):
    fw = Firmware(tmp_path / "daq", identify_as("RIGDAQ", 1, 2, 2))
    d = SerialDriver(SerialDriverConfig(port=str(tmp_path / "daq"), retries=0), 2)
    try:
        d.open()
        with pytest.raises(DriverProtocolError, match="bad status flags"):
            d.read(0.0)
    finally:
        d.close()
        fw.close()


def test_serial_answer_cut_short_as_the_line_goes_quiet_is_a_timeout_not_garbage(tmp_path):
    """A device that sends the start of its answer and then nothing (slow, starved, or gone
    mid-frame): each read times out mid-line; that is the link gone quiet (a timeout, the
    cut frame said), not a garbled frame (a protocol error)."""
    def answer(f):
        if f[0] == "I":
            return protocol.encode("I", f[1], "RIGDAQ", 1, 2, 2)
        return protocol.encode("D", f[1], "0", 100, 200)[:5]  # no checksum, no newline
    fw = Firmware(tmp_path / "daq", answer)
    d = SerialDriver(SerialDriverConfig(port=str(tmp_path / "daq"), retries=1,
                                        timeout_s=0.2), 2)
    try:
        d.open()
        with pytest.raises(DriverTimeoutError, match=r"2 attempt\(s\); before that: a frame "
                                                     r"cut short: b'\$D,"):
            d.read(0.0)
    finally:
        d.close()
        fw.close()


def test_daemon_against_a_device_with_junk_identity_exits_3(tmp_path):
    """The CLI as a real process: a clear event and the summary, not an internal error."""
    fw = Firmware(tmp_path / "daq", identify_as("RIGDAQ", 1, "?", "?"))
    try:
        out = subprocess.run(rigd_args([], hil_config("serial"), [
            f'driver.port="{tmp_path}/daq"', "log.enabled=false"]) + ["--json"],
            capture_output=True, text=True, timeout=60, cwd=ROOT)
    finally:
        fw.close()
    assert out.returncode == 3, out.stderr
    assert "Traceback" not in out.stderr
    s = json.loads(out.stdout)
    assert s["ticks"] == 0 and s["events"][-1]["code"] == "driver_protocol", s["events"]


def slcan_cfg(path: Path, **kw) -> CanDriverConfig:
    return CanDriverConfig.model_validate({
        "interface": "slcan", "channel": str(path), "options": {"sleep_after_open": 0},
        "timeout_s": 0.5, **kw})


def test_can_adapter_gone_mid_run_is_a_connection_error_and_close_is_quiet(tmp_path):
    """The emulated SLCAN adapter (a pty) vanishes under python-can's slcan interface."""
    cfg = slcan_cfg(tmp_path / "can")
    node = make(cfg, 2, log=lambda m: None)
    node.start()
    d = CanDriver(cfg, 2)
    try:
        d.open()
        d.activate()
        d.write(0.0, [1.0, 1.0])
        node.stop()  # the adapter is unplugged
        with pytest.raises(DriverConnectionError):
            for _ in range(500):  # the Notifier sees it within a poll or two
                d.read(0.0)
                time.sleep(0.01)
        with pytest.raises(DriverConnectionError, match="send failed"):
            d.write(0.0, [1.0, 1.0])
        d.safe_state()  # never raises
    finally:
        d.close()  # the adapter cannot be told goodbye: already reported, not raised again
    assert d.bus is None


def test_can_adapter_sending_an_unparseable_line_is_a_protocol_error(tmp_path):
    master, slave, name = open_pty()
    (tmp_path / "can").symlink_to(name)
    d = CanDriver(slcan_cfg(tmp_path / "can"), 2)
    try:
        d.open()
        os.write(master, b"t1014ZZZZZZZZ\r")  # a data frame whose payload is not hex
        with pytest.raises(DriverProtocolError, match="cannot parse"):
            d.activate()
    finally:
        d.close()
        close_pty((master, slave))


class WrongFunctionModbus:
    """A Modbus TCP device on loopback that answers reads properly and every write with a
    write-single-register (fc 6) answer, whatever was asked."""

    def __init__(self) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        conn, _ = self.sock.accept()
        with conn:
            while req := conn.recv(260):
                tid, _, _, uid, fc = struct.unpack(">HHHBB", req[:8])
                if fc == 4:
                    count = struct.unpack(">H", req[10:12])[0]
                    pdu = struct.pack(">BB", 4, 2 * count) + b"\x00\x64" * count
                else:
                    pdu = struct.pack(">BHH", 6, *struct.unpack(">HH", req[8:12]))
                conn.sendall(struct.pack(">HHHB", tid, 0, len(pdu) + 1, uid) + pdu)

    def close(self) -> None:
        self.sock.close()


def test_modbus_answer_with_another_function_code_is_a_protocol_error():
    dev = WrongFunctionModbus()
    d = ModbusDriver(ModbusDriverConfig(host="127.0.0.1", port=dev.port, timeout_s=0.5), 2)
    try:
        d.open()
        assert d.read(0.0).levels == [pytest.approx(1.0), pytest.approx(1.0)]
        with pytest.raises(DriverProtocolError, match="write fc16 10.2: answered with "
                                                      "function code 6"):
            d.write(0.0, [1.0, 1.0])
    finally:
        d.close()
        dev.close()
