"""The JSON Schema of the log's /rig/config record, generated from the pydantic models, so a
viewer (Foxglove) or a script can validate the record and knows every key's type and meaning."""

from __future__ import annotations

from functools import cache
from typing import Any

DRAFT = "https://json-schema.org/draft/2020-12/schema"


@cache
def record_schema() -> dict[str, Any]:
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


def _driver_by_tag(driver: dict[str, Any], known: list[str]) -> None:
    """[driver] is chosen by a callable discriminator (a registered kind's model, else a log's
    stored section of a kind not installed), which pydantic renders as oneOf of them all, and
    a known section matches the open one too: say what the tag says instead (a known kind,
    then the oneOf of the known models, each fixing its kind; else the open section)."""
    *models, unknown = driver.pop("oneOf")
    driver.update({"if": {"properties": {"kind": {"enum": known}}, "required": ["kind"]},
                   "then": {"oneOf": models}, "else": unknown})
