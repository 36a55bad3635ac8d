"""A CAN I/O node emulated on any python-can bus (the `virtual` bus in-process for tests, vcan
or a real adapter elsewhere), or behind an emulated SLCAN adapter on a pty (interface "slcan":
a separate `rigd emulate` process, as with a USB-CAN adapter): sends its sensor frames every frame_period_s, takes command
frames, zeroes its pumps when they stop. Faults: silent, malformed (short sensor frames), lost
(off the bus), garbage (junk frames: random payloads and lengths on the sensor ids, and random
ids), burst (one period of garbage, then normal)."""

from __future__ import annotations

import random
import threading
import time

from rigd.drivers.calibration import Calibration
from rigd.drivers.can import frames
from rigd.drivers.can.config import CanDriverConfig

from .config import EmulatorConfig
from .rig import EmulatedRig, Log, stdout_log


class CanNodeEmulator:
    def __init__(self, cfg: CanDriverConfig, emu: EmulatorConfig, n: int,
                 log: Log = stdout_log) -> None:
        self.cfg, self.emu, self.n, self.log = cfg, emu, n, log
        self.rig = EmulatedRig(emu, n, log)
        self.levels, self.pumps = cfg.levels[:n], cfg.pumps[:n]
        self.cal = Calibration(self.levels, self.pumps)
        self._cmd_len = frames.frame_lengths(self.pumps)
        self._ext = {s.id: s.extended for s in self.levels}
        self._level_len = frames.frame_lengths(self.levels)
        self._raw_cmd = [0.0] * n
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.bus = None
        self._off = False
        self._rng = random.Random(1)
        self._burst_done = False

    def start(self) -> str:
        import can

        c = self.cfg
        if c.interface == "slcan":  # play the USB-CAN adapter too, on a pty at the channel
            from pathlib import Path

            from .slcan_adapter import SlcanAdapter

            self.bus = SlcanAdapter(Path(self.emu.link or c.channel))
        else:
            try:
                self.bus = can.Bus(**c.bus_kwargs())
            except (can.CanError, ValueError, ImportError, NotImplementedError) as exc:
                raise OSError(f"CAN node cannot open {c.where()}: {exc}") from None
        self._msg = can.Message
        self._thread = threading.Thread(target=self._serve, name="emu-can", daemon=True)
        self._thread.start()
        self.log(f"CAN node on {c.where()}, sensor frames every "
                 f"{self.emu.frame_period_s * 1e3:g} ms; watchdog {self.emu.watchdog_s:g} s; "
                 "ready")
        return c.where()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None
        self.log(self.rig.summary())

    def _serve(self) -> None:
        rig, period = self.rig, self.emu.frame_period_s
        nxt = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= nxt:
                nxt += period
                if nxt < now:
                    nxt = now + period
                rig.poll_watchdog()
                fault = rig.fault()
                if fault == "lost":
                    if not self._off:
                        self._off = True
                        self.log(f"t={rig.now():.3f} fault: node off the bus")
                    continue  # off the bus, still powered: only the watchdog runs
                if fault == "garbage" or (fault == "burst" and not self._burst_done):
                    self._send_junk(fault)
                elif fault != "silent":
                    self._send_sensors(fault == "malformed")
            msg = self.bus.recv(timeout=max(0.0, nxt - time.monotonic()))
            if msg is not None and not self._off:
                self._on_command(msg)

    def _send_sensors(self, malformed: bool) -> None:
        raw = self.cal.level_raw(self.rig.sample())
        for fid, data in frames.pack(self.levels, raw, self._level_len).items():
            if malformed:
                data = data[:1]
            self.bus.send(self._msg(arbitration_id=fid, data=data, is_extended_id=self._ext[fid]))

    def _send_junk(self, fault: str) -> None:
        if fault == "burst":
            self._burst_done = True
            self.log(f"t={self.rig.now():.3f} fault: one burst of junk frames")
        rng = self._rng
        for fid in [*self._level_len, rng.randrange(0x800)]:
            self.bus.send(self._msg(arbitration_id=fid, data=rng.randbytes(rng.randrange(9)),
                                    is_extended_id=self._ext.get(fid, False)))

    def _on_command(self, msg) -> None:
        need = self._cmd_len.get(msg.arbitration_id)
        if need is None or len(msg.data) < need or msg.is_error_frame:
            return
        for i, s in enumerate(self.pumps):
            if s.id == msg.arbitration_id:
                self._raw_cmd[i] = frames.unpack(msg.data, s)
        self.rig.command(self.cal.pumps_from_raw(self._raw_cmd))
