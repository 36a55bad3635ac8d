"""A split log read back as one run: the parts of a directory (its index.json, in order) or
files named one by one, joined into one Log, so replay, identify and tests see the run as if
it had never been split.

Parts belong to one run when their /rig/config records share `start_epoch_ns` (every part
carries the same record, plus its `part` number); files of different runs stay separate logs
(replay then compares them, as it does for unsplit logs).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..files import FileError, load_json, shown
from ..sinks.mcap_writer import INDEX, INDEX_FORMAT
from .read import Damage, Log, LogError, read_file


INDEX_BYTES = 64 << 20  # an entry is ~250 bytes: a day of 1 s parts is 22 MB
INDEX_DEPTH = 3  # the index, its lists, their entries


def _count(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _seq(v: Any) -> bool:  # -1: a part that holds no sample yet
    return isinstance(v, int) and not isinstance(v, bool) and v >= -1


def _real(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


# an index entry's fields (as rigd.sinks.mcap_writer.Part.entry writes them) and their checks
_ENTRY = {"file": ("a file name in the directory", lambda v: isinstance(v, str) and v not in (
              "", ".", "..") and "/" not in v and "\x00" not in v),
          "part": ("a part number >= 0", _count), "closed": ("true or false", lambda v:
                                                              isinstance(v, bool)),
          "samples": ("a count >= 0", _count), "first_seq": ("a seq >= -1", _seq),
          "last_seq": ("a seq >= -1", _seq), "start_t": ("a number", _real),
          "end_t": ("a number", _real), "start_ns": ("an integer", _count),
          "end_ns": ("an integer", _count), "bytes": ("a count >= 0", _count)}
_NEEDED = ("file", "part", "samples")  # what reading uses; the others are checked if there


def check_index(doc: Any, source: str) -> dict:
    """A split directory's index.json as the writer writes it; LogError naming the file and
    the first field that is not (`files[2].samples: must be a count >= 0, got 'lots'`)."""
    def bad(where: str, what: str, got: Any) -> LogError:
        r = repr(got)
        return LogError(f"{source}: {where}: must be {what}, got "
                        f"{r if len(r) <= 60 else r[:57] + '...'}")

    if not isinstance(doc, dict):
        raise bad("(top level)", "a JSON object", doc)
    if doc.get("format", INDEX_FORMAT) != INDEX_FORMAT:
        raise bad("format", repr(INDEX_FORMAT), doc["format"])
    if not isinstance(doc.get("complete", False), bool):
        raise bad("complete", "true or false", doc["complete"])
    for key in ("files", "deleted"):
        entries = doc.get(key, [])
        if not isinstance(entries, list):
            raise bad(key, "a list of entries", entries)
        for i, e in enumerate(entries):
            if not isinstance(e, dict):
                raise bad(f"{key}[{i}]", "an entry {file, part, samples, ...}", e)
            for name, (what, ok) in _ENTRY.items():
                if (name in e or name in _NEEDED) and not ok(e.get(name)):
                    raise bad(f"{key}[{i}].{name}", what, e.get(name, "nothing"))
    return doc


def read_index(d: Path) -> dict | None:
    """A split directory's index, checked (check_index); None if it has none; LogError for
    one that is not a readable index (a FIFO, too large, not JSON, nested, wrong types)."""
    path = d / INDEX
    if not os.path.lexists(path):
        return None
    try:
        doc = load_json(path, "split log index", INDEX_BYTES, INDEX_DEPTH)
    except FileError as exc:
        raise LogError(str(exc)) from None
    return check_index(doc, shown(path))


def is_dir(p: Path) -> bool:
    """p is a directory; LogError naming it where the name cannot be looked up at all (too
    long, a component not a directory's): Path.is_dir raises for some of those."""
    try:
        return p.is_dir()
    except OSError as exc:
        raise LogError(f"{shown(p)}: {exc.strerror}") from None


def resolve(arg: str | Path) -> Path:
    """The log a user's name means: the name itself if it exists, else, for X.mcap, the split
    log directory X/ the daemon wrote for `--log X.mcap` (so every command opens a run by the
    name it was logged under, split or not)."""
    p = Path(arg)
    if os.path.lexists(p) or p.suffix != ".mcap":
        return p
    d = p.with_suffix("")
    return d if is_dir(d) and (os.path.lexists(d / INDEX) or any(d.glob("*.mcap"))) else p


def files_of(arg: str | Path) -> tuple[list[Path], dict | None]:
    """The log files an argument names (resolve): itself, or a split run's directory's parts in
    index order (and any .mcap the index does not list, by name); and the index, if any.
    LogError for a directory whose index is not readable (`rigd replay DIR/*.mcap` reads the
    parts without it)."""
    p = resolve(arg)
    if not is_dir(p):
        return [p], None
    try:
        index = read_index(p)
    except LogError as exc:
        raise LogError(f"{exc} (name the parts to read them without it: {shown(p)}/"
                       f"*.mcap)") from None
    listed = [p / e["file"] for e in (index or {}).get("files", [])]
    rest = sorted(f for f in p.glob("*.mcap") if f not in listed)
    files = [f for f in listed if os.path.lexists(f)] + rest
    if not files:
        raise LogError(f"{shown(p)}: a directory without .mcap files")
    return files, index


def read_log(path: str | Path) -> Log:
    """The run a path names: a log file, or a split run's directory or the name it was logged
    under (`--log X.mcap` wrote X/), its parts joined; LogError if a directory holds several
    runs."""
    if not is_dir(resolve(path)):
        return read_file(path)
    (log, *more) = read_logs([str(path)])
    if more:
        raise LogError(f"{path}: holds {1 + len(more)} runs; name one of its files")
    return log


def read_logs(args: list[str]) -> list[Log]:
    """Every argument read, the parts of each split run joined into one Log."""
    out: list[Log] = []
    run: list[Log] = []
    indexes: dict[str, dict] = {}
    for arg in args:
        files, index = files_of(arg)
        for f in files:
            lg = read_file(f)
            if index is not None:
                indexes[lg.path] = index
            if run and not _same_run(run[-1], lg):
                out.append(join(run, indexes))
                run = []
            run.append(lg)
    if run:
        out.append(join(run, indexes))
    return out


def _same_run(a: Log, b: Log) -> bool:
    ka, kb = a.meta.get("start_epoch_ns"), b.meta.get("start_epoch_ns")
    return ka is not None and ka == kb and "part" in a.meta and "part" in b.meta


def join(parts: list[Log], indexes: dict[str, dict] | None = None) -> Log:
    """One Log of a run's parts, in part order: samples and events concatenated, the config of
    the first, the end of the last; what is missing (deleted by retention, unreadable) is said
    in `truncated` and counted out of the end's sample total."""
    if len(parts) == 1 and "part" not in parts[0].meta:
        return parts[0]
    import numpy as np

    parts = sorted(parts, key=lambda lg: lg.meta.get("part", 0))
    first, last = parts[0], parts[-1]
    for lg in parts[1:]:
        if (lg.layout.names, lg.layout.types) != (first.layout.names, first.layout.types):
            raise LogError(f"{lg.path}: its sample fields differ from {first.path}'s; not "
                           f"parts of one run")
    notes = [f"{lg.path}: {lg.truncated}" for lg in parts if lg.truncated]
    have = [lg.meta.get("part", 0) for lg in parts]
    gaps = sorted(set(range(have[0], have[-1] + 1)) - set(have))
    if gaps:
        notes.append(f"parts {gaps} of the split run are missing")
    head = first.samples
    if have[0] > 0:
        t0 = float(head["t"][0]) if len(head) else 0.0
        notes.append(f"parts 0-{have[0] - 1} were deleted (retention) or are missing: the run "
                     f"is here from t = {t0:.3f} s")
    index = (indexes or {}).get(first.path)
    end = dict(last.end) if last.end is not None else None
    run_samples = (end or {}).get("run_samples")  # decimal or "" (read.implausible_end)
    if run_samples:
        # the daemon's count, less the parts before: as the index counted them, or as their
        # seq numbers say
        before = sum(e["samples"] for e in index.get("deleted", []) if e["part"] < have[0]
                     ) if index is not None else int(head["seq"][0]) if len(head) else 0
        end["samples"] = str(int(run_samples) - before)
    elif end is not None and "run_samples" in end:  # "": a daemon killed gave no count
        del end["samples"]  # the last part's own count is not the run's
    meta = {k: v for k, v in first.meta.items() if k != "part"}
    samples = np.concatenate([lg.samples for lg in parts])
    path = str(Path(first.path).parent) if index is not None else "+".join(
        lg.path for lg in parts)
    damage = Damage(**{k: sum(lg.damage.counts()[k] for lg in parts)
                       for k in first.damage.counts()})
    return Log(path, meta, first.layout, samples, [e for lg in parts for e in lg.events], end,
               "; ".join(notes) or None, damage=damage, writing=last.writing)
