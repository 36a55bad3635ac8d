"""rigd's rig drivers, found by kind through rigd.plugins.Registry: the built-ins below, or
third-party ones registered in the entry-point group `rigd.drivers`, each naming a Driver
subclass whose `config_model` (a pydantic model with a `kind` field) validates its [driver]
section; the config schema builds [driver] from config_models(). Backends import their heavy
libraries only when opened."""

from __future__ import annotations

from typing import Any

from rigd.errors import EXIT_USAGE
from rigd.plugins import Registry

from .base import Driver, DriverError


class UnknownDriver(DriverError, LookupError):
    """No built-in driver and no installed entry point has this kind, or its entry is no
    Driver with a config model: bad input (exit 2), found before any hardware is touched."""

    exit_code = EXIT_USAGE

BUILTIN = {
    "sim": "rigd.drivers.sim.driver:SimDriver",
    "serial": "rigd.drivers.serial.driver:SerialDriver",
    "modbus": "rigd.drivers.modbus.driver:ModbusDriver",
    "can": "rigd.drivers.can.driver:CanDriver",
}
GROUP = "rigd.drivers"


def _has_config_model(cls: type[Driver]) -> str | None:
    from pydantic import BaseModel

    model = cls.config_model
    if not (isinstance(model, type) and issubclass(model, BaseModel)
            and "kind" in model.model_fields):
        return ("its config_model is not a pydantic model with a `kind` field (the model of "
                "its [driver] section)")
    return None


REGISTRY: Registry[type[Driver]] = Registry("driver", GROUP, BUILTIN, Driver, UnknownDriver,
                                            check=_has_config_model, subclass=True)


def kinds() -> tuple[str, ...]:
    """Every known driver kind: the built-ins in their order, then installed plugins by name."""
    return REGISTRY.kinds()


def driver_class(kind: str) -> type[Driver]:
    """The Driver class for `kind`; UnknownDriver names the known kinds if there is none."""
    return REGISTRY.get(kind)


def config_models() -> dict[str, Any]:
    """kind -> the config model of its [driver] section, for every known kind."""
    return {kind: driver_class(kind).config_model for kind in kinds()}
