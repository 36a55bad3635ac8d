"""The driver interface: every rig I/O path (sim, serial DAQ, Modbus, CAN) behind one lifecycle.

open() -> activate() -> read()/write() per tick -> deactivate() -> close(), after
ros2_control's hardware interface; safe_state() puts the pumps at 0 V from any state and never
raises. Errors are typed (after python-can's hierarchy) so the daemon maps them to exit code 3.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar, Sequence

import cython
from rigd.errors import EXIT_DRIVER, RigdError

class DriverError(RigdError):
    """A driver or link fault: the daemon zeroes the pumps, logs it and exits with code 3."""

    exit_code = EXIT_DRIVER

    code = "driver"


class DriverConnectionError(DriverError):
    code = "connection"


class DriverTimeoutError(DriverError):
    code = "timeout"


class DriverProtocolError(DriverError):
    code = "protocol"


class DriverRangeError(DriverError):
    code = "range"


@cython.dataclasses.dataclass
@cython.cclass  # compiled (rigd/accel.py): an extension type, made in C by the sim driver
class Reading:
    """One sample of the rig: calibrated levels [cm] at driver time t [s] (rig time for the sim).
    Its fields are objects (base.pxd): whatever a driver puts in reaches the loop's boundary
    check, which names what is wrong."""

    t: float
    levels: list[float]
    status: str = "ok"
    stale: Sequence[bool] = ()  # per channel, True: no new sample since the last read


@cython.cclass  # compiled: an extension type, so a compiled driver (the sim's) can build on it
class Lifecycle:
    """The lifecycle's default steps (nothing to do) and the context manager, shared by Driver
    and by the sim driver, an extension type that cannot derive from an ABC (it registers as a
    Driver instead)."""

    __slots__ = ()

    def open(self) -> None:
        """Connect and configure the device; raise DriverError if it is absent or wrong."""

    def activate(self) -> None:
        """Start exchanging data (after open)."""

    def deactivate(self) -> None:
        """Stop exchanging data; pumps should already be at their safe state."""

    def close(self) -> None:
        """Release the device."""

    def __enter__(self) -> "Driver":
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.safe_state()
            self.deactivate()
        finally:
            self.close()


@cython.cclass  # compiled: read/write/safe_state are cpdef (base.pxd), so the loop calls a driver
# derived from it as C
class CompiledDriver(Lifecycle):
    """The base of rigd's own compiled drivers (the sim's): the loop calls their read and write
    as C, and a Python subclass's override as Python. It registers as a Driver; a third-party
    driver subclasses Driver and is called as Python."""

    __slots__ = ()

    def read(self, t: float) -> Reading:
        """The latest calibrated levels; t is the loop's rig time of this tick."""
        raise NotImplementedError(f"{type(self).__name__}.read")

    def write(self, t: float, u: Sequence[float]) -> None:
        """Command the pump voltages [V]."""
        raise NotImplementedError(f"{type(self).__name__}.write")

    def safe_state(self) -> None:
        """Pumps to 0 V, best effort, from any state; never raises."""
        raise NotImplementedError(f"{type(self).__name__}.safe_state")


class Driver(Lifecycle, ABC):
    """Base class of the rig drivers. Subclasses set `kind` and implement read/write."""

    kind: ClassVar[str] = ""
    # third-party drivers: a pydantic model validating their [driver] keys (None: kept as given)
    config_model: ClassVar[type | None] = None

    @abstractmethod
    def read(self, t: float) -> Reading:
        """The latest calibrated levels; t is the loop's rig time of this tick."""

    @abstractmethod
    def write(self, t: float, u: Sequence[float]) -> None:
        """Command the pump voltages [V]."""

    @abstractmethod
    def safe_state(self) -> None:
        """Pumps to 0 V, best effort, from any state; never raises."""


Driver.register(CompiledDriver)
