"""rigd's one config: the schema (schema.py) and its loading (loader.py). TOML -> pydantic,
validated before any hardware is touched; see docs/configuration.md."""

from ..errors import ConfigError
from .loader import dump, from_log, key_path, load, loads, resolved
from .schema import Config

__all__ = ["Config", "ConfigError", "dump", "from_log", "key_path", "load", "loads", "resolved"]
