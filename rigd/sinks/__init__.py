"""Sinks: where the loop's per-tick records go (MCAP log, Rerun viewer), off the control tick.

Light on purpose: importing this package imports nothing else (the log writer's own process
imports rigd.sinks.mcap_writer through it, and needs neither the laws nor pydantic).
"""

from __future__ import annotations

__all__ = ["SinkError", "close_all", "log_only"]


def __getattr__(name: str):
    if name in __all__:
        from . import base

        return getattr(base, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
