"""The serial DAQ firmware (PROTOCOL.md) emulated on a pty pair; the slave's path is published
as a symlink at the configured link, so the driver opens it like a USB serial port."""

from __future__ import annotations

import os
import random
import select
import threading
from pathlib import Path

from rigd.drivers.calibration import Calibration
from rigd.drivers.serial import protocol
from rigd.drivers.serial.config import SerialDriverConfig

from .pty_link import PublishedPty
from .config import EmulatorConfig
from .rig import EmulatedRig, Log, stdout_log

VERSION = "1"


class SerialDaqEmulator:
    """Answers I/R/W requests from its plant; zeroes its pumps when commands stop."""

    def __init__(self, cfg: SerialDriverConfig, emu: EmulatorConfig, n: int,
                 log: Log = stdout_log) -> None:
        self.cfg, self.emu, self.n, self.log = cfg, emu, n, log
        self.rig = EmulatedRig(emu, n, log)
        self.cal = Calibration(cfg.levels[:n], cfg.pumps[:n])
        self.link = Path(emu.link or cfg.port)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._pty: PublishedPty | None = None
        self._rng = random.Random(1)
        self._burst_done = False

    def start(self) -> str:
        """Create the pty, publish it, serve in a thread; returns the published path. Raises
        LinkError if the link's path may not be published at (pty_link)."""
        self._pty = PublishedPty(self.link)
        self._thread = threading.Thread(target=self._serve, name="emu-serial", daemon=True)
        self._thread.start()
        self.log(f"serial DAQ on {self._pty.name}, published at {self.link}; watchdog "
                 f"{self.emu.watchdog_s:g} s; ready")
        return str(self.link)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self._pty is not None:
            self._pty.close()
        self.log(self.rig.summary())

    def _serve(self) -> None:
        buf = b""
        rig, pty = self.rig, self._pty
        while not self._stop.is_set():
            r = select.select([pty.master], [], [], 0.02)[0] if pty.master >= 0 else \
                self._stop.wait(0.02)
            rig.poll_watchdog()
            if pty.master < 0:
                continue  # link lost: the firmware's watchdog still runs
            if rig.fault() == "lost":
                self.log(f"t={rig.now():.3f} fault: link lost (pty closed)")
                pty.drop()
                continue
            if not r:
                continue
            try:
                buf += os.read(pty.master, 4096)
            except OSError:
                continue  # no slave open right now (the daemon has not opened it yet)
            while b"\n" in buf:
                line, _, buf = buf.partition(b"\n")
                reply = self._answer(line)
                if reply:
                    os.write(pty.master, reply)
            if len(buf) > protocol.MAX_LINE:
                buf = buf[-protocol.MAX_LINE:]

    def _answer(self, line: bytes) -> bytes:
        rig = self.rig
        fault = rig.fault()
        if not line.strip(b"\r"):
            return b""  # an empty line is ignored
        try:
            f = protocol.decode(line)
        except protocol.FrameError as exc:
            return protocol.encode("E", "-", "CHK" if exc.kind == "checksum" else "FRM")
        if len(f) < 2:
            return protocol.encode("E", "-", "FRM")  # no sequence number
        seq = f[1]
        if fault == "silent":
            return b""
        if fault == "garbage":
            return bytes(self._rng.randrange(32, 127) for _ in range(40)).replace(b"$", b"#") + b"\n"
        if fault == "error":
            return protocol.encode("E", seq, "ADC")
        reply = self._dispatch(f, seq)
        if fault == "bad_checksum":
            return reply[:-3] + (b"00" if reply[-3:-1] != b"00" else b"FF") + b"\n"
        if fault == "burst" and not self._burst_done:
            self._burst_done = True
            self.log(f"t={rig.now():.3f} fault: one burst of garbage")
            return bytes(self._rng.randrange(0, 256) for _ in range(64)) + b"\n" + reply
        return reply

    def _dispatch(self, f: list[str], seq: str) -> bytes:
        rig, n = self.rig, self.n
        flags = f"{int(rig.tripped):X}"
        cmd = f[0]
        if cmd == "I":
            return protocol.encode("I", seq, protocol.FIRMWARE, VERSION, n, n)
        if cmd == "R":
            raw = protocol.counts(self.cal.level_raw(rig.sample()))
            return protocol.encode("D", seq, flags, *raw)
        if cmd == "W":
            values = f[2:]
            if len(values) != n or not all(v.isascii() and v.isdigit() for v in values):
                return protocol.encode("E", seq, "ARG")  # exactly n decimal counts
            raw = [int(v) for v in values]
            if any(r > protocol.RAW_MAX for r in raw):
                return protocol.encode("E", seq, "ARG")
            rig.command(self.cal.pumps_from_raw(raw))
            return protocol.encode("A", seq, flags)
        return protocol.encode("E", seq, "CMD")
