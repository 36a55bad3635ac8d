"""The `[driver.emulator]` table: what `rigd emulate` plays behind a hardware driver.

Ignored by the drivers themselves; it lives in the driver's section so one file F configures
both ends of a HIL run (`rigd emulate --config F &` then `rigd --config F`).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from rigd.control.bounds import WAIT_S, YEAR_S
from rigd.control.params import Params, Text
from rigd.drivers.sim.config import SimCoupling, SimDriverConfig

from .firmware_config import FirmwareConfig

FaultMode = Literal["none", "silent", "lost", "garbage", "bad_checksum", "error", "burst",
                    "exception", "malformed"]

# The faults each emulated device really injects, by protocol (driver_config.fault_protocol()).
# A mode its protocol has no way to play is refused when the config is validated, so no
# accepted mode is a silent no-op; tests/drivers/test_hil_faults.py runs every pair listed here.
FAULT_MODES: dict[str, tuple[str, ...]] = {
    "serial": ("silent", "lost", "garbage", "bad_checksum", "error", "burst"),
    "modbus-tcp": ("silent", "lost", "garbage", "burst", "exception"),
    "modbus-rtu": ("silent", "lost", "garbage", "burst", "bad_checksum", "exception"),
    "can": ("silent", "lost", "garbage", "burst", "malformed"),
    # the compiled firmware on simavr (device = "firmware"): faults of the wire and the link;
    # it answers errors only to what it receives, so "error" has no way in
    "firmware": ("silent", "lost", "garbage", "bad_checksum", "burst"),
}


class FaultSpec(Params):
    """A link fault the emulated device injects, timed from the first pump command it gets."""

    mode: FaultMode = Field("none", description="silent: stop answering; lost: drop the link; "
                            "garbage: answer junk; burst: one burst of junk, then normal; "
                            "bad_checksum (serial, Modbus RTU); error: DAQ error answers "
                            "(serial); exception: Modbus exception responses; malformed: "
                            "short CAN sensor frames")
    after_s: float = Field(1.0, ge=0.0, le=YEAR_S, description="seconds after the first command")
    duration_s: float | None = Field(None, gt=0.0, le=YEAR_S, description="how long the fault "
                                     "lasts [s]; none (left out): to the end")

    @property
    def end_s(self) -> float:
        """When the fault ends, seconds after the first command (inf: never)."""
        return self.after_s + self.duration_s if self.duration_s is not None else float("inf")


class EmulatorConfig(Params):
    watchdog_s: float = Field(0.5, gt=0.0, le=WAIT_S, description="no pump command for this "
                              "long: the device zeroes its pumps by itself, as DAQ firmware "
                              "should; at most a minute")
    plant: SimDriverConfig = Field(
        default_factory=lambda: SimDriverConfig(coupling=SimCoupling(mode="off")),
        description="the simulated rig behind the device (the [driver] table of kind sim)")
    link: Text | None = Field(None, description="serial / RTU: path where the emulator "
                             "publishes its pty (default: the driver's port)")
    fault: FaultSpec = FaultSpec()
    frame_period_s: float = Field(0.01, ge=1e-4, le=1.0, description="CAN: the node sends its "
                                  "sensor frames this often, 0.1 ms to 1 s")
    in_process: bool = Field(False, description="CAN only: the driver starts this emulator "
                             "inside the daemon (python-can's virtual bus is per process)")
    device: Literal["python", "firmware"] = Field(
        "python", description="serial: 'firmware' runs the compiled tools/rigdaq sketch on an "
        "emulated AVR (simavr) in place of the Python emulation of the protocol")
    firmware: FirmwareConfig = FirmwareConfig()

    def check_fault(self, protocol: str) -> None:
        """ValueError unless the fault's mode is one a `protocol` device injects."""
        mode, modes = self.fault.mode, FAULT_MODES[protocol]
        if mode != "none" and mode not in modes:
            raise ValueError(f"driver.emulator.fault.mode = {mode!r}: a {protocol} device "
                             f"cannot inject it; {protocol} supports: none, {', '.join(modes)}")

    def check_tanks(self, n: int) -> None:
        if len(self.plant.tanks) < n:
            raise ValueError(f"driver.emulator.plant.tanks lists {len(self.plant.tanks)} "
                             f"tank(s), rig.tanks is {n}")


class EmulatedDriverConfig(Params):
    """Base of the [driver] models that have a device emulator (an `emulator` field): refuses,
    at validation, a fault its protocol cannot inject."""

    def fault_protocol(self) -> str:
        """The FAULT_MODES key of this driver's device."""
        raise NotImplementedError

    @model_validator(mode="after")
    def _fault_injectable(self) -> "EmulatedDriverConfig":
        self.emulator.check_fault(self.fault_protocol())
        return self
