"""The control API's asyncio exception handler: errors counted by kind, each said once."""

from __future__ import annotations

import asyncio

from ..console import say, shown


class Faults:
    """An event loop's exception handler: each kind of error (its message and exception type)
    counted, the first of each said in one line on stderr. asyncio's own handler prints a
    traceback each time, and an accept that fails for want of a file descriptor (EMFILE)
    fails again each second while the fds stay taken."""

    def __init__(self, counts: dict[str, int], who: str = "rigd: api") -> None:
        self.counts, self.who = counts, who

    def __call__(self, loop: asyncio.AbstractEventLoop, context: dict) -> None:
        exc = context.get("exception")
        kind = f"{context.get('message') or 'error'}: {type(exc).__name__ if exc else '-'}"
        n = self.counts[kind] = self.counts.get(kind, 0) + 1
        if n == 1:
            say(shown(f"{self.who}: {kind}: {exc} (counted; said once)", 300))
