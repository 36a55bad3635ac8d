"""Device emulators: the simulated rig (drivers.sim.plant.Plant) served over each real protocol
stack, each with its own plant time and a command watchdog, for hardware-in-the-loop tests.
`rigd emulate --config F` starts the one for F's driver (make)."""

from __future__ import annotations

from typing import Any

from .config import EmulatorConfig
from .rig import Log, stdout_log


# (driver kind, emulator device) -> module, class: what `rigd emulate` plays for that driver
EMULATORS = {
    ("serial", "python"): ("serial_daq", "SerialDaqEmulator"),
    ("serial", "firmware"): ("firmware", "FirmwareEmulator"),  # tools/rigdaq on simavr
    ("modbus", "python"): ("modbus_io", "ModbusEmulator"),
    ("can", "python"): ("can_node", "CanNodeEmulator"),
}


def make(driver_cfg: Any, n: int, log: Log = stdout_log,
         emulator: EmulatorConfig | None = None) -> Any:
    """The emulator of the device behind a [driver] section (serial, modbus, can), played as
    `emulator` ([emulator]; its defaults if None) says; ValueError for other kinds and
    combinations."""
    from importlib import import_module

    emu = emulator if emulator is not None else EmulatorConfig()
    key = (driver_cfg.kind, emu.device)
    if key not in EMULATORS:
        have = ", ".join(f"{k} ({d})" for k, d in EMULATORS)
        raise ValueError(f"driver kind {key[0]!r} with emulator device {key[1]!r} has no "
                         f"device emulator; there are: {have}")
    module, cls = EMULATORS[key]
    return getattr(import_module(f".{module}", __name__), cls)(driver_cfg, emu, n, log)
