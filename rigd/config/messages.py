"""Validation errors in the user's words: one line per error, naming where the value came from
(a file, a --set, a flag) and the field's path as the user writes it (driver.levels[0].gain).
Used by the config loader, the API's command models and the studies, so it imports neither."""

from __future__ import annotations

import json
import re
from typing import TYPE_CHECKING, Any, Callable, Sequence

from pydantic import ValidationError

from rigd.control import controllers
from rigd.control.params import At

if TYPE_CHECKING:
    from .loader import Override

BARE = re.compile(r"[A-Za-z0-9_-]+")  # a TOML key that needs no quotes


def show_path(path: Sequence[str | int]) -> str:
    """("a", "b", 0, "c") -> a.b[0].c; a key that is not a bare TOML key is quoted."""
    out = "".join(f"[{p}]" if isinstance(p, int) else
                  f".{p}" if BARE.fullmatch(p) else f".{json.dumps(p)}" for p in path)
    return out.removeprefix(".")

UNKNOWN_KIND = "?"  # the union tag of a section whose kind nothing registered ([driver])


def _loc(loc: tuple, raw: dict) -> list[str | int]:
    """Field path of an error location, without pydantic's union tags and validator wrappers
    (controller.ablsmc.C, not controller.ablsmc.function-after[...].C)."""
    out: list[str | int] = []
    node: Any = raw
    for part in loc:
        if isinstance(part, int):
            out.append(part)
            node = node[part] if isinstance(node, list) and part < len(node) else None
            continue
        if isinstance(node, dict) and part not in node and part in (node.get("kind"),
                                                                    node.get("method")):
            continue  # discriminator tag, not a key
        if isinstance(node, dict) and part not in node and (
                part == UNKNOWN_KIND or part.startswith(("function-", "tagged"))):
            continue  # the unknown kind's tag, or a validator wrapper
        out.append(part)
        node = node.get(part) if isinstance(node, dict) else None
    return out

def _short(v: Any, n: int = 60) -> str:
    r = repr(v)
    return r if len(r) <= n else r[:n - 3] + "..."

def _gain_of_some_law(key: Any) -> bool:
    return any(key in (f.alias or n for n, f in controllers.law(k).params.model_fields.items())
               for k in controllers.kinds())

def _message(e: dict, raw: dict) -> str:
    msg = e["msg"]
    if e["type"] == "extra_forbidden":
        msg = "unknown key (not in rigd's config; check the spelling)"
        if len(e["loc"]) == 2 and e["loc"][0] == "controller" and _gain_of_some_law(e["loc"][1]):
            kind = raw.get("controller", {}).get("kind", "ablsmc")
            msg = (f"unknown key: a law's gains go in its own table, e.g. "
                   f"[controller.{kind if isinstance(kind, str) else 'ablsmc'}] "
                   f"{e['loc'][1]} = ...")
    elif e["type"] == "union_tag_invalid":
        tag = str(e["ctx"].get("discriminator", "kind")).strip("'")  # kind, or method
        msg = (f"unknown {tag} {_short(e['input'].get(tag))}; expected "
               f"{e['ctx']['expected_tags']}")
    elif e["type"] == "union_tag_not_found":
        msg = f"missing 'kind'; expected {e['ctx'].get('discriminator', 'kind')}"
    elif e["type"] == "value_error":
        msg = str(e["ctx"]["error"])  # without pydantic's "Value error, "
    elif e["type"] != "missing" and "input" in e:
        msg = f"{msg} (got {_short(e['input'])})"
    return msg

def format_validation(err: ValidationError, source: str, raw: dict,
                      overrides: Sequence[Override] = (),
                      origin: Callable[[Sequence[str | int]], str] | None = None) -> str:
    """One line per error: "where: field.path: what was wrong (got X)"; where is the last
    override that set the field, a table above it or a key inside it (a missing key's or a
    model check's table), else the file: origin(path), the file of a composed config that gave
    the key, or source."""
    lines = []
    for e in err.errors():
        path = _loc(tuple(e["loc"]), raw)
        table = tuple(path[:-1]) if e["type"] == "missing" else tuple(path)
        at = e.get("ctx", {}).get("error") if e["type"] == "value_error" else None
        if isinstance(at, At):  # a model check that names the field it refuses
            path += list(at.path)
        where = next((o.label for o in reversed(overrides) if path and (
            tuple(path[:len(o.path)]) == o.path or o.path[:len(path)] == tuple(path)
            or (table and o.path[:len(table)] == table))), None)
        if where is None:
            labels = dict.fromkeys(o.label for o in overrides)  # --log X is two overrides
            where = (origin(path) if origin else source) + (
                f" (with {', '.join(labels)})" if labels else "")
        lines.append(f"{where}: {show_path(path) or '(top level)'}: {_message(e, raw)}")
    return "\n".join(lines)
