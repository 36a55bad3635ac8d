"""[driver] with kind = "serial": the serial DAQ board (PROTOCOL.md). Light: no pyserial here."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from rigd.control.bounds import CHANNELS, REQUEST_S, RETRIES
from rigd.control.params import Params, Text
from rigd.drivers.calibration import Channel, check_channels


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
    boot_s: float = Field(0.0, ge=0.0, le=10.0, description="wait this long after opening the "
                          "port before the first request: an Arduino Uno resets when its port "
                          "opens and its bootloader listens first (2.0 there; docs/firmware.md)")
    levels: list[Channel] = Field(default_factory=_levels, max_length=CHANNELS,
                                  description="AI counts -> cm, one per tank")
    pumps: list[Channel] = Field(default_factory=_pumps, max_length=CHANNELS,
                                 description="V -> AO counts, one per tank")

    def link_fault_bound_s(self) -> float:
        """Worst-case wall time from the device dying (unplugged, killed, hung) to the driver
        having raised its fault and tried safe_state (add one loop period: the fault is met by
        the next tick's request). The failing request makes retries + 1 attempts and
        safe_state one, each at most 3 * timeout_s: the write (write_timeout), reading up to
        the deadline, and the last read's own timeout. A port that vanishes fails at once."""
        return (self.retries + 2) * 3 * self.timeout_s

    def check_tanks(self, n: int) -> None:
        check_channels(self.levels, self.pumps, n)
