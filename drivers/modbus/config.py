"""[driver] with kind = "modbus": a Modbus I/O module over TCP or RTU. Light: no pymodbus here.

Each point is one analog value: where it is (function code, address, type, word order) and its
calibration (gain = scale, offset, limits: drivers.calibration.Channel).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from rigd.control.bounds import CHANNELS, REQUEST_S, RETRIES
from rigd.control.params import At, ExactInt, Params, Text
from rigd.drivers.calibration import Channel, check_channels
from rigd.drivers.modbus import registers

RegType = Literal["int16", "uint16", "int32", "uint32", "float32"]


class _Point(Channel):
    address: int = Field(ge=0, le=65535, description="register address, 0-based on the wire")
    type: RegType = "uint16"
    word_order: Literal["big", "little"] = Field("big", description="32-bit types: which "
                                                 "register holds the high word first")


class InputPoint(_Point):
    fc: Annotated[Literal[3, 4], ExactInt] = Field(4, description="3 = holding, 4 = input "
                                                   "registers")


class OutputPoint(_Point):
    fc: Annotated[Literal[6, 16], ExactInt] = Field(16, description="6 = write single "
                                                    "register, 16 = multiple")

    @model_validator(mode="after")
    def _fc6_16bit(self) -> "OutputPoint":
        if self.fc == 6 and self.type not in ("int16", "uint16"):
            raise At("type", f"fc 6 writes one register; type {self.type} needs fc 16")
        return self


def _levels() -> list[InputPoint]:
    return [InputPoint(address=i, gain=0.01, lo=-1.0, hi=31.0) for i in range(2)]


def _pumps() -> list[OutputPoint]:
    return [OutputPoint(address=10 + i, gain=0.001, lo=0.0, hi=12.0) for i in range(2)]


class ModbusDriverConfig(Params):

    kind: Literal["modbus"] = "modbus"
    transport: Literal["tcp", "rtu"] = "tcp"
    host: Text | None = Field(None, description="tcp: the module's address; required with "
                              "tcp (rigd has no default address: a template reaches nothing "
                              "until its user fills one in)")
    port: int = Field(502, ge=1, le=65535, description="tcp port")
    serial_port: Text | None = Field(None, description="rtu: serial device path; required with "
                                     "rtu")
    baudrate: int = Field(115200, gt=0, le=10_000_000, description="rtu, at most 10 Mbaud")
    parity: Literal["N", "E", "O"] = "N"
    stopbits: Annotated[Literal[1, 2], ExactInt] = 1
    bytesize: Annotated[Literal[7, 8], ExactInt] = 8
    device_id: int = Field(1, ge=0, le=255, description="unit / slave id")
    timeout_s: float = Field(0.1, gt=0.0, le=REQUEST_S, description="per request; at most 1 s "
                             "(bounds.REQUEST_S)")
    retries: int = Field(0, ge=0, le=RETRIES, description="pymodbus re-sends after a timeout; "
                         "at most 10")
    levels: list[InputPoint] = Field(default_factory=_levels, max_length=CHANNELS)
    pumps: list[OutputPoint] = Field(default_factory=_pumps, max_length=CHANNELS)

    @model_validator(mode="after")
    def _address(self) -> "ModbusDriverConfig":
        key = "host" if self.transport == "tcp" else "serial_port"
        if getattr(self, key) is None:
            what = "the module's IP address or host name" if key == "host" else "its device path"
            raise At(key, f"required with transport = {self.transport!r}: {what} (rigd has no "
                     f"default)")
        return self

    def check_tanks(self, n: int) -> None:
        check_channels(self.levels, self.pumps, n)

    def link_fault_bound_s(self) -> float:
        """Worst-case wall time from the module dying (unplugged, killed, hung) to the driver
        having raised its fault and tried safe_state (add one loop period: the fault is met by
        the next tick's request). A request is a (re)connect of at most timeout_s and
        retries + 1 attempts of at most 3 * timeout_s (pymodbus: the send, receiving up to the
        deadline, the last receive's own wait); the failing request, then safe_state's one
        request per pump block. A closed socket or a vanished port fails at once."""
        request = self.timeout_s * (1 + 3 * (self.retries + 1))
        return request * (1 + len(registers.plan(self.pumps, max_gap=1)[0]))

    def where(self) -> str:
        return (f"modbus tcp {self.host}:{self.port}" if self.transport == "tcp" else
                f"modbus rtu {self.serial_port}@{self.baudrate}") + f" id {self.device_id}"
