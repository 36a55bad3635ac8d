"""At start: was the previous run in the log directory ended by a crash? Its log says so, and
the new run reports it (an event), so a restart after a SIGKILL or a power cut is never silent.

Only the newest other entry of log.dir is looked at (names sort by start time), and only its
end: the footer and the summary's metadata (a seek, not a read of a day of samples).
"""

from __future__ import annotations

import json
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"


def check(log_dir: str | Path, current: Path | None) -> str | None:
    """A sentence about the previous run's log if a crash ended it, else None."""
    d = Path(log_dir)
    try:
        entries = sorted(p for p in d.iterdir() if p.suffix == ".mcap" or (p / "index.json")
                         .exists())
    except OSError:
        return None
    mine = {current, current.parent} if current is not None else set()
    older = [p for p in entries if p not in mine]
    if not older:
        return None
    last = older[-1]
    if last.is_dir():
        try:
            index = json.loads((last / "index.json").read_text())
        except (OSError, ValueError):
            return f"the previous run's split log {last} has an unreadable index.json"
        files = index.get("files") or [{}]
        if index.get("complete"):
            return None
        tail = last / str(files[-1].get("file", ""))
        why = _file_end(tail)
        return f"the previous run ended without closing its split log {last}: " + (
            why or "its index was not completed")
    why = _file_end(last)
    return f"the previous run ended without closing its log: {why}" if why else None


def _file_end(path: Path) -> str | None:
    """Why the file's end shows a crash, or None for a log the daemon closed."""
    try:
        with open(path, "rb") as f:
            f.seek(0, 2)
            size = f.tell()
            if size < 2 * len(MAGIC):
                return f"{path} is empty or cut short ({size} bytes); `rigd recover` salvages it"
            f.seek(size - len(MAGIC))
            if f.read() != MAGIC:
                return (f"{path} has no MCAP footer (daemon and writer killed); `rigd recover` "
                        f"writes a readable copy")
            f.seek(0)
            from mcap.reader import make_reader

            for m in make_reader(f).iter_metadata():
                if m.name == "rigd_log_end":
                    if m.metadata.get("closed") == "false":
                        return (f"{path} was sealed by its writer process after the daemon "
                                f"died (killed?)")
                    return None
    except Exception as exc:  # noqa: BLE001 - a damaged file is itself the finding
        return f"{path} is unreadable ({type(exc).__name__}: {exc})"
    return f"{path} has no rigd_log_end record"
