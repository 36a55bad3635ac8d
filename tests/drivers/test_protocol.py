"""Conformance of a serial DAQ device to drivers/serial/PROTOCOL.md, one suite for both the
Python emulator (config/hil-serial.toml) and the real firmware on simavr (config/hil-firmware
.toml), so the two copies of the protocol cannot drift apart. Each device is a `rigd emulate`
process; the suite talks to it over its pty with pyserial, as the driver does, byte for byte
as the spec writes them. What the spec leaves to a device (its output range, its timing) is
not asserted here: tests/drivers/test_firmware.py checks the firmware's own.
"""

from __future__ import annotations

import re
import time

import pytest

from rigd.drivers.emulators.process import EmulatorProcess, hil_config, private_sets
from rigd.drivers.serial import protocol

DEVICES = ["python", "firmware"]
CONFIG = {"python": "serial", "firmware": "firmware"}
FRAME = re.compile(rb"^\$([ -#%-)+-~]*)\*([0-9A-F]{2})\n$")  # printable, no '$' or '*'
WATCHDOG_S = 0.5
N = 2  # the rig's channels; both devices have at least these


@pytest.fixture(scope="module", params=DEVICES)
def device(request, tmp_path_factory):
    """(name, open pyserial port) of one device, started once for the module."""
    import serial

    if request.param == "firmware":
        request.getfixturevalue("firmware_build")
    name = CONFIG[request.param]
    sets = private_sets(name, str(tmp_path_factory.mktemp(request.param)))
    with EmulatorProcess(hil_config(name), sets) as emu:
        port = sets[0].split("=", 1)[1].strip('"')
        with serial.serial_for_url(port, baudrate=115200, timeout=0.5) as ser:
            ser.reset_input_buffer()
            yield request.param, ser, emu


def exchange(ser, raw: bytes, timeout_s: float = 2.0) -> bytes:
    """Send raw bytes, return the next answer line (b"" if none came within timeout_s)."""
    ser.write(raw)
    end = time.monotonic() + timeout_s
    line = b""
    while not line.endswith(b"\n") and time.monotonic() < end:
        line += ser.read_until(b"\n", protocol.MAX_LINE)
    return line


def silent(ser, wait_s: float = 0.3) -> bytes:
    """What the device sends unasked within wait_s (nothing, for a conforming device)."""
    ser.timeout = wait_s
    try:
        return ser.read(256)
    finally:
        ser.timeout = 0.5


def fields(line: bytes) -> list[str]:
    """A well-formed answer's fields, asserting the framing rules on the way."""
    m = FRAME.match(line)
    assert m, f"not a frame: {line!r}"
    assert len(line) <= protocol.MAX_LINE, line
    assert int(m.group(2), 16) == protocol.checksum(m.group(1)), f"bad checksum: {line!r}"
    return m.group(1).decode("ascii").split(",")


def frame(body: str) -> bytes:
    return protocol.encode(*body.split(","))


# ---- requests and answers -------------------------------------------------------------------
def test_identify(device):
    _, ser, _ = device
    f = fields(exchange(ser, frame("I,7")))
    assert f[:4] == ["I", "7", "RIGDAQ", "1"], f
    assert int(f[4]) >= N and int(f[5]) >= N, f


def test_read_answers_flags_and_one_count_per_input(device):
    _, ser, _ = device
    n_ai = int(fields(exchange(ser, frame("I,1")))[4])
    f = fields(exchange(ser, frame("R,17")))
    assert f[0] == "D" and f[1] == "17", f
    assert re.fullmatch(r"[0-9A-F]+", f[2]) and int(f[2], 16) & ~0b11 == 0, f  # v1: bits 0, 1
    assert len(f) == 3 + n_ai, f
    assert all(v.isdigit() and 0 <= int(v) <= 65535 for v in f[3:]), f


def test_write_is_acknowledged(device):
    _, ser, _ = device
    f = fields(exchange(ser, frame("W,200,100,50")))
    assert f[:2] == ["A", "200"] and len(f) == 3 and re.fullmatch(r"[0-9A-F]+", f[2]), f


