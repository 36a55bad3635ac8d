"""Device emulators: the simulated rig (drivers.sim.plant.Plant) served over each real protocol
stack, each with its own plant time and a command watchdog, for hardware-in-the-loop tests.
`rigd emulate --config F` starts the one for F's driver (make)."""

from __future__ import annotations

from typing import Any

from .rig import Log, stdout_log


def make(driver_cfg: Any, n: int, log: Log = stdout_log) -> Any:
    """The emulator for a [driver] section (serial, modbus, can); ValueError for other kinds."""
    kind = driver_cfg.kind
    if kind == "serial":
        from .serial_daq import SerialDaqEmulator

        return SerialDaqEmulator(driver_cfg, n, log)
    if kind == "modbus":
        from .modbus_io import ModbusEmulator

        return ModbusEmulator(driver_cfg, n, log)
    if kind == "can":
        from .can_node import CanNodeEmulator

        return CanNodeEmulator(driver_cfg, n, log)
    raise ValueError(f"driver kind {kind!r} has no device emulator (serial, modbus, can have)")
