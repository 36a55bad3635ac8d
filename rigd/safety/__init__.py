"""The safety supervisor, one module per job: the state machine (supervisor.py), the sensor
checks (sensors.py), the command filter with the dry-run guard and the gain bound
(command.py), and the loop's watchdog (watchdog.py).

The supervisor's names load on first use (a module __getattr__): the config schema imports
[safety]'s model (config.py) alone, so `rigd check` and a log's reader load no supervisor."""

from __future__ import annotations

from typing import Any

__all__ = ["FATAL", "RUNNING", "STARTING", "STOPPED", "TRIPPED", "Supervisor", "supervisor"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        import importlib

        module = importlib.import_module(".supervisor", __name__)
        # all at once: the import bound `supervisor` here to the module, the name is the function
        globals().update({n: getattr(module, n) for n in __all__})
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
