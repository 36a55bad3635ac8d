"""A run's events in memory, bounded: a run of days must not grow without end. The log keeps
every event; memory keeps the first HEAD (how the run began) and the newest TAIL, and counts
what it let go (and how many of those were commands applied), so the summary says how many
it does not show."""

from __future__ import annotations

from typing import Any, Iterable

HEAD, TAIL = 200, 800


class EventLog(list):
    """A list (so the summary, replay and tests use it as one) that drops its oldest event
    after the first HEAD once it holds HEAD + TAIL."""

    omitted: int
    omitted_commands: int  # of them, `cmd_*` events (rigd.api: a command applied)

    def __init__(self, items: Iterable[Any] = ()) -> None:
        super().__init__()
        self.omitted = self.omitted_commands = 0
        for e in items:
            self.append(e)

    def append(self, e: Any) -> None:
        super().append(e)
        if len(self) > HEAD + TAIL:
            if str(getattr(self[HEAD], "code", "")).startswith("cmd_"):
                self.omitted_commands += 1
            del self[HEAD]  # one list move per event past the cap: events are rare
            self.omitted += 1
