"""Config of the safety supervisor ([safety]); defaults fit the 33-230 rig at 100 Hz.

Every check can be switched off by setting its threshold to 0 where that is noted; the policy
says what a trip does: stop (exit 4) or hold the pumps at 0 V and resume once healthy.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from rigd.control.bounds import LEVEL_CM, VOLTS, WAIT_S, YEAR_S
from rigd.control.params import At, Params, ordered


class SafetyConfig(Params):
    enabled: bool = Field(True, description="false: no supervisor at all (offline studies "
                          "only): refused with any driver but sim, unless the command line says "
                          "--allow-unsupervised-hardware")
    policy: Literal["stop", "hold"] = Field(
        "stop", description="on a trip: stop the run (exit 4), or hold the pumps at 0 V and "
        "resume when every check has passed for resume_s")
    resume_s: float = Field(2.0, ge=0.0, le=3600.0, description="hold policy: healthy time "
                            "before resuming [s], at most an hour")
    # pump command filter (after the law's own saturation)
    u_min: float | None = Field(None, ge=-VOLTS, le=VOLTS, description="lowest pump voltage "
                                "sent to the driver [V]; default: [pumps] u_min")
    u_max: float | None = Field(None, ge=-VOLTS, le=VOLTS, description="highest pump voltage "
                                "sent to the driver [V]; default: [pumps] u_max")
    slew_v_s: float = Field(0.0, ge=0.0, le=1e6, description="pump slew limit [V/s], 0 = none")
    # level limits
    level_high: float = Field(28.0, ge=-LEVEL_CM, le=LEVEL_CM, description="high-level trip "
                              "[cm], below the overflow")
    level_hysteresis: float = Field(1.0, ge=0.0, le=LEVEL_CM, description="hold policy: resume "
                                    "only below level_high - this [cm]")
    dry_u: float = Field(10.0, gt=0.0, le=VOLTS, description="dry-run guard: a pump at or "
                         "above this [V] ...")
    dry_s: float = Field(10.0, ge=0.0, le=YEAR_S, description="... for this long [s] (0 = "
                         "guard off) ...")
    dry_rise_cm: float = Field(0.5, ge=0.0, le=LEVEL_CM, description="... must raise its "
                               "level by this [cm]")
    # sensor plausibility
    y_min: float = Field(-1.0, ge=-LEVEL_CM, le=LEVEL_CM, description="lowest plausible "
                         "level reading [cm]")
    y_max: float = Field(35.0, ge=-LEVEL_CM, le=LEVEL_CM, description="highest plausible "
                         "level reading [cm]")
    rate_cm_s: float = Field(5.0, ge=0.0, le=1e6, description="largest plausible level rate "
                             "[cm/s], 0 = no rate check")
    jump_cm: float = Field(2.0, ge=0.0, le=LEVEL_CM, description="allowance for noise and "
                           "steps on top of the rate [cm] (the paper's (79) steps by 1.5 cm)")
    bad_samples: int = Field(3, ge=1, le=1000, description="consecutive implausible samples "
                             "that trip; fewer hold the last command (at most 1000)")
    stale_s: float = Field(0.2, ge=0.0, le=WAIT_S, description="oldest acceptable sample [s], "
                           "0 = no check; at most a minute (bounds.WAIT_S)")
    stuck_s: float = Field(5.0, ge=0.0, le=YEAR_S, description="a reading unchanged this long "
                           "[s] ...")
    stuck_du: float = Field(1.0, ge=0.0, le=VOLTS, description="... while its pump moved by "
                            "this [V] is stuck (0 s = no check)")
    # controller
    gain_max: float = Field(1e4, gt=0.0, le=1e12, description="trip when an adaptive gain "
                            "exceeds this")
    # the loop itself
    watchdog_s: float = Field(1.0, ge=0.0, le=WAIT_S, description="a driver call (the tick's "
                              "read to write) that has not returned after this [s] is a link "
                              "fault, on every clock: pumps to 0 V, exit 3; and on the wall "
                              "clock a tick that starts this late trips (0 = off); it also "
                              "bounds each driver call on the way out; at most a minute "
                              "(bounds.WAIT_S)")
    on_log_failure: Literal["stop", "continue"] = Field(
        "stop", description="the MCAP log dies mid-run (disk full, unwritable): stop safely "
        "(pumps 0 V, exit 4), or go on controlling without a log; either way it is an event")
    ramp_down_s: float = Field(0.0, ge=0.0, le=WAIT_S, description="SIGINT/SIGTERM/SIGQUIT "
                               "(a stop): ramp the pumps to 0 V over this [s] before the safe "
                               "state; 0 = at once; a second signal ends the ramp at the next "
                               "tick. At most a minute: a stopping rig must reach 0 V well "
                               "before systemd's 90 s stop timeout kills it")
    shutdown_s: float = Field(10.0, gt=0.0, le=WAIT_S, description="the way out's deadline for "
                              "the sinks [s]: log writer, feeder and viewer threads not done by "
                              "then (or stalled for log.stall_s) are abandoned, with an error "
                              "event and the samples lost")

    def pump_range(self, u_min: float, u_max: float) -> tuple[float, float]:
        """The pump range the supervisor enforces: u_min/u_max, or where unset the given
        pump range ([pumps])."""
        return (self.u_min if self.u_min is not None else u_min,
                self.u_max if self.u_max is not None else u_max)

    def level_range(self) -> tuple[float, float]:
        """The levels a reference may ask for [cm]: from y_min (the lowest plausible reading)
        to level_high (the trip); a reference outside asks for a level the supervisor trips on
        or never sees."""
        return self.y_min, self.level_high

    @model_validator(mode="after")
    def _order(self) -> "SafetyConfig":
        ordered(self, "u_min", "u_max")
        ordered(self, "y_min", "y_max")
        if not self.y_min < self.level_high <= self.y_max:
            raise At("level_high", f"must lie in (y_min, y_max] = ({self.y_min}, {self.y_max}], "
                     f"got {self.level_high}")
        return self
