"""Config composition: a file that says `extends = "lab.toml"` at its top level is read over the
file it names (a path relative to the file that says it), so a small config holds only what it
changes and the lab's driver is written once. Tables merge key by key; arrays and scalars
replace. Chains are allowed, up to MAX_CHAIN files.

Every key remembers the file it came from, so an error in it names that file, not the top one.
Each file is read as the loader reads any config (rigd.files: a regular UTF-8 file of at most
MAX_BYTES, nested at most MAX_DEPTH deep); a cycle, a missing or unreadable file and an
`extends` that is not a path are ConfigErrors naming the file that says it and the key.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from .. import files
from ..errors import ConfigError

KEY = "extends"
MAX_CHAIN = 16  # files in one chain; a lab's is two or three


@dataclass
class Composed:
    """The merged raw config (no `extends` left) and where each of its keys came from."""

    raw: dict[str, Any]
    top: str  # the file given, as shown in errors
    origins: dict[tuple, str] = field(default_factory=dict)  # key path -> file that gave it
    chain: list[str] = field(default_factory=list)  # the files read, the given one first

    def origin(self, path: Sequence[str | int]) -> str:
        """The file that gave the key at path (or the nearest table above it that a file
        gave); the top file when none did (a default)."""
        p = tuple(path)
        while p:
            if p in self.origins:
                return self.origins[p]
            p = p[:-1]
        return self.top


def read(path: str | Path, max_bytes: int, max_depth: int) -> Composed:
    """The config at path composed with every file it extends (ConfigError otherwise)."""
    name = files.shown(path)
    return compose(parse(read_text(path, None, max_bytes), name, max_depth), Path(path),
                   name, max_bytes, max_depth)


def compose(raw: dict[str, Any], path: Path, name: str, max_bytes: int, max_depth: int
            ) -> Composed:
    """raw (the parsed text of the file at path, shown as name) over the chain it extends."""
    layers = [(name, raw)]
    seen = {_real(path): name}
    while KEY in raw:
        ext = raw.pop(KEY)
        if not isinstance(ext, str) or not ext.strip():
            raise ConfigError(f"{name}: {KEY}: must be the path of the config file this one "
                              f"extends, as a string (got {_short(ext)})")
        if len(layers) >= MAX_CHAIN:
            raise ConfigError(f"{name}: {KEY}: a chain of more than {MAX_CHAIN} files "
                              f"({' -> '.join(n for n, _ in layers)} -> ...)")
        path = path.parent / ext
        text = read_text(path, name, max_bytes)
        real, prev, name = _real(path), name, files.shown(path)
        if real in seen:
            names = [n for n, _ in layers]
            raise ConfigError(f"{prev}: {KEY}: {files.shown(ext)} makes a cycle: "
                              f"{' -> '.join([*names[names.index(seen[real]):], name])}")
        seen[real] = name
        raw = parse(text, name, max_depth)
        layers.append((name, raw))
    out = Composed({}, layers[0][0], chain=[n for n, _ in layers])
    for layer_name, layer in reversed(layers):  # the base first, each file over it
        _merge(out.raw, layer, (), layer_name, out.origins)
    return out


def _merge(base: dict, top: dict, path: tuple, name: str, origins: dict[tuple, str]) -> None:
    for k, v in top.items():
        p = (*path, k)
        origins[p] = name  # a table: the last file that gives it (its missing keys' file)
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            _merge(base[k], v, p, name, origins)
            continue
        if isinstance(base.get(k), dict):  # only a table holds keys of its own
            for q in [q for q in origins if len(q) > len(p) and q[:len(p)] == p]:
                del origins[q]  # what the replaced table held
        base[k] = v
        if isinstance(v, dict):
            _mark(v, p, name, origins)


def _mark(table: dict, path: tuple, name: str, origins: dict[tuple, str]) -> None:
    for k, v in table.items():
        origins[(*path, k)] = name
        if isinstance(v, dict):
            _mark(v, (*path, k), name, origins)


def read_text(path: Path | str, by: str | None, max_bytes: int) -> str:
    """A config file's text (rigd.files); ConfigError naming it, and the file that extends it
    (by) if any."""
    try:
        return files.read_text(path, "config file", max_bytes)
    except files.FileError as exc:
        raise ConfigError(f"{by}: {KEY}: {exc}" if by else str(exc)) from None


def parse(text: str, name: str, max_depth: int) -> dict[str, Any]:
    """The parsed text, a copy of its own (composing and overriding mutate it)."""
    raw, error = _parsed(text, name, max_depth)
    if error is not None:
        raise ConfigError(error)
    return copied(raw)


def copied(raw: Any) -> Any:
    """A copy of parsed TOML, its tables and arrays new and its scalars (all immutable)
    shared: copy.deepcopy's result at a third of its cost (it needs no memo; the nesting is
    bounded by the parse's max_depth)."""
    if isinstance(raw, dict):
        return {k: copied(v) for k, v in raw.items()}
    if isinstance(raw, list):
        return [copied(v) for v in raw]
    return raw


@functools.lru_cache(maxsize=8)
def _parsed(text: str, name: str, max_depth: int) -> tuple[dict[str, Any] | None, str | None]:
    """(raw, None) or (None, the error), kept by text: a process may read one config more
    than once (SIGHUP reads it again; a tool or a test calls main() over and over), and the
    TOML parse costs ten times the copy."""
    try:
        return files.parse_toml(text, name, max_depth), None
    except files.FileError as exc:
        return None, str(exc)


def _real(path: Path) -> str:
    try:
        return os.path.realpath(path)
    except (OSError, ValueError):  # read already refused what cannot be resolved
        return os.fspath(path)


def _short(v: Any, n: int = 60) -> str:
    r = repr(v)
    return r if len(r) <= n else r[:n - 3] + "..."
