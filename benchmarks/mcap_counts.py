"""What the mcap library's own indexed reader counts in a log: messages per topic (from the
file's summary), the independent check of rigd's reader the realtime and soak cases print."""

from __future__ import annotations

from pathlib import Path


def counts(path: str | Path) -> dict[str, int]:
    """Messages per topic of the MCAP file at path."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {cid: ch.topic for cid, ch in summary.channels.items()}
    out: dict[str, int] = {}
    for cid, n in summary.statistics.channel_message_counts.items():
        out[topics[cid]] = out.get(topics[cid], 0) + n
    return out
