"""rigd's one config: the schema (schema.py) and its loading (loader.py). TOML -> pydantic,
validated before any hardware is touched; see docs/configuration.md.

Its names load on first use (a module __getattr__): importing one light module of the package
(messages, compose) imports neither the schema nor the laws, and nothing imports back into it."""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError

_FROM = {"Config": "schema", "dump": "loader", "from_log": "loader", "key_path": "loader",
         "load": "loader", "loads": "loader", "resolved": "loader"}
__all__ = ["ConfigError", *_FROM]


def __getattr__(name: str) -> Any:
    if name in _FROM:
        import importlib

        return getattr(importlib.import_module(f".{_FROM[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
