"""rigd's one config: the schema (schema.py) and its loading (loader.py). TOML -> pydantic,
validated before any hardware is touched; see docs/configuration.md.

Its names load on first use (a module __getattr__): importing one light module of the package
(messages, compose) imports neither the schema nor the laws, and nothing imports back into it."""

from __future__ import annotations

import sys
from typing import Any

from ..errors import ConfigError

_FROM = {"Config": "schema", "dump": "loader", "from_log": "loader", "key_path": "loader",
         "load": "loader", "loads": "loader", "resolved": "loader"}
__all__ = ["ConfigError", *_FROM]


def __getattr__(name: str) -> Any:
    if name in _FROM:
        if _FROM[name] == "schema":
            frozen_import()
        import importlib

        return getattr(importlib.import_module(f".{_FROM[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def frozen_import() -> None:
    """Import the schema (the loader does this first): ~80 pydantic models, the laws' and
    drivers' included, ~60 k objects that live as long as the process. The collector is off
    while they are made (~100 young collections) and they are frozen after (gc.freeze), so no
    collection scans them again and the interpreter's exit does not tear them down one by one
    (~80 ms of a `rigd check`). Frozen is what is alive at that moment: the start-up's heap."""
    import gc
    import importlib

    if f"{__name__}.schema" in sys.modules:
        return
    enabled = gc.isenabled()
    gc.disable()
    try:
        importlib.import_module(".schema", __name__)
    finally:
        gc.freeze()
        if enabled:
            gc.enable()
