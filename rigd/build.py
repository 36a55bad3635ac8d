"""From a validated Config to the loop's parts. The only place that knows both config and
implementations, so the CLI, replay and tools build runs the same way."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from rigd.drivers import driver_class
from rigd.drivers.base import Driver

from .runtime.clock import DeviceClock, VirtualClock, WallClock
from .config import Config
from .control import controllers
from .control.controllers import Controller
from .control.controllers.open_loop import OpenLoop
from .control.law import ControlLaw, Limits
from .control.metrics import TankStats
from .control.model import TankModel
from .control.observer import OutputDO
from .control.signals import Signal

if TYPE_CHECKING:
    from .api.commands import Controls
    from .api.server import Endpoint
    from .runtime.parts import LoopParts
    from .safety import Supervisor
    from .sinks.base import QueueSink


def model(cfg: Config) -> TankModel:
    m, n = cfg.model, cfg.rig.tanks
    return TankModel((m.k1, m.k3)[:n], (m.k2, m.k4)[:n])


def controller(cfg: Config, tm: TankModel) -> Controller:
    """The configured law ([controller] kind) with its own table of gains, from the registry."""
    c = cfg.controller
    return controllers.law(c.kind).make(c.gains(), tm, 1.0 / cfg.loop.rate_hz)


def law(cfg: Config) -> ControlLaw:
    """The control step: the [open_loop] signals until open_loop.until_s, then the configured
    law. An open-loop phase that lasts the run keeps its last tick open too: that tick's
    t = duration_s would otherwise close the loop for the one tick that ends the run."""
    n = cfg.rig.tanks
    tm = model(cfg)
    ol = cfg.open_loop
    until = ol.until_s if ol.until_s < cfg.rig.end_s else math.inf
    return ControlLaw(tm, OutputDO(cfg.observer.alpha), controller(cfg, tm),
                      Limits((cfg.pumps.u_min,) * n, (cfg.pumps.u_max,) * n),
                      x0=cfg.model.x0[:n], open_loop_until_s=until, open_loop=OpenLoop(n, ol))


def references(cfg: Config) -> list[Signal]:
    specs = (cfg.reference.tank1, cfg.reference.tank2)
    return [s.build() for s in specs[:cfg.rig.tanks]]


def clock(cfg: Config, driver: Driver | None = None) -> VirtualClock | WallClock | DeviceClock:
    lp = cfg.loop
    period = 1.0 / lp.rate_hz
    if lp.clock == "virtual":
        return VirtualClock(period, lp.speed)
    if lp.clock == "device":  # paced by the driver's sample clock (DeviceClock.start)
        return DeviceClock(period, driver, lp.device_timeout_s)
    return WallClock(period, lp.overrun, lp.spin_us * 1e-6)


def driver(cfg: Config) -> Driver:
    return driver_class(cfg.driver.kind)(cfg.driver, cfg.rig.tanks)


def tank_stats(cfg: Config) -> list[TankStats]:
    return [TankStats(tuple(cfg.metrics.window_s), cfg.metrics.sample_s)
            for _ in range(cfg.rig.tanks)]


def supervisor(cfg: Config, law: ControlLaw) -> Supervisor | None:
    """The safety supervisor for `law` ([safety]), or None when it is disabled."""
    from .safety.supervisor import supervisor as make

    return make(cfg.safety, cfg.rig.tanks, law, 1.0 / cfg.loop.rate_hz)


def log_meta(cfg: Config) -> dict:
    """What the log's /rig/config record carries, and the JSON Schema its channel declares."""
    from datetime import datetime, timezone

    from . import __version__
    from .config import dump
    from .config.record_schema import record_schema

    return {"rigd_version": __version__, "created_utc": datetime.now(timezone.utc).isoformat(),
            "config": cfg.model_dump(mode="json", by_alias=True), "toml": dump(cfg),
            "config_schema": record_schema()}


def sinks(cfg: Config) -> list[QueueSink]:
    """The sinks cfg asks for ([log], [rerun]), not started: the MCAP log first (it is closed
    last). Raises SinkError for a log that cannot be created, before the rig is touched."""
    virtual = cfg.loop.clock == "virtual"
    out: list[QueueSink] = []
    if cfg.log.enabled:
        from .sinks.mcap import DiskGuard, McapSink, default_path

        lg = cfg.log
        disk = DiskGuard(lg.warn_free_mb, lg.stop_free_mb) if lg.stop_free_mb > 0 else None
        out.append(McapSink(lg.path or default_path(cfg.controller.kind, lg.dir), cfg.rig.tanks,
                            virtual, log_meta(cfg), lg.flush_s, lg.compression,
                            queue_bytes=int(lg.queue_mb * 1e6), stall_s=lg.stall_s,
                            split=lg.split(), disk=disk, way_out_s=cfg.safety.shutdown_s))
    if cfg.rerun.mode != "off":
        from .sinks.rerun import RerunSink, decimation
        from .sinks.rerun_mode import parse

        r = cfg.rerun
        out.append(RerunSink(parse(r.mode), cfg.rig.tanks, virtual, decimation(cfg), r.bind))
    return out


def endpoint(cfg: Config) -> Endpoint | None:
    """The control endpoint ([api]), its sockets bound, or None when it is off for this run.
    Raises EndpointError for a socket that cannot be made safely (before the rig is touched)."""
    if not cfg.api.active(cfg.loop.clock, cfg.loop.speed):
        return None
    from .api.server import Endpoint

    return Endpoint(cfg.api)


def controls(cfg: Config, loop: LoopParts, sinks: list[QueueSink],
             service: bool = False) -> Controls | None:
    """The loop's command path, when the run has an endpoint, a [[commands]] schedule or is
    the daemon (`service`: a SIGHUP reload's changes and SIGUSR2's summary take it too)."""
    if not (service or cfg.commands or cfg.api.active(cfg.loop.clock, cfg.loop.speed)):
        return None
    from .api.commands import Controls

    log = next((s for s in sinks if getattr(s, "name", "") == "mcap"), None)
    return Controls(cfg, loop, model(cfg), log)
