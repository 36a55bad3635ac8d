"""rigd's rig drivers, found by name: the built-ins below, or third-party ones registered in the
entry-point group `rigd.drivers` (python-can's `can.interface` is the model). Backends import
their heavy libraries only when chosen."""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points

from .base import Driver, DriverError

BUILTIN = {
    "sim": "rigd.drivers.sim.driver:SimDriver",
    "serial": "rigd.drivers.serial.driver:SerialDriver",
    "modbus": "rigd.drivers.modbus.driver:ModbusDriver",
    "can": "rigd.drivers.can.driver:CanDriver",
}


def driver_class(kind: str) -> type[Driver]:
    """The Driver class for `kind`; raises DriverError naming the known kinds if there is none."""
    target = BUILTIN.get(kind)
    if target is None:
        for ep in entry_points(group="rigd.drivers"):
            if ep.name == kind:
                return ep.load()
        known = sorted(set(BUILTIN) | {ep.name for ep in entry_points(group="rigd.drivers")})
        raise DriverError(f"unknown driver kind {kind!r}; known: {', '.join(known)}")
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)
