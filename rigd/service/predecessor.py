"""At start: was the previous run in the log directory ended by a crash? Its log says so, and
the new run reports it (an event), so a restart after a SIGKILL or a power cut is never silent.

Only the newest other entry of the log's directory is looked at (names sort by start time), and
only its end: the footer and the summary's metadata (a seek, not a read of a day of samples).
An entry a writer still holds its lock on is a live run (another daemon logging beside this
one, rigd.service.dirlock), not a predecessor, and is passed over.
"""

from __future__ import annotations

from pathlib import Path

from ..files import shown
from ..logs.parts import read_index
from ..logs.read import LogError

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
    older = [p for p in entries if p not in mine and not live(p)]
    if not older:
        return None
    last = older[-1]
    if last.is_dir():
        try:
            index = read_index(last)
        except LogError as exc:
            return f"the previous run's split log {shown(last)} has an unreadable index: {exc}"
        if index is None or index.get("complete"):
            return None
        files = index.get("files", [])
        why = _file_end(last / files[-1]["file"]) if files else "its index lists no part"
        return f"the previous run ended without closing its split log {shown(last)}: " + (
            why or "its index was not completed")
    why = _file_end(last)
    return f"the previous run ended without closing its log: {why}" if why else None


def live(entry: Path) -> bool:
    """Whether a log writer holds its lock on the entry (a file, or a split log's newest part):
    a run still being written, by a live daemon or by a writer sealing after it, never a
    crashed one to recover."""
    from ..files import FileError, opened
    from ..logs.read import being_written

    part = max(entry.glob("*.mcap"), default=None) if entry.is_dir() else entry
    if part is None:
        return False
    try:
        with opened(part, "log file", None) as (f, _):
            return being_written(f)
    except FileError:
        return False


def _file_end(path: Path) -> str | None:
    """Why the file's end shows a crash, or None for a log the daemon closed (a FIFO or a
    device in its place is refused, not opened: it would block the start)."""
    from ..files import FileError, opened

    try:
        with opened(path, "log file", None) as (f, st):
            return _end_of(f, st.st_size, shown(path))
    except FileError as exc:
        return f"{exc}"
    except Exception as exc:  # noqa: BLE001 - a damaged file is itself the finding
        return f"{shown(path)} is unreadable ({type(exc).__name__}: {exc})"


def _end_of(f, size: int, name: str) -> str | None:
    if size < 2 * len(MAGIC):
        return f"{name} is empty or cut short ({size} bytes); `rigd recover` salvages it"
    f.seek(size - len(MAGIC))
    if f.read() != MAGIC:
        return (f"{name} has no MCAP footer (daemon and writer killed); `rigd recover` writes "
                f"a readable copy")
    f.seek(0)
    from mcap.reader import make_reader

    for m in make_reader(f).iter_metadata():
        if m.name == "rigd_log_end":
            if m.metadata.get("closed") == "false":
                return f"{name} was sealed by its writer process after the daemon died (killed?)"
            return None
    return f"{name} has no rigd_log_end record"
