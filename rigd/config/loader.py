"""Loading a config: TOML file (composed with the files it extends: compose.py) -> overrides (`--set`, and the run's flags) -> validation, with
errors that say "where: field.path: what was wrong (got X)" (ConfigError), where is the file or
the `--set` that gave the value; and the resolved config back out as TOML (`rigd check`, the
log's /rig/config record), which loads again to an equal config.

Only a regular file of at most MAX_BYTES is read (a FIFO, /dev/zero or a tty would block, grow
without bound or touch a device), and no value nests deeper than MAX_DEPTH.
"""

from __future__ import annotations

import copy
import functools
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from pydantic import ValidationError

from rigd.control import controllers

from .. import files
from ..console import shown
from ..errors import ConfigError
from . import compose, frozen_import
from .messages import format_validation, show_path

frozen_import()  # the models, built with the collector off and frozen (rigd/config/__init__.py)
from .schema import DRIVER_KINDS, STORED, UNSUPERVISED, Config

MAX_BYTES = 1 << 20  # 1 MiB; the longest shipped config is 5 kB
MAX_DEPTH = 16  # tables and arrays; the deepest key of the schema is 9 levels down
_PART = re.compile(r"([A-Za-z0-9_-]+)((?:\[\d+\])*)")


@dataclass(frozen=True)
class Override:
    """One value put over the file's: `label` names it in errors (`--set a.b=v`,
    `--duration 5`), `path` is the key path (str keys, int array indices)."""

    label: str
    path: tuple[str | int, ...]
    value: Any


def _check_depth(value: Any, source: str) -> None:
    try:
        files.check_depth(value, source, MAX_DEPTH)
    except files.FileError as exc:
        raise ConfigError(str(exc)) from None


