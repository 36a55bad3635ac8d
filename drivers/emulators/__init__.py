"""Device emulators: the simulated rig (drivers.sim.plant.Plant) served over each real protocol
stack, each with its own plant time and a command watchdog, for hardware-in-the-loop tests.
`rigd emulate --config F` starts the one for F's driver (make)."""

from __future__ import annotations

from typing import Any

from .rig import Log, stdout_log


# (driver kind, emulator device) -> module, class: what `rigd emulate` plays for that driver
EMULATORS = {
    ("serial", "python"): ("serial_daq", "SerialDaqEmulator"),
    ("serial", "firmware"): ("firmware", "FirmwareEmulator"),  # tools/rigdaq on simavr
    ("modbus", "python"): ("modbus_io", "ModbusEmulator"),
    ("can", "python"): ("can_node", "CanNodeEmulator"),
}


def make(driver_cfg: Any, n: int, log: Log = stdout_log) -> Any:
    """The emulator for a [driver] section (serial, modbus, can) and its emulator.device;
    ValueError for other kinds and combinations."""
    from importlib import import_module

    emu = getattr(driver_cfg, "emulator", None)
    key = (driver_cfg.kind, getattr(emu, "device", "python"))
    if key not in EMULATORS:
        have = ", ".join(f"{k} ({d})" for k, d in EMULATORS)
        raise ValueError(f"driver kind {key[0]!r} with emulator device {key[1]!r} has no "
                         f"device emulator; there are: {have}")
    module, cls = EMULATORS[key]
    return getattr(import_module(f".{module}", __name__), cls)(driver_cfg, n, log)
