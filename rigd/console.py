"""The daemon's own lines on stderr and stdout, written so that they can never end a run.

A terminal that went away (its window closed: SIGHUP, which rigd takes as a reload, then EIO on
every write to it) or a pipe whose reader left (EPIPE: Python ignores SIGPIPE, so the write
raises) must not take down a daemon that keeps the rig under control. The first write that
fails turns that stream's file descriptor into /dev/null for the rest of the process: the line
is lost (nobody could read it), and every later write, a traceback and the flush at exit all
succeed, so the exit code stays the run's.

Every string that comes from outside (a client's name, a note, an event's text, a file name, a
driver's message) goes through shown() before it reaches a terminal: a control character or
an escape sequence in it is printed as its escape (\x1b), not obeyed.
"""

from __future__ import annotations

import os
import sys
from typing import TextIO


def shown(text: str, n: int | None = None) -> str:
    """text as one printable line: each character str.isprintable() refuses (control
    characters, ESC, bidi overrides, line and paragraph separators) written as its Python
    escape; cut to at most n characters (the last three "...")."""
    text = str(text)
    if not text.isprintable():
        text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return text if n is None or len(text) <= n else text[:max(n - 3, 0)] + "..."


def shown_lines(text: str) -> str:
    """shown() of each line of text (its newlines kept): a rendered block, e.g. a summary."""
    return "\n".join(shown(line) for line in text.split("\n"))


def say(text: str, out: bool = False) -> None:
    """One line to stderr (or stdout), flushed, each of its lines shown(); a dead stream is
    muted (module doc)."""
    stream = sys.stdout if out else sys.stderr
    try:
        print(shown_lines(text), file=stream, flush=True)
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