def key_path(key: str) -> tuple[str | int, ...] | None:
    """`a.b[0].c` -> ("a", "b", 0, "c"); None if it is not such a path."""
    out: list[str | int] = []
    for part in key.split("."):
        m = _PART.fullmatch(part)
        if m is None:
            return None
        out.append(m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return tuple(out)


def _parse_value(text: str, label: str) -> Any:
    """A --set value is one TOML value (number, bool, string, array, inline table), else the
    text itself as a string (a bare word: loop.clock=wall)."""
    try:
        doc = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise ConfigError(f"{label}: the value is nested too deeply") from None
    if list(doc) != ["v"]:
        return text  # "1\nx = 2" is not one value
    _check_depth(doc["v"], label)
    return doc["v"]


def parse_set(assignment: str) -> Override:
    """`--set KEY.PATH=VALUE` (KEY.PATH may index arrays: driver.levels[0].gain). A study's
    rows repeat their assignments (each plant's draws in every grid cell), so each is parsed
    once; the value is the caller's own (an array or table is copied: overriding mutates it)."""
    o = _parse_set(assignment)
    if isinstance(o.value, (list, dict)):
        return Override(o.label, o.path, compose.copied(o.value))
    return o


@functools.lru_cache(maxsize=4096)
def _parse_set(assignment: str) -> Override:
    label = f"--set {shown(assignment, 80)}"
    key, sep, value = assignment.partition("=")
    path = key_path(key.strip())
    if not sep or path is None:
        raise ConfigError(f"{label}: expected KEY.PATH=VALUE, e.g. loop.rate_hz=1000 or "
                          f"driver.levels[0].gain=0.01")
    return Override(label, path, _parse_value(value.strip(), label))


def _apply(raw: dict, o: Override, context: dict) -> None:
    """Put o's value at its path in raw (before validation). An array the file does not give
    is taken from the defaults, so that its elements can be reached; index len(array) appends."""
    node: Any = raw
    for i, part in enumerate(o.path):
        above = show_path(o.path[:i])
        last = i == len(o.path) - 1
        if isinstance(part, int):
            if not isinstance(node, list):
                raise ConfigError(f"{o.label}: {above} is not an array")
            if part > len(node):
                raise ConfigError(f"{o.label}: {above} has {len(node)} element(s); index "
                                  f"{len(node)} appends one")
            if last:
                node[part:part + 1] = [o.value]
                return
            if part == len(node):
                node.append({} if isinstance(o.path[i + 1], str) else [])
        else:
            if not isinstance(node, dict):
                raise ConfigError(f"{o.label}: {above} is a value, not a table")
            if last:
                node[part] = o.value
                break
            if part not in node:
                default = _default(raw, o.path[:i + 1], context) if isinstance(
                    o.path[i + 1], int) else None
                node[part] = default if default is not None else (
                    [] if isinstance(o.path[i + 1], int) else {})
        node = node[part]
    if o.path == ("driver", "kind"):
        # switching driver keeps only the keys the new kind can take: its defaults apply (a
        # law's gains need no such care: each law has a table of its own)
        section = raw["driver"]
        model = DRIVER_KINDS.get(o.value) if isinstance(o.value, str) else None
        accepted = {f.alias or n for n, f in model.model_fields.items()} if model else set()
        for k in [k for k in section if k != "kind" and k not in accepted]:
            del section[k]


def _validate(raw: dict, context: dict) -> Config:
    if isinstance(raw.get("driver"), dict):
        raw["driver"].setdefault("kind", "sim")  # a partial section keeps the default kind
    return Config.model_validate(raw, context=context)


def _default(raw: dict, path: Sequence[str | int], context: dict) -> list | None:
    """The array at path that raw, as it stands, resolves to (the default), or None when raw
    does not validate yet or holds no array there."""
    try:
        node: Any = _validate(copy.deepcopy(raw), context).model_dump(
            mode="json", by_alias=True, exclude_none=True)
    except ValidationError:
        return None
    for p in path:
        if isinstance(p, int):
            node = node[p] if isinstance(node, list) and p < len(node) else None
        else:
            node = node.get(p) if isinstance(node, dict) else None
    return node if isinstance(node, list) else None


# What an offline run (replay --as, a study's or a tune's row) puts last over its config: no
# state file read or written and no control endpoint, so a live daemon's state, socket and log
# directory in the same working directory are never touched (each offline run logs, if at all,
# into a directory of its own)
OFFLINE_SETS = ("state.resume=false", "state.every_s=0", "api.enabled=false")


def load(path: str | Path | None, sets: Sequence[str] | None = None, *,
         overrides: Sequence[Override] = (), unsupervised_ok: bool = False) -> Config:
    """Read, override and validate a config. path None means the embedded default; sets are
    `--set` assignments, applied in order, then overrides (the run's flags);
    unsupervised_ok lets safety.enabled = false pass with a hardware driver. A file that
    extends another is read over it (compose.py), each key's errors naming its file."""
    if path is None:
        return loads("", sets, "(default config)", overrides=overrides,
                     unsupervised_ok=unsupervised_ok)
    return _finish(compose.read(path, MAX_BYTES, MAX_DEPTH), sets, overrides, unsupervised_ok)


def loads(text: str, sets: Sequence[str] | None = None, source: str = "(text)", *,
          overrides: Sequence[Override] = (), unsupervised_ok: bool = False) -> Config:
    """load() of a config's text, named `source` in errors (a study ships its base config's
    text to its workers, which may not share the file). A text that extends a file names it
    relative to source's directory (flatten() gives a text that extends nothing)."""
    return _finish(_composed(text, source), sets, overrides, unsupervised_ok)


_kept: tuple[str, str, compose.Composed] | None = None  # (text, source, composed): see below


def _composed(text: str, source: str) -> compose.Composed:
    """text parsed and composed, a copy of its own for the caller to override. A study loads
    its base text once a row, in its checks and in every worker (half of a row's config time
    is the TOML parse): the last text that extends no file (so reads none) is kept parsed."""
    global _kept
    if _kept is None or _kept[:2] != (text, source):
        raw = compose.parse(text, source, MAX_DEPTH)
        plain = compose.KEY not in raw
        composed = compose.compose(raw, Path(source), source, MAX_BYTES, MAX_DEPTH)
        if not plain:
            return composed
        _kept = (text, source, composed)
    c = _kept[2]
    return compose.Composed(compose.copied(c.raw), c.top, dict(c.origins), list(c.chain))


def flatten(path: str | Path) -> str:
    """The text of the config at path, composed with the files it extends into one file that
    extends nothing (a study's base, shipped to workers that may not share the files); the
    file's own text when it extends nothing. ConfigError as load()."""
    name = files.shown(path)
    text = compose.read_text(path, None, MAX_BYTES)
    raw = compose.parse(text, name, MAX_DEPTH)
    if compose.KEY not in raw:
        return text
    composed = compose.compose(raw, Path(path), name, MAX_BYTES, MAX_DEPTH)
    import tomli_w

    return f"# {' over '.join(composed.chain)}, composed\n" + tomli_w.dumps(composed.raw)


def _finish(composed: compose.Composed, sets: Sequence[str] | None,
            overrides: Sequence[Override], unsupervised_ok: bool) -> Config:
    raw = composed.raw
    context = {UNSUPERVISED: unsupervised_ok}
    applied = [*(parse_set(s) for s in sets or ()), *overrides]
    for o in applied:
        _apply(raw, o, context)
    try:
        cfg = _validate(raw, context)
    except ValidationError as exc:
        raise ConfigError(format_validation(exc, composed.top, raw, applied,
                                            composed.origin)) from None
    _refuse_nonfinite(raw, composed.origin, applied)
    return cfg


def _refuse_nonfinite(raw: dict, origin: Callable[[Sequence[str | int]], str],
                      overrides: Sequence[Override]) -> None:
    """ConfigError for a nan or inf anywhere, also where no rigd model looks (a third-party
    driver's keys, which its own model may let through): no number that is not finite reaches
    a driver, a law or the log's TOML copy of the config."""
    stack: list[tuple[Any, tuple]] = [(raw, ())]
    while stack:
        v, path = stack.pop()
        if isinstance(v, dict):
            stack += [(x, (*path, k)) for k, x in v.items()]
        elif isinstance(v, list):
            stack += [(x, (*path, i)) for i, x in enumerate(v)]
        elif isinstance(v, float) and not math.isfinite(v):
            where = next((o.label for o in reversed(overrides)
                          if tuple(path[:len(o.path)]) == o.path), None) or origin(path)
            raise ConfigError(f"{where}: {show_path(path)}: must be a finite number (got {v})")


def apply_sets(raw: dict, sets: Sequence[str]) -> None:
    """`--set` assignments onto a raw config dict (a counterfactual replay's, from a log)."""
    for s in sets:
        _apply(raw, parse_set(s), {})


def resolved(cfg: Config) -> dict[str, Any]:
    """The resolved config as plain data: every section in full, but of [controller] only the
    active law's table and the tables the config itself gave (the other laws' defaults would
    bury the gains that run). An unset optional key (None) is left out: it loads back as its
    default, None."""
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


def from_log(stored: dict[str, Any], source: str = "the log's config") -> Config:
    """A config stored in a log's /rig/config record, validated by today's model (ConfigError
    naming source). It ran once, so safety.enabled = false passes whatever the driver. Older
    logs are migrated: their inf (the emulator's fault.duration_s, a channel's lo / hi) is
    today's None, "no end" / "no limit"; and logs written before each law had a table of its
    own kept the active law's gains flat in [controller], which move into the law's table."""
    raw = _inf_to_none(copy.deepcopy(stored))
    c = raw.get("controller")
    if isinstance(c, dict):
        kind = c.get("kind", "ablsmc")
        flat = {k: c.pop(k) for k in list(c) if k != "kind" and k not in controllers.kinds()}
        if flat and isinstance(kind, str):
            c.setdefault(kind, {}).update(flat)
    try:
        return Config.model_validate(raw, context={UNSUPERVISED: True, STORED: True})
    except ValidationError as exc:
        raise ConfigError(format_validation(exc, source, raw)) from None


def _inf_to_none(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _inf_to_none(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_inf_to_none(x) for x in v]
    return None if isinstance(v, float) and math.isinf(v) else v
