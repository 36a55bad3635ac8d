"""Pseudo-terminals as emulated serial devices: a raw pty pair, its slave published as a
symlink where the driver expects its port, the path held by the emulator for its whole life.

Publishing replaces only what is safe to replace: nothing, a dangling symlink, or the symlink
that a rigd emulator which is no longer running left there (PATH.lock records what it
published). A regular file, a directory, a device, someone else's live symlink, or a path a
running emulator holds is refused with a LinkError naming the path and why (`rigd emulate`
exits 2). The hold is an fcntl lock on PATH.lock, which also names the holder's pid and
command: a second emulator on the same path is told who has it instead of silently taking the
link over, and a SIGKILLed one releases it with its process.
"""

from __future__ import annotations

import fcntl
import json
import os
import sys
import tty
from pathlib import Path
from rigd.errors import RigdError


class LinkError(RigdError):
    """The emulator may not publish its device at this path (the message says why)."""


def open_pty() -> tuple[int, int, str]:
    """A raw pty pair (master, slave, slave path). The emulator keeps the slave open too, so
    its master never sees EIO while no host has the port open."""
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo, no line editing: bytes pass as a UART passes them
    return master, slave, os.ttyname(slave)


def close_pty(fds: tuple[int, ...]) -> None:
    """Close the pty's descriptors: the host then sees the device vanish."""
    for fd in fds:
        if fd >= 0:
            try:
                os.close(fd)
            except OSError:
                pass


class HeldPath:
    """A path held under its lock file; publish() puts a symlink there, release() lets go."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.lock_path = self.path.with_name(self.path.name + ".lock")
        self._target: str | None = None
        self._fd = self._lock()
        try:
            self._check(_record(self._fd).get("target"))
        except BaseException:
            self._unlock()
            raise

    def _lock(self) -> int:
        while True:
            try:
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise LinkError(f"{self.path}: cannot create the lock file {self.lock_path}: "
                                f"{exc.strerror}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                rec = _record(fd)
                os.close(fd)
                raise LinkError(f"{self.path} is held by a running emulator (pid "
                                f"{rec.get('pid', '?')}: {rec.get('cmd', '?')}; lock "
                                f"{self.lock_path}): stop it, or publish at another path"
                                ) from None
            try:  # its last holder may have removed the file between our open and our lock
                if os.path.samestat(os.fstat(fd), os.stat(self.lock_path)):
                    return fd
            except FileNotFoundError:
                pass
            os.close(fd)

    def _check(self, recorded: str | None) -> None:
        p = self.path
        if p.is_symlink():
            target = os.readlink(p)
            if not p.exists() or target == recorded:
                return  # dangling, or what an emulator that has ended published here
            raise LinkError(f"{p} is a symlink to {target} that no rigd emulator published "
                            "there: not replaced (remove it, or publish at another path)")
        if p.exists():
            what = ("a directory" if p.is_dir() else "a regular file" if p.is_file() else
                    "a device or special file")
            raise LinkError(f"{p} exists and is {what}: not replaced (an emulator publishes a "
                            "symlink there; remove it, or publish at another path)")

    def publish(self, target: str) -> None:
        """Make the path a symlink to target, and record it in the lock file."""
        try:
            if self.path.is_symlink():
                self.path.unlink()  # checked at lock time, or our own
            self.path.symlink_to(target)
        except OSError as exc:
            raise LinkError(f"{self.path}: cannot publish the device there: {exc}") from None
        self._target = target
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, json.dumps({"pid": os.getpid(), "cmd": " ".join(sys.argv),
                                        "target": target}).encode(), 0)

    def unpublish(self) -> None:
        """Remove the symlink if it is still ours; the path stays held."""
        if self._target is not None:
            try:
                if os.readlink(self.path) == self._target:
                    self.path.unlink()
            except OSError:
                pass  # gone already, or no longer a symlink: not ours to touch
            self._target = None

    def release(self) -> None:
        self.unpublish()
        self._unlock()

    def _unlock(self) -> None:
        if self._fd < 0:
            return
        try:
            self.lock_path.unlink()  # while still locked: nobody holds a stale copy
        except OSError:
            pass
        os.close(self._fd)
        self._fd = -1


class PublishedPty:
    """A pty pair whose slave is published at `link` (held: see HeldPath)."""

    def __init__(self, link: Path) -> None:
        self.held = HeldPath(link)
        self.master, self.slave, self.name = open_pty()
        try:
            self.held.publish(self.name)
        except LinkError:
            self.close()
            raise

    @property
    def link(self) -> Path:
        return self.held.path

    def drop(self) -> None:
        """The device vanishes (pty closed, symlink gone) but the path stays held."""
        close_pty((self.master, self.slave))
        self.master = self.slave = -1
        self.held.unpublish()

    def close(self) -> None:
        self.drop()
        self.held.release()


def _record(fd: int) -> dict:
    """What the lock file says: the holder's pid, command and published target."""
    try:
        data = json.loads(os.pread(fd, 4096, 0) or b"{}")
    except (OSError, ValueError, RecursionError):  # 4 kB of `[` nest past the parser's stack
        return {}
    return data if isinstance(data, dict) else {}
