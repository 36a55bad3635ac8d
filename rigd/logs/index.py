"""The runs in a log directory, one entry each (a log file, or a split run's directory): when
it started, its [run] metadata, law(s), duration, ending, ticks and main metrics, for a lab
notebook (`rigd runs`).

Nothing in the directory can block or end the listing: only regular files and directories
inside it are read (a FIFO, a socket, a device, a symlink pointing outside it or dangling is
skipped and counted), a log that cannot be read is an entry with its error, and each log is
read through rigd.logs.read, which refuses anything but a regular file on the open itself.
"""

from __future__ import annotations

import math
import os
import stat
from collections import Counter
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

from ..errors import FAULTS
from ..console import shown
from .read import LogError

INDEX = "index.json"  # a split run's directory holds one (rigd.sinks.mcap_writer.INDEX)
LOCK = (".rigd-", ".lock")  # the daemon's claim on its log directory (rigd.service.dirlock)
_FAULT = {wording: kind for kind, (wording, _) in FAULTS.items()}
ENDINGS = ("completed", "stopped", "fault", *FAULTS, "cut")
"""--ending's kinds: fault is any of driver, safety, internal; cut: a log that was never
closed (the daemon killed, or still running)."""


@dataclass
class Entry:
    """One run of the directory; `error` set (and little else) for a log that cannot be read."""

    name: str
    path: str
    error: str | None = None
    start_utc: str = ""
    run: dict[str, Any] = field(default_factory=dict)
    laws: list[str] = field(default_factory=list)
    duration_s: float = math.nan
    ending: str = ""
    stop_reason: str = ""
    exit_code: int | None = None
    ticks: int = 0
    tanks: list[dict[str, Any]] = field(default_factory=list)
    losses: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["losses"] = bool(self.losses)
        out["loss_notes"] = list(self.losses)
        return out

    def metric(self, key: str, tank: int) -> float:
        t = next((x for x in self.tanks if x["tank"] == tank), None)
        v = None if t is None else t.get(key)
        return v if isinstance(v, float) else math.nan


@dataclass
class Listing:
    """The entries (in directory order) and what was skipped: reason -> count."""

    entries: list[Entry]
    skipped: Counter = field(default_factory=Counter)


def ending_of(stop_reason: str, exit_code: int) -> str:
    """The kind of ending of a summary's stop_reason / exit_code (one of ENDINGS but fault)."""
    if stop_reason.startswith("log cut short"):
        return "cut"
    if exit_code == 0:
        return "completed" if stop_reason == "completed" else "stopped"
    return next((k for w, k in _FAULT.items() if stop_reason.startswith(w)), "internal")


def candidates(d: Path) -> tuple[list[Path], Counter]:
    """The directory's entries that may be runs (regular *.mcap files, split run directories,
    resolved inside d), in name order; and what was skipped, by reason. Nothing is opened."""
    root = os.path.realpath(d)
    seen: set[str] = set()
    out: list[Path] = []
    skipped: Counter = Counter()
    names = sorted(os.listdir(d))  # real entries before the symlinks that may alias them
    for name in sorted(names, key=lambda n: os.path.islink(d / n)):
        if name.startswith(LOCK[0]) and name.endswith(LOCK[1]):
            continue  # a daemon's claim on the directory: rigd's own, not a run
        p = d / name
        real = os.path.realpath(p)
        if real == root or os.path.commonpath([root, real]) != root:
            skipped["symlink pointing outside the directory"] += 1
            continue
        try:
            st = os.stat(p)
        except OSError:
            skipped["dangling or looping symlink, or vanished"] += 1
            continue
        if real in seen:
            skipped["symlink to a run already listed"] += 1
            continue
        if stat.S_ISDIR(st.st_mode):
            if not _split_dir(p):
                skipped["directory that is no split run"] += 1
                continue
        elif not stat.S_ISREG(st.st_mode):
            skipped[_kind(st.st_mode)] += 1
            continue
        elif not name.endswith(".mcap"):
            skipped["file that is not .mcap"] += 1
            continue
        seen.add(real)
        out.append(p)
    return out, skipped


def _split_dir(p: Path) -> bool:
    """A split run's directory: its index, or .mcap parts (by name alone: nothing opened)."""
    try:
        return any(n == INDEX or n.endswith(".mcap") for n in os.listdir(p))
    except OSError:
        return False


