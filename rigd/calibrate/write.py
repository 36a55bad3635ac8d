"""The fitted tables into the config file, as a careful text edit that keeps everything else
(comments, order, spacing): in the file's first `[[driver.levels]]` / `[[driver.pumps]]`
tables, the `gain` and `offset` lines get the new values (their comments kept, after a note of
the old value); a file that gives no such tables (its channels come from the file it extends
or the defaults) gets them appended. The edited text is parsed back and must differ from the
old in those values alone, or nothing is written. Written atomically (rigd.files), at the
file a symlink points to.
"""

from __future__ import annotations

import datetime
import os
import re
import tomllib
from typing import Any, Sequence

from .. import files
from ..errors import RigdError

_HEADER = re.compile(r"^\s*\[")  # any table header ends the block above it
_TABLES = {"levels": re.compile(r"^\s*\[\[\s*driver\s*\.\s*levels\s*\]\]\s*(#.*)?$"),
           "pumps": re.compile(r"^\s*\[\[\s*driver\s*\.\s*pumps\s*\]\]\s*(#.*)?$")}
_KEY = re.compile(r"^(?P<lead>\s*)(?P<key>gain|offset)(?P<eq>\s*=\s*)(?P<value>[^#\r\n]*?)"
                  r"(?P<pad>[ \t]*)(?:#\s?(?P<comment>[^\r\n]*))?(?P<end>\r?\n?)$")


class WriteError(RigdError):
    """The file could not be edited as asked; the message names it and says why."""


def edit(text: str, fitted: dict[str, Sequence[dict[str, Any]]], note: str) -> str:
    """text with fitted["levels"] / fitted["pumps"]' gain and offset in its tables (appended
    when it has none); WriteError when the result is not the same config but those values."""
    lines = text.splitlines(keepends=True)
    blocks = {kind: [i for i, ln in enumerate(lines) if rx.match(ln)]
              for kind, rx in _TABLES.items()}
    old = tomllib.loads(text)
    driver = old.get("driver", {})
    appended: dict[str, list] = {}
    for kind, chans in fitted.items():
        starts = blocks[kind]
        if not starts:
            if kind in driver:
                raise WriteError(f"it gives driver.{kind} as an inline array, which rigd "
                                 f"calibrate does not rewrite: paste the tables printed above")
            appended[kind] = list(chans)
            continue
        if len(starts) < len(chans):
            raise WriteError(f"it has {len(starts)} [[driver.{kind}]] table(s) for "
                             f"{len(chans)} channel(s)")
        for start, ch in reversed(list(zip(starts, chans))):
            _set_keys(lines, start, ch, note)
    out = "".join(lines)
    if appended:
        out += ("" if not out or out.endswith("\n") else "\n") + f"\n# {note}\n" + "".join(
            _array_tables(kind, chans) for kind, chans in appended.items())
    _check(old, out, fitted)
    return out


def _array_tables(kind: str, chans: Sequence[dict[str, Any]]) -> str:
    import tomli_w

    return "".join(f"[[driver.{kind}]]\n" + tomli_w.dumps(ch) + "\n" for ch in chans)


def _set_keys(lines: list[str], start: int, ch: dict[str, Any], note: str) -> None:
    end = next((j for j in range(start + 1, len(lines)) if _HEADER.match(lines[j])),
               len(lines))
    missing = {"gain", "offset"}
    for j in range(start + 1, end):
        m = _KEY.match(lines[j])
        if m is None:
            continue
        key = m["key"]
        missing.discard(key)
        was = m["value"].strip()
        comment = f"{note}, was {was}" + (f": {m['comment'].strip()}" if m["comment"] else "")
        lines[j] = (f"{m['lead']}{key}{m['eq']}{ch[key]!r}{m['pad'] or '  '}# {comment}"
                    f"{m['end']}")
    for key in sorted(missing, reverse=True):  # gain first
        lines.insert(start + 1, f"{key} = {ch[key]!r}  # {note}\n")


def _check(old: dict, text: str, fitted: dict[str, Sequence[dict[str, Any]]]) -> None:
    """WriteError unless text parses to old with the fitted gains and offsets in place."""
    try:
        new = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise WriteError(f"the edit would not be valid TOML ({exc})") from None
    want = {**old, "driver": dict(old.get("driver", {}))}
    for kind, chans in fitted.items():
        given = list(want["driver"].get(kind) or [])
        if not given:
            given = [dict(ch) for ch in chans]
        for i, ch in enumerate(chans):
            given[i] = {**given[i], "gain": ch["gain"], "offset": ch["offset"]}
        want["driver"][kind] = given
    if new != want:
        raise WriteError("the edit would change more than the gains and offsets (a table the "
                         "text edit misread): paste the tables printed above")


def write(path: str, fitted: dict[str, Sequence[dict[str, Any]]], max_bytes: int) -> str:
    """Edit the config at path (its symlink's target) in place; the path written. WriteError,
    or FileError for a file that cannot be read (a FIFO, too large), naming it."""
    real = os.path.realpath(path)
    text = files.read_text(real, "config file", max_bytes)
    note = f"rigd calibrate {datetime.date.today().isoformat()}"
    try:
        out = edit(text, fitted, note)
    except WriteError as exc:
        raise WriteError(f"{files.shown(path)}: not written: {exc}") from None
    try:
        files.write_atomic(real, out)
    except OSError as exc:
        raise WriteError(f"{files.shown(path)}: not written: {exc.strerror or exc}") from None
    return real
