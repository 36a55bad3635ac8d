"""A Modbus I/O module emulated with pymodbus's SimDevice: TCP on 127.0.0.1, or RTU on a pty.

Input points are refreshed from the plant on every read request; a write to the output points
commands the pumps and feeds the watchdog. Faults: exception (device failure responses),
silent (requests go unanswered), lost (the server or the serial line goes away), and on the
wire, after the request was served: garbage (every reply replaced by junk bytes), burst (one
reply replaced by junk, then normal), bad_checksum (RTU: every reply's CRC corrupted).
"""

from __future__ import annotations

import asyncio
import logging
import os
import random
import select
import socket
import threading
from pathlib import Path

from rigd.drivers.calibration import Calibration
from rigd.drivers.modbus import registers
from rigd.drivers.modbus.config import ModbusDriverConfig

from .pty_link import LinkError, PublishedPty, close_pty, open_pty
from .config import EmulatorConfig
from .rig import EmulatedRig, Log, stdout_log


def _servers() -> tuple[type, type]:
    """pymodbus's serial and TCP servers, imported without aiohttp. pymodbus.server's package
    imports its HTTP simulator, which imports aiohttp's web server where it is installed (the
    operator page's extra): about a third of an emulator process's start-up CPU, for a class
    the emulator never uses. aiohttp, absent from sys.modules while pymodbus.server is
    imported, is an ImportError to it (which it suppresses); the next import of aiohttp, the
    page's, loads it as ever."""
    import sys

    if "pymodbus.server" not in sys.modules and "aiohttp" not in sys.modules:
        sys.modules["aiohttp"] = None  # type: ignore[assignment] # import fails, as uninstalled
        try:
            import pymodbus.server
        finally:
            del sys.modules["aiohttp"]
    from pymodbus.server import ModbusSerialServer, ModbusTcpServer

    return ModbusSerialServer, ModbusTcpServer

READ_FC = (3, 4)


