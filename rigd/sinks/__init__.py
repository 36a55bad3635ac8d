"""Sinks: where the loop's per-tick records go (MCAP log, Rerun viewer), off the control tick.

Light on purpose: importing this package imports no heavy library (mcap, rerun, numpy).
"""

from __future__ import annotations

from .base import SinkError, close_all, log_only

__all__ = ["SinkError", "close_all", "log_only"]
