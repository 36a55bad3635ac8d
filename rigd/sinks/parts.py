"""A split log read back as one run: the parts of a directory (its index.json, in order) or
files named one by one, joined into one Log, so replay, identify and tests see the run as if
it had never been split.

Parts belong to one run when their /rig/config records share `start_epoch_ns` (every part
carries the same record, plus its `part` number); files of different runs stay separate logs
(replay then compares them, as it does for unsplit logs).
"""

from __future__ import annotations

import json
from pathlib import Path

from .mcap_writer import INDEX
from .read import Damage, Log, LogError, read_log


def files_of(arg: str | Path) -> tuple[list[Path], dict | None]:
    """The log files an argument names: itself, or a split run's directory's parts in index
    order (and any .mcap the index does not list, by name); and the index, if any."""
    p = Path(arg)
    if not p.is_dir():
        return [p], None
    index = None
    try:
        index = json.loads((p / INDEX).read_text())
    except (OSError, ValueError):
        pass
    listed = [p / e["file"] for e in (index or {}).get("files", []) if isinstance(e, dict)
              and isinstance(e.get("file"), str)]
    rest = sorted(f for f in p.glob("*.mcap") if f not in listed)
    files = [f for f in listed if f.exists()] + rest
    if not files:
        raise LogError(f"{p}: a directory without .mcap files")
    return files, index


def read_logs(args: list[str]) -> list[Log]:
    """Every argument read, the parts of each split run joined into one Log."""
    out: list[Log] = []
    run: list[Log] = []
    indexes: dict[str, dict] = {}
    for arg in args:
        files, index = files_of(arg)
        for f in files:
            lg = read_log(f)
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
    if end is not None and "run_samples" in end:  # the daemon's count, less the parts before
        if index is not None:  # ... as the index counted them
            before = sum(int(e.get("samples", 0)) for e in index.get("deleted", [])
                         if isinstance(e, dict) and e.get("part", -1) < have[0])
        else:  # ... or as their seq numbers say
            before = int(head["seq"][0]) if len(head) else 0
        end["samples"] = str(int(end["run_samples"]) - before)
    meta = {k: v for k, v in first.meta.items() if k != "part"}
    samples = np.concatenate([lg.samples for lg in parts])
    path = str(Path(first.path).parent) if index is not None else "+".join(
        lg.path for lg in parts)
    damage = Damage(**{k: sum(lg.damage.counts()[k] for lg in parts)
                       for k in first.damage.counts()})
    return Log(path, meta, first.layout, samples, [e for lg in parts for e in lg.events], end,
               "; ".join(notes) or None, damage=damage, writing=last.writing)
