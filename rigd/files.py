"""Reading a file rigd is given (a config, the state file, the API token, a study and its
results, a split log's index and parts): only a regular file is opened for reading, its read is
bounded in bytes and its parse in depth, and anything else is a FileError naming the file.

Why: a FIFO blocks its reader forever, /dev/zero (or a symlink to it) grows without bound, a
tty can reset a board when opened, and 100,000 nested `[` overflow the parser's stack. The path
is checked before opening (opening a device has effects of its own), opened O_NONBLOCK |
O_NOCTTY (a FIFO swapped in meanwhile cannot block the open), and checked again on the open
file (fstat), so what is read is what was checked.
"""

from __future__ import annotations

import json
import os
import stat
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO, Iterator
from .errors import RigdError

MAX_BYTES = 1 << 20  # 1 MiB: rigd's own files of this kind are a few kB
MAX_DEPTH = 16  # tables and arrays, for a file without a bound of its own
_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


class FileError(RigdError):
    """A file that cannot be read as asked; the message names it and says why (one line)."""


def shown(path: str | Path) -> str:
    """A path for a one-line error: console.shown, the one sanitiser of outside strings
    (control characters, a newline, an escape written as escapes)."""
    from .console import shown as printable

    return printable(os.fspath(path) if not isinstance(path, bytes)
                     else path.decode(errors="replace"))


def kind(st: os.stat_result) -> str | None:
    """What a stat says the file is when it is not a regular file ('a FIFO', ...), else None."""
    return next((k for test, k in _KINDS if test(st.st_mode)), None)


def _check(name: str, st: os.stat_result, what: str, max_bytes: int | None) -> None:
    k = kind(st)
    if k is not None:
        raise FileError(f"{name}: is {k}, not a {what}")
    if max_bytes is not None and st.st_size > max_bytes:
        raise FileError(f"{name}: {st.st_size} bytes, larger than {max_bytes}: not a {what}")


@contextmanager
def opened(path: str | Path, what: str = "file", max_bytes: int | None = MAX_BYTES
           ) -> Iterator[tuple[BinaryIO, os.stat_result]]:
    """The open file (binary) and its fstat, if path is a regular file of at most max_bytes
    (None: any size, e.g. a log part); FileError otherwise (no such file, a FIFO, a device, a
    directory, a dangling symlink, a NUL in the path, no permission)."""
    name = shown(path)
    try:
        _check(name, os.stat(path), what, max_bytes)
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except FileNotFoundError:
        raise FileError(f"{name}: no such file" + (" (a dangling symlink)" if os.path.islink(
            path) else "")) from None
    except OSError as exc:
        raise FileError(f"{name}: cannot read: {exc.strerror or exc}") from None
    except ValueError:  # a NUL in the path
        raise FileError(f"{name}: not a usable path (it holds a NUL character)") from None
    f = os.fdopen(fd, "rb")
    with f:
        st = os.fstat(fd)
        _check(name, st, what, max_bytes)  # the path may have changed since the stat
        yield f, st


def read_bytes(path: str | Path, what: str = "file", max_bytes: int = MAX_BYTES) -> bytes:
    """The content of a regular file of at most max_bytes; FileError otherwise."""
    with opened(path, what, max_bytes) as (f, _):
        return read_open(f, path, what, max_bytes)


def read_open(f: BinaryIO, path: str | Path, what: str, max_bytes: int) -> bytes:
    """At most max_bytes of a file opened(); FileError if it holds more (it may have grown
    since its fstat) or the read fails."""
    try:
        data = f.read(max_bytes + 1)
    except OSError as exc:
        raise FileError(f"{shown(path)}: cannot read: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise FileError(f"{shown(path)}: larger than {max_bytes} bytes: not a {what}")
    return data


def decode(data: bytes, source: str) -> str:
    """UTF-8 text, or FileError naming source and the first bad byte."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileError(f"{source}: cannot read: not UTF-8 text ({exc.reason} at byte "
                        f"{exc.start})") from None


def read_text(path: str | Path, what: str = "file", max_bytes: int = MAX_BYTES) -> str:
    """read_bytes as UTF-8 text."""
    return decode(read_bytes(path, what, max_bytes), shown(path))


def check_depth(value: Any, source: str, max_depth: int = MAX_DEPTH) -> None:
    """FileError if tables/objects and arrays nest deeper than max_depth (walked without
    recursion)."""
    stack = [(value, 0)]
    while stack:
        v, depth = stack.pop()
        if depth > max_depth:
            raise FileError(f"{source}: nested deeper than {max_depth} tables or arrays")
        if isinstance(v, dict):
            stack += [(x, depth + 1) for x in v.values()]
        elif isinstance(v, list):
            stack += [(x, depth + 1) for x in v]


def parse_toml(text: str, source: str, max_depth: int = MAX_DEPTH) -> dict[str, Any]:
    """A TOML document nested at most max_depth deep; FileError naming source otherwise."""
    import tomllib

    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FileError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:
        raise FileError(f"{source}: not valid TOML: nested too deeply") from None
    check_depth(raw, source, max_depth)
    return raw


def parse_json(text: str | bytes, source: str, max_depth: int = MAX_DEPTH) -> Any:
    """A JSON document nested at most max_depth deep; FileError naming source otherwise."""
    try:
        doc = json.loads(text)
    except RecursionError:
        raise FileError(f"{source}: not valid JSON: nested too deeply") from None
    except UnicodeDecodeError as exc:
        raise FileError(f"{source}: not valid JSON: not UTF-8 text ({exc.reason})") from None
    except ValueError as exc:
        raise FileError(f"{source}: not valid JSON: {exc}") from None
    check_depth(doc, source, max_depth)
    return doc


def load_json(path: str | Path, what: str = "file", max_bytes: int = MAX_BYTES,
              max_depth: int = MAX_DEPTH) -> Any:
    """A regular file's JSON, bounded in bytes and depth; FileError otherwise."""
    return parse_json(read_bytes(path, what, max_bytes), shown(path), max_depth)


def load_toml(path: str | Path, what: str = "file", max_bytes: int = MAX_BYTES,
              max_depth: int = MAX_DEPTH) -> dict[str, Any]:
    """A regular file's TOML, bounded in bytes and depth; FileError otherwise."""
    return parse_toml(read_text(path, what, max_bytes), shown(path), max_depth)


def write_atomic(path: str | Path, data: str | bytes, tmp: str | Path | None = None) -> None:
    """path holds data, or what it held before, whatever kills the writer: data goes to tmp
    (default: path + ".tmp"), is fsynced and renamed over path. Whatever is at tmp (a killed
    writer's leftover, a FIFO that would block the open, a symlink) is removed and tmp created
    anew (O_EXCL | O_NOFOLLOW), so the open never blocks nor writes elsewhere; OSError if tmp
    or path cannot be (a directory there)."""
    tmp = os.fspath(tmp if tmp is not None else f"{os.fspath(path)}.tmp")
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC,
                 0o666)
    with os.fdopen(fd, "wb") as f:
        f.write(data.encode("utf-8") if isinstance(data, str) else data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
