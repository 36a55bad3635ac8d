"""The daemon's own lines on stderr and stdout, written so that they can never end a run.

A terminal that went away (its window closed: SIGHUP, which rigd takes as a reload, then EIO on
every write to it) or a pipe whose reader left (EPIPE: Python ignores SIGPIPE, so the write
raises) must not take down a daemon that keeps the rig under control. The first write that
fails turns that stream's file descriptor into /dev/null for the rest of the process: the line
is lost (nobody could read it), and every later write, a traceback and the flush at exit all
succeed, so the exit code stays the run's.
"""

from __future__ import annotations

import os
import sys
from typing import TextIO


def say(text: str, out: bool = False) -> None:
    """One line to stderr (or stdout), flushed; a dead stream is muted (module doc)."""
    stream = sys.stdout if out else sys.stderr
    try:
        print(text, file=stream, flush=True)
    except (OSError, ValueError):  # EIO, EPIPE; ValueError: the stream was closed
        mute(stream)


def mute(stream: TextIO) -> None:
    """Point stream's file descriptor at /dev/null and drop what its buffer still holds."""
    try:
        fd = stream.fileno()
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, fd)
        finally:
            os.close(null)
        stream.flush()  # the unwritten rest goes to /dev/null now
    except (OSError, ValueError):
        pass