@pytest.mark.parametrize("seq", ["0", "9", "255"])
def test_sequence_number_is_copied(device, seq):
    _, ser, _ = device
    assert fields(exchange(ser, frame(f"R,{seq}")))[1] == seq


def test_carriage_return_before_newline_is_ignored(device):
    _, ser, _ = device
    assert fields(exchange(ser, frame("R,33")[:-1] + b"\r\n"))[:2] == ["D", "33"]


# ---- errors ---------------------------------------------------------------------------------
def test_bad_checksum_is_chk_with_no_seq(device):
    _, ser, _ = device
    good = frame("R,5")
    bad = good[:-3] + (b"00" if good[-3:-1] != b"00" else b"01") + b"\n"
    assert fields(exchange(ser, bad)) == ["E", "-", "CHK"]


@pytest.mark.parametrize("raw", [b"$R,5\n", b"$R,5*4\n", b"$R,5*4G\n", b"$R,5*4A0\n",
                                 b"noise without a frame start\n"],
                         ids=["no-star", "one-digit", "not-hex", "three-digits", "no-dollar"])
def test_malformed_frame_is_frm(device, raw):
    _, ser, _ = device
    assert fields(exchange(ser, raw)) == ["E", "-", "FRM"]


def test_frame_without_sequence_number_is_frm(device):
    _, ser, _ = device
    assert fields(exchange(ser, frame("R"))) == ["E", "-", "FRM"]


def test_unknown_command_is_cmd(device):
    _, ser, _ = device
    assert fields(exchange(ser, frame("Q,12"))) == ["E", "12", "CMD"]


@pytest.mark.parametrize("args", ["100", "100,50,25", "100,-1", "100,65536", "100,1e3",
                                  "100,+5", "100,", "100,0x10"])
def test_write_with_wrong_values_is_arg(device, args):
    _, ser, _ = device
    assert fields(exchange(ser, frame(f"W,40,{args}"))) == ["E", "40", "ARG"]


# ---- resynchronisation ----------------------------------------------------------------------
def test_bytes_before_a_frame_start_are_ignored(device):
    _, ser, _ = device
    assert fields(exchange(ser, b"\x00\xff garbage" + frame("R,61")))[:2] == ["D", "61"]


def test_a_partial_frame_is_dropped_by_the_next_frame_start(device):
    _, ser, _ = device
    assert fields(exchange(ser, b"$W,62,40" + frame("R,63")))[:2] == ["D", "63"]


def test_an_empty_line_is_ignored(device):
    _, ser, _ = device
    ser.write(b"\n")
    assert silent(ser) == b""
    assert fields(exchange(ser, frame("R,64")))[:2] == ["D", "64"]


def test_an_overlong_line_does_not_hide_the_next_frame(device):
    _, ser, _ = device
    junk = b"$R," + b"7" * 300 + b"\n"
    ser.write(junk)
    time.sleep(0.1)  # whatever the device says about the junk comes first
    ser.reset_input_buffer()
    f = fields(exchange(ser, frame("R,65")))
    while f[:2] != ["D", "65"] and f[0] == "E":  # a late error answer to the junk
        f = fields(exchange(ser, b""))
    assert f[:2] == ["D", "65"], f


# ---- the watchdog (last: it leaves the device tripped) ------------------------------------
def test_watchdog_flag_set_without_writes_and_cleared_by_the_next(device):
    _, ser, _ = device
    assert fields(exchange(ser, frame(f"W,70,{','.join(['1'] * N)}")))[0] == "A"
    deadline = time.monotonic() + WATCHDOG_S + 5.0  # generous: the machine may be loaded
    flags = 0
    while time.monotonic() < deadline and not flags & 1:
        time.sleep(0.05)
        flags = int(fields(exchange(ser, frame("R,71")))[2], 16)
    assert flags & 1, "the watchdog never set flag bit 0"
    a = fields(exchange(ser, frame(f"W,72,{','.join(['0'] * N)}")))
    assert a[:2] == ["A", "72"] and int(a[2], 16) & 1, a  # the W's answer still reports it
    assert int(fields(exchange(ser, frame("R,73")))[2], 16) & 1 == 0  # cleared by that W
