"""A study's results on disk: `<out>/study.json` (what the rows are) and one JSON file per
finished run in `<out>/runs/`, each written atomically (a temporary file, fsync, rename), so
a study that is killed at any moment resumes with every finished run kept and none half
written. A directory that holds another study's results (other rows, another base config) is
refused rather than mixed.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path
from typing import Any

from .. import files
from .plan import Study, StudyError

MANIFEST_BYTES = 64 << 20  # the rows' --set lists: ~100 bytes a row, 10**5 rows and more
RESULT_BYTES = 1 << 20  # one run's summary is a few kB
MAX_DEPTH = 16  # the records are run summaries: a few levels


def _manifest(study: Study) -> dict[str, Any]:
    from .. import __version__

    return {"study": str(study.path), "base": str(study.base_path),
            "base_sha256": hashlib.sha256(study.base_text.encode()).hexdigest(),
            "rigd_version": __version__,
            "rows": [{"id": r.id, "sets": list(r.sets)} for r in study.rows]}


def _continued(have: Any, want: dict[str, Any]) -> bool:
    """Whether the directory's manifest `have` is this study's, or this study with fewer
    plants: rows are plant-major and plant j's draws depend on (seed, j) alone, so raising
    `samples` appends rows and leaves the first ones as they were, their results kept."""
    if not isinstance(have, dict) or have.get("base_sha256") != want["base_sha256"]:
        return False
    rows = have.get("rows")
    return isinstance(rows, list) and rows == want["rows"][:len(rows)]


def write_atomic(path: Path, data: str | bytes) -> None:
    """rigd.files.write_atomic through a temporary name of this process's own."""
    files.write_atomic(path, data, path.with_name(f".{path.name}.{os.getpid()}.tmp"))


class Store:
    def __init__(self, study: Study, out: Path) -> None:
        self.study, self.out = study, out
        self.runs = out / "runs"

    def open(self, fresh: bool = False) -> dict[int, dict[str, Any]]:
        """Create or reopen the directory; the records already there, by row id."""
        want = _manifest(self.study)
        mpath = self.out / "study.json"
        if fresh and self.runs.is_dir():
            for p in self.runs.glob("*.json"):
                p.unlink()
        if os.path.lexists(mpath) and not fresh:
            try:
                have = files.load_json(mpath, "study manifest", MANIFEST_BYTES, MAX_DEPTH)
            except files.FileError as exc:
                raise StudyError(f"{exc}; use another --out, or --fresh to start over"
                                 ) from None
            if not _continued(have, want):
                raise StudyError(f"{self.out} holds the results of a different study (its rows "
                                 f"or base config differ from {self.study.path}'s); use "
                                 f"another --out, or --fresh to discard them")
        self.runs.mkdir(parents=True, exist_ok=True)
        write_atomic(mpath, json.dumps(want, indent=1))
        return self._done()

    def _done(self) -> dict[int, dict[str, Any]]:
        out = {}
        sets = {r.id: list(r.sets) for r in self.study.rows}
        for p in sorted(self.runs.glob("*.json")):
            try:
                d = files.load_json(p, "study result", RESULT_BYTES, MAX_DEPTH)
                rid = d["id"]
                ok = type(rid) is int and d["sets"] == sets.get(rid) and isinstance(
                    d["record"], dict)
            except (files.FileError, KeyError, TypeError):
                ok = False
            if not ok:  # cannot happen through write_atomic; a hand-edited or foreign file
                print(f"rigd study: {p}: not a result of this study's rows; it is run again",
                      file=sys.stderr)
                continue
            out[rid] = d["record"]
        return out

    def put(self, row_id: int, record: dict[str, Any]) -> None:
        sets = list(self.study.rows[row_id].sets)
        write_atomic(self.runs / f"{row_id:06d}.json",
                     json.dumps({"id": row_id, "sets": sets, "record": record}))

    def log_path(self, row_id: int) -> str:
        (self.out / "logs").mkdir(exist_ok=True)
        return str((self.out / "logs" / f"{row_id:06d}.mcap").resolve())
