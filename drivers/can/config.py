"""[driver] with kind = "can": sensor and command frames of a CAN I/O node. Light: no python-can
here. Each signal is one analog value at a byte offset of a frame, plus its calibration."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, StringConstraints, model_validator

from rigd.control.bounds import CHANNELS, WAIT_S
from rigd.control.params import At, ExactInt, Params, Text
from rigd.drivers.calibration import Channel, check_channels
from rigd.drivers.can.frames import frame_lengths


NOTIFIER_POLL_S = 0.05  # the Notifier thread's recv timeout, and its pause after a bus error


class CanSignal(Channel):
    id: int = Field(ge=0, le=0x1FFFFFFF, description="arbitration id of the frame")
    extended: bool = Field(False, description="29-bit id")
    start: int = Field(0, ge=0, le=7, description="first byte of the value in the frame")
    size: Annotated[Literal[1, 2, 4], ExactInt] = Field(2, description="bytes")
    signed: bool = False
    byte_order: Literal["little", "big"] = "little"

    @model_validator(mode="after")
    def _fits(self) -> "CanSignal":
        if self.start + self.size > 8:
            raise At("start", f"bytes {self.start}..{self.start + self.size - 1} do not fit in "
                     "a classic CAN frame (8 bytes)")
        if not self.extended and self.id > 0x7FF:
            raise At("id", f"0x{self.id:X} needs extended = true (11-bit ids end at 0x7FF)")
        return self


def _levels() -> list[CanSignal]:  # 0.01 cm per count
    return [CanSignal(id=0x101, start=2 * i, gain=0.01, lo=-1.0, hi=31.0) for i in range(2)]


def _pumps() -> list[CanSignal]:  # 1 mV per count
    return [CanSignal(id=0x201, start=2 * i, gain=0.001, lo=0.0, hi=12.0) for i in range(2)]


class CanDriverConfig(Params):

    kind: Literal["can"] = "can"
    interface: Text = Field("socketcan", description="any python-can interface name: "
                            "socketcan, pcan, kvaser, slcan, virtual, ...")
    channel: Text = Field(description="the interface's channel (can0, PCAN_USBBUS1, ...); "
                          "required: rigd puts no frame on a bus its user has not named")
    bitrate: int | None = Field(None, gt=0, le=10_000_000, description="None: leave the "
                                "interface's; at most 10 Mbit/s (CAN FD's data phase)")
    options: dict[Annotated[str, StringConstraints(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")],
                  Text | Annotated[int, Field(ge=-2**31, le=2**31 - 1)] | float | bool] = Field(
        default_factory=dict, max_length=32, description="further keyword arguments for "
        "can.Bus (names are Python identifiers, ints 32-bit)")
    levels: list[CanSignal] = Field(default_factory=_levels, max_length=CHANNELS)
    pumps: list[CanSignal] = Field(default_factory=_pumps, max_length=CHANNELS)
    stale_s: float = Field(0.03, gt=0.0, le=WAIT_S, description="a sensor value older than "
                           "this is flagged stale (the safety supervisor trips on staleness "
                           "that lasts safety.stale_s); at most a minute")
    timeout_s: float = Field(0.1, gt=0.0, le=WAIT_S, description="no sensor frame for this "
                             "long is a link timeout, exit 3 (keep it below safety.stale_s); "
                             "at start: the node is absent; at most a minute")

    def bus_kwargs(self) -> dict:
        """Keyword arguments for can.Bus (the driver's and the emulator's bus alike)."""
        kw = {"interface": self.interface, "channel": self.channel, **self.options}
        if self.bitrate is not None:
            kw["bitrate"] = self.bitrate
        return kw

    def check_tanks(self, n: int) -> None:
        check_channels(self.levels, self.pumps, n)
        if self.timeout_s < self.stale_s:
            raise At("timeout_s", f"must be >= driver.stale_s ({self.stale_s}), got "
                     f"{self.timeout_s}")

    def where(self) -> str:
        return f"can {self.interface}:{self.channel}"

    def link_fault_bound_s(self) -> float:
        """Worst-case wall time from the node or adapter dying to the driver having raised its
        fault, tried safe_state and closed (add one loop period: a fault is raised by the next
        tick's read). Detection: no sensor frame for timeout_s, seen within a Notifier poll (a
        dead adapter's error arrives at once); safe_state: each pump frame's send is bounded
        by timeout_s; close: the Notifier's join (timeout_s + a poll) and the adapter's
        goodbye write (timeout_s)."""
        return self.timeout_s * (3 + len(frame_lengths(self.pumps))) + 2 * NOTIFIER_POLL_S
