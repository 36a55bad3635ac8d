"""The pure parts every driver rests on: calibration, serial framing, Modbus register codecs
and request planning, CAN byte layout."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from rigd.drivers.base import DriverRangeError
from rigd.drivers.calibration import Calibration, Channel
from rigd.drivers.can import frames
from rigd.drivers.can.config import CanSignal
from rigd.drivers.modbus import registers
from rigd.drivers.modbus.config import InputPoint, OutputPoint
from rigd.drivers.serial import protocol


# ---- calibration ---------------------------------------------------------------------------
def test_calibration_converts_checks_and_clamps():
    cal = Calibration([Channel(gain=0.01, offset=-1.0, lo=-1.0, hi=31.0)],
                      [Channel(gain=0.001, lo=0.0, hi=12.0)])
    assert cal.levels([1500]) == [pytest.approx(14.0)]
    with pytest.raises(DriverRangeError, match=r"levels\[0\].*outside \[-1, 31\]"):
        cal.levels([3300])
    with pytest.raises(DriverRangeError):
        cal.levels([math.nan])
    assert cal.pump_raw([15.0, ]) == [pytest.approx(12000.0)]  # clamped to 12 V first
    assert cal.pump_raw([-2.0]) == [0.0]


@pytest.mark.parametrize("bad", [{"gain": 0.0}, {"lo": 5.0, "hi": 5.0}])
def test_channel_rejects_nonsense(bad):
    with pytest.raises(ValidationError):
        Channel(**bad)


@given(st.floats(-1e3, 1e3), st.floats(0.001, 100.0), st.floats(-50.0, 50.0))
def test_calibration_inverses_round_trip(y, gain, offset):
    ch = Channel(gain=gain, offset=offset)
    cal = Calibration([ch], [ch])
    assert cal.levels(cal.level_raw([y]))[0] == pytest.approx(y, abs=1e-9 * (1 + abs(y)))
    assert cal.pumps_from_raw(cal.pump_raw([y]))[0] == pytest.approx(y, abs=1e-9 * (1 + abs(y)))


# ---- serial framing ------------------------------------------------------------------------
def test_serial_frame_layout_is_the_documented_one():
    frame = protocol.encode("R", 7)
    body = b"R,7"
    assert frame == b"$R,7*%02X\n" % (body[0] ^ body[1] ^ body[2])
    assert protocol.decode(frame) == ["R", "7"]


def test_serial_decode_resyncs_after_garbage_and_rejects_bad_frames():
    good = protocol.encode("D", 3, 0, 512, 100)
    assert protocol.decode(b"\x00\xff#junk" + good) == ["D", "3", "0", "512", "100"]
    with pytest.raises(protocol.FrameError) as e:
        protocol.decode(good[:-3] + b"00\n" if good[-3:-1] != b"00" else good[:-3] + b"11\n")
    assert e.value.kind == "checksum"
    for junk in (b"no frame here\n", b"$D,1,2\n", b"$D,1*ZZ\n"):
        with pytest.raises(protocol.FrameError) as e:
            protocol.decode(junk)
        assert e.value.kind == "garbage"


@given(st.lists(st.integers(0, 65535), min_size=1, max_size=6), st.integers(0, 255))
def test_serial_frames_round_trip(values, seq):
    assert protocol.decode(protocol.encode("W", seq, *values)) == ["W", str(seq),
                                                                  *map(str, values)]


# ---- modbus registers ----------------------------------------------------------------------
@pytest.mark.parametrize("kind,value", [("uint16", 65535), ("int16", -32768), ("int32", -70000),
                                        ("uint32", 4_000_000_000), ("float32", 12.5)])
@pytest.mark.parametrize("order", ["big", "little"])
def test_register_codecs_round_trip(kind, value, order):
    regs = registers.encode(value, kind, order)
    assert len(regs) == registers.WORDS[kind] and all(0 <= r <= 65535 for r in regs)
    assert registers.decode(regs, kind, order) == value


def test_register_word_order_and_clamping():
    assert registers.encode(0x12345678, "uint32", "big") == [0x1234, 0x5678]
    assert registers.encode(0x12345678, "uint32", "little") == [0x5678, 0x1234]
    assert registers.encode(-5, "uint16", "big") == [0]  # clamped, not wrapped
    assert registers.encode(1e6, "int16", "big") == [32767]


def test_register_plan_groups_near_points_and_keeps_writes_gapless():
    pts = [InputPoint(address=a, type=t) for a, t in ((0, "uint16"), (2, "float32"), (40, "int16"))]
    blocks, where = registers.plan(pts)
    assert blocks == [registers.Block(4, 0, 4), registers.Block(4, 40, 1)]
    assert where == [(0, 0), (0, 2), (1, 0)]
    outs = [OutputPoint(address=10), OutputPoint(address=12)]
    assert len(registers.plan(outs, max_gap=1)[0]) == 2
    with pytest.raises(ValidationError, match="fc 16"):
        OutputPoint(address=1, fc=6, type="float32")


# ---- CAN layout ----------------------------------------------------------------------------
def test_can_pack_unpack_and_frame_lengths():
    sigs = [CanSignal(id=0x101, start=0, size=2), CanSignal(id=0x101, start=2, size=2,
                                                             signed=True, byte_order="big")]
    out = frames.pack(sigs, [513, -2])
    assert frames.frame_lengths(sigs) == {0x101: 4}
    assert bytes(out[0x101]) == b"\x01\x02\xff\xfe"
    assert [frames.unpack(out[0x101], s) for s in sigs] == [513, -2]
    with pytest.raises(ValidationError, match="fit"):
        CanSignal(id=1, start=6, size=4)
    with pytest.raises(ValidationError, match="extended"):
        CanSignal(id=0x800)


def test_protocol_doc_example_is_a_valid_frame():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "drivers" / "serial" / "PROTOCOL.md").read_text()
    example = doc.split("Example: `")[1].split("`")[0].replace("\\n", "\n").encode()
    assert protocol.decode(example) == ["R", "17"] and protocol.encode("R", 17) == example
