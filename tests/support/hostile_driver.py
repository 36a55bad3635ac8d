"""A hostile third-party driver for the chaos tests (tests/support/chaos.py, tests/chaos/test_chaos.py).

Installed as the module `rigd_hostile` with a dist-info entry point (kind "hostile") on a
temporary path, like any plugin. Healthy, it is the simulated rig (rigd's sim driver inside);
from rig time `after_s` on it misbehaves as `mode` says. It notes, in the JSON-lines file
`trace`, when it started misbehaving and every time the pumps were commanded to 0 V
(time.monotonic(), the clock the chaos tool also uses), so the time to the safe state is
measured by the driver, not taken from rigd.
"""

from __future__ import annotations

import json
import math
import signal
import threading
import time
from typing import Literal, Sequence

from pydantic import BaseModel, ConfigDict

from rigd.drivers.base import Driver, Reading
from rigd.drivers.sim.config import SimDriverConfig
from rigd.drivers.sim.driver import SimDriver

Mode = Literal["ok", "raise", "block_read", "block_write", "block_masked", "block_safe",
               "none", "short", "wrong_type", "nan_time", "backwards", "slow_close"]


class HostileConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kind: Literal["hostile"]
    mode: Mode = "ok"
    after_s: float = 1.0  # rig time of the first misbehaving call
    open_s: float = 0.0  # open() takes this long (a slow device)
    trace: str = ""


class HostileDriver(Driver):
    kind = "hostile"
    config_model = HostileConfig

    def __init__(self, config: HostileConfig, n_tanks: int) -> None:
        self.cfg, self.n = config, n_tanks
        self.sim = SimDriver(SimDriverConfig(), n_tanks)
        self.bad = False
        self._forever = threading.Event()

    def _note(self, what: str, **extra) -> None:
        if self.cfg.trace:
            with open(self.cfg.trace, "a") as f:
                f.write(json.dumps({"what": what, "t": time.monotonic(), **extra}) + "\n")

    def _misbehave(self, t: float, call: str) -> bool:
        if not self.bad and t >= self.cfg.after_s and self.cfg.mode != "ok":
            self.bad = True
            self._note("fault", call=call, mode=self.cfg.mode)
        return self.bad

    def open(self) -> None:
        self._note("open")
        if self.cfg.open_s:
            time.sleep(self.cfg.open_s)
        self.sim.open()
        self._note("opened")

    def read(self, t: float) -> Reading:
        r = self.sim.read(t)
        m = self.cfg.mode
        if m in ("block_write", "slow_close") or not self._misbehave(t, "read"):
            return r
        if m == "raise":
            return {}["no such key"]  # a KeyError: not a DriverError
        if m in ("block_read", "block_safe"):
            self._forever.wait()
        if m == "block_masked":  # a C call that keeps the watchdog's signal out
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGUSR1})
            self._forever.wait()
        if m == "none":
            return None
        if m == "short":
            return Reading(r.t, r.levels[:-1])
        if m == "wrong_type":
            return Reading(r.t, [str(v) for v in r.levels])
        if m == "nan_time":
            return Reading(math.nan, r.levels)
        if m == "backwards":
            return Reading(r.t - 1.0, r.levels)
        return r

    def write(self, t: float, u: Sequence[float]) -> None:
        if self.cfg.mode == "block_write" and self._misbehave(t, "write"):
            self._forever.wait()
        if not any(u):
            self._note("zero", call="write")
        self.sim.write(t, u)

    def safe_state(self) -> None:
        self._note("zero", call="safe_state")
        if self.cfg.mode == "block_safe" and self.bad:
            self._forever.wait()
        self.sim.safe_state()

    def close(self) -> None:
        if self.cfg.mode == "slow_close":
            self._note("fault", call="close", mode="slow_close")
            self._forever.wait()
        self._note("closed")
