"""The JSON Schema of the log's /rig/config record, generated from the pydantic models, so a
viewer (Foxglove) or a script can validate the record and knows every key's type and meaning.

Generating it walks every model (~0.2 s, on every logged run), so it is generated once and
kept beside the models in record_schema.json, with what it was generated for: the built-in
laws and drivers and the pydantic version. A run whose registries hold exactly those (no
plugin law or driver, which changes [controller] and the [driver] union) reads the file;
any other generates it live. tests/config/test_record_schema.py holds the file equal to what
the models give; `python -m rigd.config.record_schema` writes it again after a model changes.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

DRAFT = "https://json-schema.org/draft/2020-12/schema"
STORED = Path(__file__).with_name("record_schema.json")


@cache
def record_schema() -> dict[str, Any]:
    """The record's schema: the stored one when it was generated for this process's laws,
    drivers and pydantic, else generated now."""
    try:
        stored = json.loads(STORED.read_text())
    except (OSError, ValueError):  # not there (a build without it) or damaged: as a plugin's
        stored = None
    if isinstance(stored, dict) and stored.get("for") == generated_for():
        return stored["schema"]
    return generate()


def generated_for() -> dict[str, Any]:
    """What the schema depends on beyond rigd's own models: the laws and drivers the
    registries hold (kind -> target; None for a plugin's) and the pydantic that renders it."""
    import pydantic

    from rigd import drivers
    from rigd.control import controllers

    return {"pydantic": pydantic.VERSION,
            "laws": {k: controllers.BUILTIN.get(k) for k in controllers.kinds()},
            "drivers": {k: drivers.BUILTIN.get(k) for k in drivers.kinds()}}


def generate() -> dict[str, Any]:
    """The record: the resolved config (Config, as serialised) and what rides along with it.
    The config's $defs move to the root, where its $refs ("#/$defs/...") point."""
    from .schema import DRIVER_KINDS, Config

    cfg = Config.model_json_schema(mode="serialization", by_alias=True)
    defs = cfg.pop("$defs", {})
    _driver_by_tag(cfg["properties"]["driver"], list(DRIVER_KINDS))
    text = {"type": "string"}
    return {
        "$schema": DRAFT,
        "title": "rigd config record",
        "description": "the run's resolved config and its provenance (README, Logging)",
        "type": "object",
        "properties": {
            "config": cfg,
            "toml": {**text, "description": "the same config as TOML (rigd check's output)"},
            "rigd_version": text,
            "created_utc": {**text, "description": "ISO 8601 time the log was created"},
            "fields": {"type": "array", "items": text,
                       "description": "the /rig/sample fields in record order"},
            "start_epoch_ns": {"type": "integer", "description": "the run's start on the "
                               "wall clock [ns since 1970]: log_time of a virtual-clock run "
                               "is this plus rig time"},
            "part": {"type": "integer", "minimum": 0,
                     "description": "split log: this file's index in the run"},
        },
        "required": ["config", "toml", "rigd_version", "fields"],
        "$defs": defs,
    }


def stored_text() -> str:
    """record_schema.json's text as this process's models give it."""
    return json.dumps({"for": generated_for(), "schema": generate()}, indent=1) + "\n"


def _driver_by_tag(driver: dict[str, Any], known: list[str]) -> None:
    """[driver] is chosen by a callable discriminator (a registered kind's model, else a log's
    stored section of a kind not installed), which pydantic renders as oneOf of them all, and
    a known section matches the open one too: say what the tag says instead (a known kind,
    then the oneOf of the known models, each fixing its kind; else the open section)."""
    *models, unknown = driver.pop("oneOf")
    driver.update({"if": {"properties": {"kind": {"enum": known}}, "required": ["kind"]},
                   "then": {"oneOf": models}, "else": unknown})


if __name__ == "__main__":
    STORED.write_text(stored_text())
    print(f"wrote {STORED}")
