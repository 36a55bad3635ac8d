"""rigd.logs: a run's MCAP log from Python, for notebooks, scripts and rigd's own offline tools.

    import rigd.logs
    run = rigd.logs.load("runs/step.mcap")    # a file, a split run's directory, or --log's name
    run["y1"], run.t                          # numpy arrays, one value per logged tick
    run.events, run.commands, run.marks       # what happened, applied commands, operator notes
    run.summary(window=(179, 300))            # the run summary's metrics over any window
    df = run.to_pandas()                      # a DataFrame indexed by rig time [s]

A log is read whole, cut off or damaged (rigd.logs.read): `run.losses()` says what it lacks.
Nothing here needs the driver that wrote the log: a third-party driver's log loads, summarises
and exports where that driver is not installed.
"""

from __future__ import annotations

from ..logs.read import LogError
from .run import Command, Event, Mark, Run, load, load_all

__all__ = ["Command", "Event", "LogError", "Mark", "Run", "load", "load_all"]
