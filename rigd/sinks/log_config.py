"""The [log] and [rerun] config sections (kept here, with the sinks they configure)."""

from __future__ import annotations

import os
from typing import Literal

from pydantic import Field, field_validator, model_validator

from rigd.control.bounds import RATE_HZ, WAIT_S, YEAR_S
from rigd.control.params import Params, Text

from .rerun_mode import MODES, parse


MB = 1e9  # any size in MB: a petabyte
SPLIT_MIN_MB = 0.2  # each part carries about 0.1 MB of its own (schemas, config, summary)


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
    queue_mb: float = Field(16.0, ge=0.1, le=1024.0, description="the log's queue between "
                            "the tick and the writer, bounded by bytes [MB] (wall clock: a "
                            "full queue drops and counts, never waits; the way out's last "
                            "sample and events have room reserved beyond it; virtual clock: "
                            "at most 1 MB, the loop waits for the writer)")
    stall_s: float = Field(2.0, gt=0.0, le=WAIT_S, description="a log writer that makes no "
                           "progress (no CPU time) for this long [s] while data waits for it "
                           "has failed (stopped or hung): the loop stops waiting for it "
                           "([safety] on_log_failure decides)")
    # split logs and retention (docs/service.md): a split log is a directory of files
    split_s: float = Field(0.0, ge=0.0, le=YEAR_S, description="start a new file every this "
                           "many seconds of rig time, 0 = no split by time")
    split_mb: float = Field(0.0, ge=0.0, le=MB, description="start a new file when the open "
                            f"one reaches this size [MB], at least {SPLIT_MIN_MB:g}; 0 = no "
                            "split by size")
    keep_files: int = Field(0, ge=0, le=1_000_000, description="split log: keep at most this "
                            "many files, the open one included, deleting the oldest sealed "
                            "ones (the newest sealed one is always kept: at least 2); 0 = all")
    keep_mb: float = Field(0.0, ge=0.0, le=MB, description="split log: keep at most this many "
                           "MB of files in all, at least twice split_mb (the newest sealed "
                           "file is always kept); 0 = no limit")
    keep_s: float = Field(0.0, ge=0.0, le=YEAR_S, description="split log: delete sealed files "
                          "whose last sample is older than this [wall s] (the newest sealed "
                          "one is always kept); 0 = no limit")
    warn_free_mb: float = Field(1000.0, ge=0.0, le=MB, description="free space on the log's "
                                "file system below this [MB]: a warning event")
    stop_free_mb: float = Field(200.0, ge=0.0, le=MB, description="free space below this "
                                "[MB]: a safe stop (exit 4) before the disk is full; 0 = no "
                                "guard")

    @field_validator("split_mb")
    @classmethod
    def _split_mb(cls, v: float) -> float:
        if 0.0 < v < SPLIT_MIN_MB:
            raise ValueError(f"a split size must be 0 (no split by size) or at least "
                             f"{SPLIT_MIN_MB:g} MB: each file carries about 0.1 MB of its own")
        return v

    @field_validator("keep_files")
    @classmethod
    def _keep_files(cls, v: int) -> int:
        if v == 1:
            raise ValueError("keep_files = 1 would keep only the open file, which holds next "
                             "to nothing just after a roll: 0 (all) or at least 2")
        return v

    @model_validator(mode="after")
    def _keep_mb(self) -> "LogConfig":
        if self.split_mb and 0.0 < self.keep_mb < 2 * self.split_mb:
            raise ValueError(f"keep_mb = {self.keep_mb:g} is less than two files of split_mb "
                             f"= {self.split_mb:g}: retention always keeps the open file and "
                             f"the newest sealed one (0 = no limit)")
        return self

    def split(self):
        """The writer's split and retention settings (rigd.sinks.mcap.Split)."""
        from .mcap import Split

        return Split(self.split_s, int(self.split_mb * 1e6), self.keep_files,
                     int(self.keep_mb * 1e6), self.keep_s)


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
