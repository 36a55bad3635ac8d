"""What several tests do with a log: wait for a growing one to hold n samples, and keep the
summary fields replay recomputes from the samples (to compare a live run with its replay)."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest

from rigd.logs.parts import read_log

# what replay recomputes from the samples; the rest describes the live process (wall time,
# CPU, real-time settings), which replay takes from the log's clock or leaves empty
RECOMPUTED = {"controller", "ticks", "late_ticks", "skipped_ticks", "lateness_us", "compute_us",
              "phases_us", "tanks", "rate_hz", "clock", "rig_time_s", "ss_window_s",
              "norm_sample_s", "stop_reason", "exit_code", "events", "events_omitted",
              "commands_omitted", "log_dropped"}


def comparable(s):
    out = {k: v for k, v in s.items() if k in RECOMPUTED}
    assert out.keys() == RECOMPUTED
    out["phases_us"] = {k: v for k, v in s["phases_us"].items() if k != "sink"}
    return out


def wait_for_samples(path: Path, n: int, proc: subprocess.Popen) -> None:
    """Poll the growing log until it holds n samples (a safety net of 120 s, not a timing test)."""
    for _ in range(1200):
        assert proc.poll() is None, "the daemon ended early"
        if path.exists() and path.stat().st_size > 0:
            try:
                if len(read_log(path).samples) >= n:
                    return
            except Exception:  # noqa: BLE001 - the header may be half written
                pass
        time.sleep(0.1)
    pytest.fail(f"the log never reached {n} samples")