class ModbusEmulator:
    def __init__(self, cfg: ModbusDriverConfig, emu: EmulatorConfig, n: int,
                 log: Log = stdout_log) -> None:
        self.cfg, self.emu, self.n, self.log = cfg, emu, n, log
        self.rig = EmulatedRig(emu, n, log)
        self.levels, self.pumps = cfg.levels[:n], cfg.pumps[:n]
        self.cal = Calibration(self.levels, self.pumps)
        self._loop: asyncio.AbstractEventLoop | None = None  # made by start(), once it may serve
        self._thread: threading.Thread | None = None
        self._server = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._relay: _PtyRelay | None = None
        self._lost = False
        self._dog: asyncio.Task | None = None
        self._rng = random.Random(1)
        self._burst_done = False

    # ---- the register image ------------------------------------------------------------------
    def _size(self) -> int:
        return max(p.address + registers.WORDS[p.type] for p in [*self.levels, *self.pumps]) + 1

    async def _action(self, fc, start, address, count, regs, values):
        from pymodbus.constants import ExcCodes

        rig = self.rig
        fault = rig.fault()
        if fault == "exception":
            return ExcCodes.DEVICE_FAILURE
        if fault == "silent":
            await asyncio.sleep(3600.0)  # never answers; the client times out
        if fault == "lost" and not self._lost:
            self._lost = True
            self._loop.create_task(self._drop())
            await asyncio.sleep(3600.0)
        if values is None and fc in READ_FC:
            raw = self.cal.level_raw(rig.sample())
            for p, v in zip(self.levels, raw):
                if p.fc == fc:
                    regs[p.address - start:p.address - start + registers.WORDS[p.type]] = \
                        registers.encode(v, p.type, p.word_order)
        elif values is not None:
            image = list(regs)
            image[address - start:address - start + len(values)] = values
            hit = [p for p in self.pumps if address <= p.address < address + len(values)]
            if hit:
                raw = [registers.decode(image[p.address - start:p.address - start + 2],
                                        p.type, p.word_order) for p in self.pumps]
                rig.command(self.cal.pumps_from_raw(raw))
        return None

    def _on_wire(self, sending: bool, packet: bytes) -> bytes:
        """pymodbus's trace_packet hook: what actually goes out for a reply the server built."""
        fault = self.rig.fault() if sending else None
        if fault == "garbage" or (fault == "burst" and not self._burst_done):
            if fault == "burst":
                self._burst_done = True
                self.log(f"t={self.rig.now():.3f} fault: one reply replaced by junk")
            return self._rng.randbytes(len(packet))
        if fault == "bad_checksum":
            return packet[:-1] + bytes([packet[-1] ^ 0xFF])
        return packet

    async def _drop(self) -> None:
        self.log(f"t={self.rig.now():.3f} fault: link lost (server closed)")
        if self._relay is not None:
            self._relay.drop()
        await self._server.shutdown()

    # ---- serving -----------------------------------------------------------------------------
    async def _main(self) -> None:
        from pymodbus.simulator import DataType, SimData, SimDevice

        ModbusSerialServer, ModbusTcpServer = _servers()

        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
        c = self.cfg
        device = SimDevice(id=c.device_id, simdata=[SimData(
            address=0, count=self._size(), datatype=DataType.REGISTERS)], action=self._action)
        if c.transport == "tcp":
            self._server = ModbusTcpServer(device, address=("127.0.0.1", c.port),
                                           trace_packet=self._on_wire)
            where = f"tcp 127.0.0.1:{c.port}"
        else:
            self._server = ModbusSerialServer(device, port=self._relay.server_port,
                                              baudrate=c.baudrate, parity=c.parity,
                                              stopbits=c.stopbits, bytesize=c.bytesize,
                                              trace_packet=self._on_wire)
            where = f"rtu on {self._relay.client_port}, published at {self._relay.link}"
        await self._server.serve_forever(background=True)
        self._dog = self._loop.create_task(self._watchdog())
        self.log(f"modbus {where}, device id {c.device_id}; watchdog "
                 f"{self.emu.watchdog_s:g} s; ready")
        self._ready.set()

    async def _watchdog(self) -> None:
        while True:
            self.rig.poll_watchdog()
            await asyncio.sleep(0.02)

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._main())
        except BaseException as exc:  # reported by start()
            self._error = exc
            self._ready.set()
            return
        self._loop.run_forever()

    def start(self) -> str:
        """Serve in a thread; returns where. Raises LinkError if the TCP port is taken or the
        RTU link's path may not be published at (pty_link), OSError if serving fails."""
        c = self.cfg
        if c.transport == "tcp":
            _check_port_free(c.port)
        else:
            self._relay = _PtyRelay(Path(self.emu.link or c.serial_port))
        # after the refusals above: a loop made and never closed is torn down by the garbage
        # collector at exit, after its self-pipe, with a traceback on stderr
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, name="emu-modbus", daemon=True)
        self._thread.start()
        self._ready.wait(10.0)
        if self._error is not None:
            if self._relay is not None:
                self._relay.close()
            raise OSError(f"modbus emulator cannot serve: {self._error}")
        return self.cfg.where()

    def stop(self) -> None:
        async def down():
            if self._dog is not None:
                self._dog.cancel()
            if not self._lost and self._server is not None:
                await self._server.shutdown()
            for task in asyncio.all_tasks():  # requests a fault left hanging
                if task is not asyncio.current_task():
                    task.cancel()
        if self._thread is not None and self._thread.is_alive():
            asyncio.run_coroutine_threadsafe(down(), self._loop).result(5.0)
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(5.0)
        if self._relay is not None:
            self._relay.close()
        self.log(self.rig.summary())


class _PtyRelay:
    """Two pty pairs joined back to back (a null-modem cable): the server opens one slave, the
    driver the other, published at `link`. Bytes are copied unchanged in both directions."""

    def __init__(self, link: Path) -> None:
        self._a = PublishedPty(link)  # driver side; LinkError if link may not be published at
        self.link, self.client_port = link, self._a.name
        *self._b, self.server_port = open_pty()  # server side
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._copy, name="emu-pty-relay", daemon=True)
        self._thread.start()

    def _copy(self) -> None:
        ma, mb = self._a.master, self._b[0]
        peer = {ma: mb, mb: ma}
        while not self._stop.is_set():
            r, _, _ = select.select([ma, mb], [], [], 0.05)
            for fd in r:
                try:
                    data = os.read(fd, 4096)
                    os.write(peer[fd], data)
                except OSError:
                    pass  # the far side is not open yet (or just closed)

    def drop(self) -> None:
        """The line goes dead (both ptys closed); the published path stays held."""
        if not self._stop.is_set():
            self._stop.set()
            self._thread.join(1.0)
            close_pty(tuple(self._b))
            self._a.drop()

    def close(self) -> None:
        self.drop()
        self._a.close()


def _check_port_free(port: int) -> None:
    """LinkError if 127.0.0.1:port cannot be listened on (another emulator or server has it):
    the same bind the server does, said plainly (pymodbus only says it "could not listen")."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as asyncio's server does
        try:
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            raise LinkError(f"tcp 127.0.0.1:{port}: {exc.strerror} (another emulator or "
                            "server listens there?): choose another driver.port") from None