def _kind(mode: int) -> str:
    return ("FIFO" if stat.S_ISFIFO(mode) else "socket" if stat.S_ISSOCK(mode) else
            "device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "not a regular file")


def entry(p: Path, header: Callable[[Entry], bool] = lambda e: True) -> Entry | None:
    """One run read: its header, then its summary (the numbers `rigd replay` prints); None if
    `header` refuses the header (start, metadata: no summary computed). A log that does not
    read is an Entry with the error; one whose config does not load here (a law not
    installed) keeps its header with the error."""
    from .run import load

    name = shown(p.name.removesuffix(".mcap"))
    try:
        run = load(p)
    except LogError as exc:
        return Entry(name, shown(p), error=str(exc))
    except OSError as exc:  # vanished or unreadable between the listing and the read
        return Entry(name, shown(p), error=f"{shown(p)}: cannot read: {exc.strerror or exc}")
    e = Entry(name, shown(run.path), start_utc=run.created_utc, run=run.metadata,
              losses=run.losses())
    if not header(e):
        return None
    try:
        s = run.summary()
    except LogError as exc:
        e.error = str(exc)
        return e
    closed = [p["law"] for p in s["laws"] if p["phase"] == "closed_loop"]
    e.laws = list(dict.fromkeys(closed)) or ["open_loop"]
    e.duration_s, e.ticks = s["rig_time_s"], s["ticks"]
    e.stop_reason, e.exit_code = s["stop_reason"], s["exit_code"]
    e.ending = ending_of(e.stop_reason, e.exit_code)
    e.tanks = [{"tank": t["tank"], "ss_erms": t["ss_erms"], "u_norm2": t["u_norm2"]}
               for t in s["tanks"]]
    return e


def listing(d: Path, header: Callable[[Entry], bool] = lambda e: True,
            keep: Callable[[Entry], bool] = lambda e: True) -> Listing:
    """Every run of directory d read (entry), those whose header `header` refuses or whose
    entry `keep` refuses dropped; unreadable logs are always kept (no filter can tell what
    they held)."""
    paths, skipped = candidates(d)
    entries = [e for e in (entry(p, header) for p in paths)
               if e is not None and (e.error is not None or keep(e))]
    return Listing(entries, skipped)


# ---- filters and sort keys (rigd runs --law/--tag/--since/--ending, --sort) ---------------

def since(text: str) -> datetime:
    """An ISO 8601 date or time (UTC unless it says otherwise); ValueError if it is none."""
    t = datetime.fromisoformat(text.strip())
    return t if t.tzinfo is not None else t.replace(tzinfo=timezone.utc)


def started(e: Entry) -> datetime | None:
    try:
        return since(e.start_utc) if e.start_utc else None
    except ValueError:
        return None


def header_matches(e: Entry, tag: str | None = None, after: datetime | None = None) -> bool:
    """The filters the log's header decides (before its summary is computed)."""
    if tag is not None and tag not in (e.run.get("tags") or []):
        return False
    return after is None or ((t := started(e)) is not None and t >= after)


def matches(e: Entry, law: str | None = None, ending: str | None = None) -> bool:
    """The filters its summary decides."""
    if law is not None and law not in e.laws:
        return False
    if ending is not None and e.ending != ending and not (
            ending == "fault" and e.ending in FAULTS):
        return False
    return True


SORT: dict[str, Callable[[Entry], Any]] = {
    "start": lambda e: e.start_utc,
    "name": lambda e: e.name,
    "duration": lambda e: e.duration_s,
    "ticks": lambda e: e.ticks,
    "law": lambda e: ",".join(e.laws),
    "ending": lambda e: e.ending,
    "operator": lambda e: str(e.run.get("operator", "")),
    "erms1": lambda e: e.metric("ss_erms", 1),
    "erms2": lambda e: e.metric("ss_erms", 2),
    "unorm1": lambda e: e.metric("u_norm2", 1),
    "unorm2": lambda e: e.metric("u_norm2", 2),
}


def sorted_by(entries: list[Entry], key: str, reverse: bool = False) -> list[Entry]:
    """Entries by SORT[key]; unreadable ones and NaN figures last either way."""
    f = SORT[key]

    def missing(e: Entry) -> bool:
        v = f(e)
        return e.error is not None or (isinstance(v, float) and math.isnan(v))

    have = sorted((e for e in entries if not missing(e)), key=f, reverse=reverse)
    return have + [e for e in entries if missing(e)]


# ---- output -----------------------------------------------------------------------------

NOTE_CHARS = 60  # the table's note column; --json has every character


def _cell(v: Any, n: int | None = None) -> str:
    """A table cell: shown (no control characters), `|` escaped for the markdown table."""
    return shown(v, n).replace("|", "\\|")


def _num(v: float, fmt: str) -> str:
    return "-" if not isinstance(v, float) or math.isnan(v) else format(v, fmt)


def table(entries: list[Entry]) -> str:
    """A markdown table, one row a readable run; then a line per unreadable log."""
    ok = [e for e in entries if e.error is None or e.ticks]
    n = max((len(e.tanks) for e in ok), default=1) or 1
    head = ["run", "start (UTC)", "law", "duration [s]", "ending", "ticks",
            *[h for i in range(1, n + 1) for h in (f"ss_eRMS{i}", f"‖u{i}‖2")],
            "losses", "operator", "rig", "purpose", "tags", "note"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] if ok else []
    for e in ok:
        m = e.run
        tags = m.get("tags")
        cells = [_cell(e.name), _cell(e.start_utc[:19].replace("T", " ")),
                 _cell(",".join(e.laws)), _num(e.duration_s, ".1f"), _cell(e.ending),
                 str(e.ticks),
                 *[_num(e.metric(k, i), ".4f") for i in range(1, n + 1)
                   for k in ("ss_erms", "u_norm2")],
                 "yes" if e.losses else "",
                 *[_cell(m.get(k, ""), 40) for k in ("operator", "rig", "purpose")],
                 _cell(",".join(map(str, tags)) if isinstance(tags, list) else tags or "", 40),
                 _cell(m.get("note", ""), NOTE_CHARS)]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [f"unreadable: {e.name}: {shown(e.error)}" for e in entries
              if e.error is not None and not e.ticks]
    return "\n".join(lines)


def skipped_line(skipped: Counter) -> str:
    """`skipped 3 entries: FIFO (2), symlink pointing outside the directory (1)`, '' if
    none."""
    if not skipped:
        return ""
    return (f"skipped {sum(skipped.values())} entries: "
            + ", ".join(f"{why} ({n})" for why, n in sorted(skipped.items())))


def main(args) -> int:
    """`rigd runs`: the table (or --json) on stdout; what was skipped on stderr."""
    from ..console import say
    from ..errors import EXIT_OK, EXIT_USAGE
    from ..summary import to_json

    d = Path(args.dir) if args.dir is not None else Path(_default_dir())
    try:
        if not os.path.isdir(d):  # False for a name that cannot be looked up (too long)
            say(f"rigd runs: {shown(d)}: " + ("not a directory" if os.path.lexists(d) else
                                              "no such directory or not a name"))
            return EXIT_USAGE
        after = since(args.since) if args.since is not None else None
    except ValueError:
        say(f"rigd runs: --since {shown(args.since)}: not an ISO 8601 date or time "
            f"(2026-12-23 or 2026-12-23T14:00)")
        return EXIT_USAGE
    try:
        found = listing(d, lambda e: header_matches(e, args.tag, after),
                        lambda e: matches(e, args.law, args.ending))
    except OSError as exc:  # the directory itself unreadable
        say(f"rigd runs: {shown(d)}: cannot list: {exc.strerror or exc}")
        return EXIT_USAGE
    entries = sorted_by(found.entries, args.sort, args.reverse)
    if args.json:
        say(to_json([e.to_json() for e in entries]), out=True)
    elif entries:
        say(table(entries), out=True)
    else:
        say(f"rigd runs: no runs in {shown(d)}" + (" that match" if _filtered(args) else ""))
    if found.skipped:
        say(f"rigd runs: {skipped_line(found.skipped)}")
    return EXIT_OK


def _filtered(args) -> bool:
    return any(getattr(args, k) is not None for k in ("law", "tag", "since", "ending"))


def _default_dir() -> str:
    """[log] dir's default: $RIGD_LOG_DIR, else runs/."""
    from ..sinks.log_config import LogConfig

    return LogConfig().dir
