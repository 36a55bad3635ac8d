"""Pseudo-terminals as emulated serial devices: a raw pty pair, its slave published as a
symlink where the driver expects its port, and the matching clean-up."""

from __future__ import annotations

import os
import tty
from pathlib import Path


def open_pty(link: Path | None = None) -> tuple[int, int, str]:
    """A raw pty pair (master, slave, slave path), published at link if given. The emulator
    keeps the slave open too, so its master never sees EIO while no host has the port open."""
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo, no line editing: bytes pass as a UART passes them
    name = os.ttyname(slave)
    if link is not None:
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(name)
    return master, slave, name


def close_pty(fds: tuple[int, ...], link: Path | None = None) -> None:
    """Close the pty's descriptors (the host then sees the device vanish) and unpublish it."""
    for fd in fds:
        if fd >= 0:
            try:
                os.close(fd)
            except OSError:
                pass
    if link is not None and link.is_symlink():
        link.unlink()
