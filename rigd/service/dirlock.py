"""A live daemon's claim on its log directory: `<dir>/.rigd-<pid>.lock`, held with an exclusive
flock for as long as the daemon runs and holding who it is (pid, start, log, state file).

The kernel drops a flock with its process, however it dies, so a lock file nobody holds is a
crashed daemon's leftover (removed by the next start) and one that is held is a live daemon:
a second daemon in the same directory says that another one is logging there, and refuses to
start when both would write the same file (the log, or the state file).
"""

from __future__ import annotations

import fcntl
import json
import os
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from ..files import shown
from ..errors import RigdError

PREFIX, SUFFIX = ".rigd-", ".lock"


class DirLockError(RigdError):
    """Another live daemon would write the same file; the message names it and the way out."""


def holders(d: Path) -> list[dict[str, Any]]:
    """The live daemons logging in d, by their lock files (a leftover of a dead one removed)."""
    out = []
    try:
        names = sorted(n for n in os.listdir(d) if n.startswith(PREFIX) and n.endswith(SUFFIX))
    except OSError:
        return out
    for name in names:
        info = _held(d / name)
        if info is not None:
            out.append(info)
    return out


def _held(path: Path) -> dict[str, Any] | None:
    """What a held lock file says; None (and the file removed) if no process holds it."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return _info(fd)
        except OSError:  # a file system without flock: nothing can be told
            return None
        try:
            os.unlink(path)  # held by nobody: its daemon died
        except OSError:
            pass
        return None
    finally:
        os.close(fd)


def _info(fd: int) -> dict[str, Any]:
    try:
        doc = json.loads(os.read(fd, 1 << 16))
    except (OSError, ValueError, RecursionError):
        doc = None
    return doc if isinstance(doc, dict) else {}


def who(h: dict[str, Any]) -> str:
    """A live holder in a few words: `rigd pid 4242 (since 2026-12-23 16:40:01 UTC)`."""
    return f"rigd pid {h.get('pid', '?')} (since {h.get('since', '?')})"


class DirLock:
    """This daemon's lock file in d, made visible only once locked (a temp name, then a rename,
    so no other daemon takes it for a dead one's leftover)."""

    def __init__(self, d: Path, state: str) -> None:
        self.path = d / f"{PREFIX}{os.getpid()}{SUFFIX}"
        self.info = {"pid": os.getpid(), "since": datetime.now(timezone.utc).strftime(
            "%Y-%m-%d %H:%M:%S UTC"), "log": "", "state": state and os.path.abspath(state)}
        d.mkdir(parents=True, exist_ok=True)
        tmp = d / f"{PREFIX}{os.getpid()}.tmp"
        self.fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # no flock on this file system: the claim cannot be made
            pass
        self.write()
        os.replace(tmp, self.path)

    def write(self, log: str | None = None) -> None:
        """The holder's description, rewritten in place (once the log's name is known)."""
        if log is not None:
            self.info["log"] = os.path.abspath(log) + ("/" if log.endswith("/") else "")
        data = json.dumps(self.info).encode()
        size = os.fstat(self.fd).st_size  # never an empty file to a reader: the new text over
        os.pwrite(self.fd, data.ljust(size), 0)  # the old, blank-padded (JSON allows it)

    def release(self) -> None:
        try:
            os.unlink(self.path)
        except OSError:
            pass
        os.close(self.fd)


def claim(d: Path, log: str, state: str) -> tuple[DirLock | None, list[dict[str, Any]]]:
    """Lock d for this daemon, after the live daemons already there (returned); DirLockError
    if one of them writes the log file `log` or the state file `state` ("" = none) too."""
    live = holders(d)
    for h in live:
        for what, mine, key in (("log", log, "log"), ("state file", state, "state")):
            theirs = h.get(key) or ""
            if mine and theirs and _same(mine, theirs):
                raise DirLockError(
                    f"another daemon, {who(h)}, is writing the {what} {shown(mine)}: stop it, or "
                    f"give this run its own " + ("--log PATH" if key == "log" else
                                                 "[state] path (or [log] dir)"))
    try:
        return DirLock(d, state), live
    except OSError:  # a directory rigd cannot write: the log's own creation says why
        return None, live


def _same(mine: str, theirs: str) -> bool:
    """Whether my file is theirs (theirs absolute; a split log's is its directory, which a
    split run of mine logged as X.mcap would write too)."""
    a, b = os.path.realpath(mine), os.path.realpath(theirs.rstrip("/"))
    return a == b or (a.endswith(".mcap") and a[:-5] == b)
