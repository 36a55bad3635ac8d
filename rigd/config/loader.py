"""Loading a config: TOML file -> `--set` overrides -> validation, with errors that name the
file, the field path and what was expected (ConfigError); and the resolved config back out as
TOML (`rigd check`, the log's /rig/config record).
"""

from __future__ import annotations

import copy
import re
import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from rigd.control import controllers

from ..errors import ConfigError
from .schema import DRIVER_KINDS, Config


def _parse_value(text: str) -> Any:
    """A --set value is a TOML value (number, bool, string, array, inline table) or a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


_PART = re.compile(r"([A-Za-z0-9_-]+)((?:\[\d+\])*)")


def key_path(key: str) -> tuple[str | int, ...] | None:
    """`a.b[0].c` -> ("a", "b", 0, "c") (str keys, int array indices); None if not such a path."""
    out: list[str | int] = []
    for part in key.split("."):
        m = _PART.fullmatch(part)
        if m is None:
            return None
        out.append(m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return tuple(out)


def apply_set(raw: dict, assignment: str) -> None:
    """Apply one `--set a.b=v` to the raw TOML dict (before validation); the path may index an
    array the file gives (driver.tanks[1].noise_std=0.05)."""
    key, sep, value = assignment.partition("=")
    key = key.strip()
    path = key_path(key) if sep else None
    if not path:
        raise ConfigError(f"--set {assignment!r}: expected KEY.PATH=VALUE, e.g. loop.rate_hz=1000 "
                          f"or driver.tanks[1].noise_std=0.05")
    node: Any = raw
    for i, p in enumerate(path[:-1]):
        if isinstance(p, int):
            if not isinstance(node, list) or p >= len(node):
                raise ConfigError(f"--set {key}: {p} is not an index of the array the file "
                                  f"gives ({len(node) if isinstance(node, list) else 0} "
                                  f"element(s)); write the array out in the file")
            node = node[p]
            continue
        if not isinstance(node, dict):
            raise ConfigError(f"--set {key}: {path[i - 1]!r} is a value, not a table")
        node = node.setdefault(p, [] if isinstance(path[i + 1], int) else {})
    last = path[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ConfigError(f"--set {key}: {last} is not an index of the array the file gives")
    elif not isinstance(node, dict):
        raise ConfigError(f"--set {key}: {path[-2]!r} is a value, not a table")
    node[last] = _parse_value(value.strip())
    if path == ("driver", "kind"):
        # switching driver keeps only the keys the new kind can take: its defaults apply (a
        # law's gains need no such care: each law has a table of its own)
        section = raw["driver"]
        model = DRIVER_KINDS.get(section["kind"]) if isinstance(section["kind"], str) else None
        accepted = {f.alias or n for n, f in model.model_fields.items()} if model else set()
        for k in [k for k in section if k != "kind" and k not in accepted]:
            del section[k]


def _loc(loc: tuple, raw: dict) -> str:
    """Field path for an error location; drops pydantic's union tags (controller.ablsmc.C)."""
    out: list[str] = []
    node: Any = raw
    for part in loc:
        if isinstance(part, int):
            out[-1:] = [f"{out[-1]}[{part}]" if out else f"[{part}]"]
            node = node[part] if isinstance(node, list) and part < len(node) else None
            continue
        if isinstance(node, dict) and part not in node and node.get("kind") == part:
            continue  # discriminator tag, not a key
        if isinstance(node, dict) and part not in node and (
                part in ("builtin", "plugin") or part.startswith(("function-", "tagged"))):
            continue  # the driver section's builtin/plugin tag, or a validator wrapper
        out.append(part)
        node = node.get(part) if isinstance(node, dict) else None
    return ".".join(out) or "(top level)"


def format_validation(err: ValidationError, source: str, raw: dict) -> str:
    lines = []
    for e in err.errors():
        path = _loc(tuple(e["loc"]), raw)
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown key (not in rigd's config; check the spelling)"
            if len(e["loc"]) == 2 and e["loc"][0] == "controller" and _gain_of_some_law(
                    e["loc"][1]):
                msg = (f"unknown key: a law's gains go in its own table, e.g. "
                       f"[controller.{raw['controller'].get('kind', 'ablsmc')}] "
                       f"{e['loc'][1]} = ...")
        elif e["type"] == "union_tag_invalid":
            msg = f"unknown kind {e['input'].get('kind')!r}; expected {e['ctx']['expected_tags']}"
        elif e["type"] == "union_tag_not_found":
            msg = f"missing 'kind'; expected {e['ctx'].get('discriminator', 'kind')}"
        elif "input" in e and not isinstance(e["input"], dict):
            msg = f"{msg} (got {e['input']!r})"
        lines.append(f"{source}: {path}: {msg}")
    return "\n".join(lines)


def load(path: str | Path | None, sets: list[str] | None = None) -> Config:
    """Read, override and validate a config. path None means the embedded default."""
    source = str(path) if path is not None else "(default config)"
    text = ""
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(f"{source}: no such file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{source}: cannot read: {exc}") from None
    return loads(text, sets, source)


def loads(text: str, sets: list[str] | None = None, source: str = "(text)") -> Config:
    """load() of a config's text (a study ships its base config's text to its workers, which
    may not share the file); `source` names it in errors."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    for s in sets or []:
        apply_set(raw, s)
    if isinstance(raw.get("driver"), dict):
        raw["driver"].setdefault("kind", "sim")  # a partial section keeps the default kind
    if sets:
        source += " with --set " + " ".join(sets)
    try:
        return Config.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(format_validation(exc, source, raw)) from None


def _gain_of_some_law(key: Any) -> bool:
    return any(key in (f.alias or n for n, f in controllers.law(k).params.model_fields.items())
               for k in controllers.kinds())


def resolved(cfg: Config) -> dict[str, Any]:
    """The resolved config as plain data: every section in full, but of [controller] only the
    active law's table and the tables the config itself gave (the other laws' defaults would
    bury the gains that run)."""
    data = cfg.model_dump(mode="json", by_alias=True, exclude_none=True)
    c = cfg.controller
    given = {type(c).model_fields[n].alias or n for n in c.model_fields_set}
    data["controller"] = {k: v for k, v in data["controller"].items()
                          if k in ("kind", c.kind) or k in given}
    return data


def dump(cfg: Config) -> str:
    """The resolved config as TOML (what `rigd check` prints and the log stores)."""
    import tomli_w

    return tomli_w.dumps(resolved(cfg))


def from_log(stored: dict[str, Any]) -> Config:
    """A config stored in a log's /rig/config record, validated by today's model. Logs written
    before each law had a table of its own kept the active law's gains flat in [controller]:
    those move into the law's table."""
    raw = copy.deepcopy(stored)
    c = raw.get("controller")
    if isinstance(c, dict):
        kind = c.get("kind", "ablsmc")
        flat = {k: c.pop(k) for k in list(c) if k != "kind" and k not in controllers.kinds()}
        if flat and isinstance(kind, str):
            c.setdefault(kind, {}).update(flat)
    return Config.model_validate(raw)
