"""The [log] and [rerun] config sections (kept here, with the sinks they configure)."""

from __future__ import annotations

import os
from typing import Literal

from pydantic import Field, field_validator

from rigd.control.bounds import RATE_HZ
from rigd.control.params import Params, Text

from .rerun_mode import MODES, parse


class LogConfig(Params):
    """Every tick to MCAP. CLI: --log PATH, --no-log."""

    enabled: bool = True
    path: Text = Field("", description="log file; empty = <dir>/<UTC timestamp>-<controller>.mcap")
    dir: Text = Field(default_factory=lambda: os.environ.get("RIGD_LOG_DIR", "runs"),
                     description="directory of the default log file name (default: "
                     "$RIGD_LOG_DIR, else runs/)")
    flush_s: float = Field(0.5, gt=0.0, le=0.9, description="wall seconds between chunk flushes: "
                           "at most this plus 0.1 s of samples is lost if the daemon is killed")
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    queue_batches: int = Field(64, ge=2, le=600, description="bounded sink queue, in batches "
                               "of 0.1 s (wall clock; a full queue drops and counts, never "
                               "waits); at most 600, a minute of samples")


class RerunConfig(Params):
    """Live viewer stream, decimated. CLI: --rerun MODE."""

    mode: str = Field("off", description=MODES)
    rate_hz: float = Field(50.0, ge=0.1, le=RATE_HZ, description="viewer stream rate, 0.1 Hz "
                           "to the top loop rate; MCAP keeps the full rate")
    bind: Text = Field("127.0.0.1", description="serve mode: interface to listen on; anything but "
                      "loopback exposes the stream to the network (a warning event says so)")

    @field_validator("mode")
    @classmethod
    def _mode(cls, v: str) -> str:
        parse(v)
        return v
