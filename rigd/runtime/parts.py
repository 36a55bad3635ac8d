"""What a Loop is built from, gathered before it exists: the driver, law, references, clock,
sinks, supervisor and result, with the run's event path and its stop requests.

The command path (rigd.api.commands) and the daemon's housekeeping (rigd.service.daemon) are
built from these parts, then handed to the Loop's constructor with them: the loop is built once,
whole, and nothing reaches into it afterwards. Events, stop requests and the ramp length a
reload changes go through the parts, which the loop shares.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from .loop import Event, RunResult, Sink, default_late_ns


@dataclass(eq=False)
class LoopParts:
    driver: Any  # rigd.drivers.base.Driver
    law: Any  # rigd.control.law.ControlLaw (the loop checks the type: it calls it as C)
    refs: list  # a Signal per tank
    clock: Any  # virtual, wall or device (rigd.runtime.clock)
    duration_s: float
    period_s: float
    tank_stats: list  # a TankStats per tank
    sinks: list[Sink] = field(default_factory=list)
    late_threshold_s: float | None = None
    progress: Callable[[float, float, RunResult], None] | None = None
    progress_s: float = 2.0
    supervisor: Any = None  # rigd.safety.supervisor.Supervisor: checks each reading, filters u
    ramp_down_s: float = 0.0
    watchdog_s: float = 1.0  # a driver call longer than this is a link fault (0: off)
    result: RunResult | None = None  # the run's result (one made for tank_stats if None)
    # stop_requested and forced, each read from a slot (the tick reads the first every tick)
    stop: list[str | None] = field(default_factory=lambda: [None], init=False)
    force_slot: list[str | None] = field(default_factory=lambda: [None], init=False)

    def __post_init__(self) -> None:
        self.refs, self.sinks = list(self.refs), list(self.sinks)
        if self.result is None:
            self.result = RunResult(tanks=self.tank_stats)
        if self.supervisor is not None:
            self.supervisor.bind(self.event)

    @property
    def late_ns(self) -> int:
        return (int(self.late_threshold_s * 1e9) if self.late_threshold_s is not None
                else default_late_ns(self.period_s))

    @property
    def call_s(self) -> float:
        """The bound of each driver call on the way out."""
        return self.watchdog_s or 1.0

    def event(self, t: float, severity: str, code: str, message: str) -> None:
        self.result.events.append(Event(t, severity, code, message))
        for s in self.sinks:
            s.event(t, severity, code, message)

    @property
    def stop_requested(self) -> str | None:
        """Why the run is to stop (a signal's name, a stop command); None: run."""
        return self.stop[0]

    def request_stop(self, why: str) -> None:
        self.stop[0] = why

    @property
    def forced(self) -> str | None:
        """A second signal: no ramp, no waiting on the way out."""
        return self.force_slot[0]

    def force(self, why: str) -> None:
        self.force_slot[0] = why

    def set_ramp_down(self, ramp_down_s: float) -> None:
        """A reload's new [safety] ramp_down_s, for a stop that has not begun."""
        self.ramp_down_s = ramp_down_s
