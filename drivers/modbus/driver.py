"""Modbus driver: per tick one read request per register block and one write per block.

pymodbus 3.16 facts this relies on (client/base.py, transaction/transaction.py): `device_id=`
names the unit; an unanswered request raises ModbusIOException, and so does an answer that does
not decode, while junk that never frames is dropped until the request times out; a dropped
connection raises ConnectionException, a socket error may come through as a bare OSError; an
exception response comes back as a PDU whose isError() is true; the response's function code is
not checked against the request's. So the driver checks the function code itself, and counts
the bytes that came back (the client's trace_packet hook) to tell a silent device (timeout)
from one answering junk (protocol).
"""

from __future__ import annotations

import logging
from typing import Sequence

from ..base import (Driver, DriverConnectionError, DriverProtocolError, DriverTimeoutError,
                    Reading)
from ..calibration import Calibration
from . import registers
from .config import ModbusDriverConfig

EXCEPTION_NAMES = {1: "illegal function", 2: "illegal address", 3: "illegal value",
                   4: "device failure", 5: "acknowledge", 6: "device busy",
                   10: "gateway path unavailable", 11: "gateway target failed to respond"}


class ModbusDriver(Driver):
    kind = "modbus"
    config_model = ModbusDriverConfig

    def __init__(self, config: ModbusDriverConfig, n_tanks: int) -> None:
        self.config, self.n = config, n_tanks
        self.levels = config.levels[:n_tanks]
        self.pumps = config.pumps[:n_tanks]
        self.cal = Calibration(self.levels, self.pumps)
        self.read_blocks, self.read_where = registers.plan(self.levels)
        self.write_blocks, self.write_where = registers.plan(self.pumps, max_gap=1)  # no gaps written
        self._read_what = [f"read fc{b.fc} {b.start}+{b.count}" for b in self.read_blocks]
        self._write_what = [f"write fc{b.fc} {b.start}+{b.count}" for b in self.write_blocks]
        self._client = None
        self._io_error: type[BaseException] = OSError
        self._conn_error: type[BaseException] = OSError
        self._modbus_error: type[BaseException] = OSError
        self._rx = 0  # bytes received for the request in flight (the trace_packet hook)
        self.resyncs = 0  # requests answered only after a re-send (retries), for diagnostics

    def open(self) -> None:
        from pymodbus import exceptions
        from pymodbus.client import ModbusSerialClient, ModbusTcpClient

        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)  # faults reach us as errors
        self._io_error = exceptions.ModbusIOException
        self._conn_error = exceptions.ConnectionException
        self._modbus_error = exceptions.ModbusException
        c = self.config
        common = dict(timeout=c.timeout_s, retries=c.retries, reconnect_delay=0.0,
                      trace_packet=self._on_wire)
        if c.transport == "tcp":
            self._client = ModbusTcpClient(c.host, port=c.port, **common)
        else:
            self._client = ModbusSerialClient(c.serial_port, baudrate=c.baudrate,
                                              parity=c.parity, stopbits=c.stopbits,
                                              bytesize=c.bytesize, **common)
        if not self._client.connect():
            raise DriverConnectionError(f"{c.where()}: cannot connect (is the module powered "
                                        "and on this address / port?)")
        try:
            self._read_raw()
        except DriverTimeoutError as exc:
            raise DriverConnectionError(f"{c.where()}: no answer from the device ({exc})") from None

    def _on_wire(self, sending: bool, data: bytes) -> bytes:
        if not sending:  # the receive buffer so far, for the request in flight
            self._rx = len(data)
        return data

    def _call(self, what: str, fc: int, fn, *args, **kw):
        """One request; pymodbus outcomes mapped onto the typed driver errors."""
        self._rx = 0
        try:
            rr = fn(*args, device_id=self.config.device_id, **kw)
        except self._io_error as exc:
            if self._rx:
                raise DriverProtocolError(f"{self.config.where()}: {what}: {self._rx} bytes "
                                          f"came back, no valid answer ({exc})") from None
            raise DriverTimeoutError(f"{self.config.where()}: {what}: no answer within "
                                     f"{self.config.timeout_s * 1e3:g} ms ({exc})") from None
        except self._conn_error as exc:
            raise DriverConnectionError(f"{self.config.where()}: {what}: link lost "
                                        f"({exc})") from None
        except self._modbus_error as exc:
            raise DriverProtocolError(f"{self.config.where()}: {what}: {exc}") from None
        except OSError as exc:
            raise DriverConnectionError(f"{self.config.where()}: {what}: {exc}") from None
        if rr.isError():
            code = getattr(rr, "exception_code", None)
            raise DriverProtocolError(f"{self.config.where()}: {what}: exception response "
                                      f"{code} ({EXCEPTION_NAMES.get(code, 'unknown')})")
        if rr.function_code != fc:
            raise DriverProtocolError(f"{self.config.where()}: {what}: answered with function "
                                      f"code {rr.function_code}")
        self.resyncs += rr.retries
        return rr

    def _read_raw(self) -> list[float]:
        cl = self._client
        data = []
        for b, what in zip(self.read_blocks, self._read_what):
            fn = cl.read_input_registers if b.fc == 4 else cl.read_holding_registers
            regs = self._call(what, b.fc, fn, b.start, count=b.count).registers
            if len(regs) < b.count:
                raise DriverProtocolError(f"{self.config.where()}: {what}: {len(regs)} "
                                          "registers in the answer")
            data.append(regs)
        out = []
        for p, (bi, off) in zip(self.levels, self.read_where):
            out.append(registers.decode(data[bi][off:off + 2], p.type, p.word_order))
        return out

    def read(self, t: float) -> Reading:
        return Reading(t, self.cal.levels(self._read_raw()))

    def write(self, t: float, u: Sequence[float]) -> None:
        raw = self.cal.pump_raw(u)
        blocks = [[0] * b.count for b in self.write_blocks]
        for p, (bi, off), v in zip(self.pumps, self.write_where, raw):
            blocks[bi][off:off + registers.WORDS[p.type]] = registers.encode(v, p.type,
                                                                             p.word_order)
        cl = self._client
        for b, regs, what in zip(self.write_blocks, blocks, self._write_what):
            if b.fc == 6:
                self._call(what, 6, cl.write_register, b.start, regs[0])
            else:
                self._call(what, 16, cl.write_registers, b.start, regs)

    def safe_state(self) -> None:
        """0 V to every pump block: bounded by the requests' timeouts (link_fault_bound_s)."""
        if self._client is None:
            return
        try:
            self.write(0.0, [0.0] * self.n)
        except Exception:  # noqa: BLE001 - never raises
            pass  # best effort: the module's own output watchdog takes over

    def close(self) -> None:
        client, self._client = self._client, None
        if client is not None:
            try:
                client.close()
            except OSError as exc:  # pyserial's SerialException is one
                raise DriverConnectionError(f"{self.config.where()}: close: {exc}") from None
