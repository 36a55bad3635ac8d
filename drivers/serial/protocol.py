"""Framing of the serial DAQ protocol (PROTOCOL.md), shared by the driver and the emulator.

frame = "$" body "*" HH "\n", HH = XOR of the body's bytes as two upper-case hex digits (NMEA).
Pure functions on bytes: no I/O, so the firmware contract is tested without a port.
"""

from __future__ import annotations

from rigd.errors import RigdError

MAX_LINE = 128  # longest valid frame, bytes, "\n" included
FIRMWARE = "RIGDAQ"  # what the I (identify) answer names
RAW_MAX = 65535  # channel values are 16-bit counts


class FrameError(RigdError, ValueError):
    """A line that is not a valid frame; `kind` is "garbage" or "checksum"."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def checksum(body: bytes) -> int:
    c = 0
    for b in body:
        c ^= b
    return c


def encode(*fields: object) -> bytes:
    """A frame from its comma-separated fields, e.g. encode("R", 7) -> b"$R,7*49\\n"."""
    body = ",".join(str(f) for f in fields).encode("ascii")
    return b"$%s*%02X\n" % (body, checksum(body))


def decode(line: bytes) -> list[str]:
    """The fields of one received line. Bytes before the last "$" are dropped (resync after
    garbage); raises FrameError if no valid frame remains."""
    start = line.rfind(b"$")
    if start < 0:
        raise FrameError("garbage", f"no frame start in {line[:32]!r}")
    frame = line[start + 1:].rstrip(b"\r\n")
    body, star, hh = frame.rpartition(b"*")
    if not star or len(hh) != 2:
        raise FrameError("garbage", f"no checksum in {line[:32]!r}")
    try:
        want = int(hh, 16)
    except ValueError:
        raise FrameError("garbage", f"checksum {hh!r} is not hex") from None
    if checksum(body) != want:
        raise FrameError("checksum", f"checksum {hh.decode('ascii', 'replace')} does not match "
                         f"{checksum(body):02X} in {line[:48]!r}")
    try:
        return body.decode("ascii").split(",")
    except UnicodeDecodeError:
        raise FrameError("garbage", f"non-ASCII body in {line[:32]!r}") from None


def counts(values) -> list[int]:
    """Raw channel values as the protocol carries them: rounded, clamped to 0..RAW_MAX."""
    return [min(max(int(round(v)), 0), RAW_MAX) for v in values]
