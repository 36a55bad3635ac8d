"""[driver] with kind = "serial": the serial DAQ board (PROTOCOL.md). Light: no pyserial here."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from rigd.control.bounds import CHANNELS, REQUEST_S, RETRIES
from rigd.control.params import Params, Text
from rigd.drivers.calibration import Channel, check_channels
from rigd.drivers.emulators.config import EmulatorConfig


def _levels() -> list[Channel]:  # 10-bit ADC, 0-1023 counts = 0-30 cm (firmware default)
    return [Channel(gain=30.0 / 1023, lo=-1.0, hi=31.0) for _ in range(2)]


def _pumps() -> list[Channel]:  # 12-bit DAC, 0-4095 counts = 0-12 V
    return [Channel(gain=12.0 / 4095, lo=0.0, hi=12.0) for _ in range(2)]


class SerialDriverConfig(Params):

    kind: Literal["serial"] = "serial"
    port: Text = Field(description="serial device path (or a pyserial URL); required: rigd "
                       "opens no device its user has not named")
    baudrate: int = Field(115200, gt=0, le=10_000_000, description="at most 10 Mbaud")
    timeout_s: float = Field(0.05, gt=0.0, le=REQUEST_S, description="per request: no valid "
                             "answer within this long is a timeout; at most 1 s "
                             "(bounds.REQUEST_S)")
    retries: int = Field(1, ge=0, le=RETRIES, description="re-sends of a request after a "
                         "timeout or a bad frame before the link counts as faulty; at most 10")
    levels: list[Channel] = Field(default_factory=_levels, max_length=CHANNELS,
                                  description="AI counts -> cm, one per tank")
    pumps: list[Channel] = Field(default_factory=_pumps, max_length=CHANNELS,
                                 description="V -> AO counts, one per tank")
    emulator: EmulatorConfig = EmulatorConfig()

    def check_tanks(self, n: int) -> None:
        check_channels(self.levels, self.pumps, n)
        self.emulator.check_tanks(n)
