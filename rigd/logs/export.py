"""`rigd export`: a run's log as MATLAB .mat, Parquet or CSV, for the tools a lab analyses in.

Every format holds every sample that checked out, bit for bit, and the run's events, commands,
marks, units and config, so the export is the whole run and the log is not needed beside it.
Each is written to a temporary file in the output's directory and renamed into place: a failed
or interrupted export leaves nothing half-written, and an existing file is replaced only with
--force.
"""

from __future__ import annotations

import csv
import errno
import importlib
import json
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

from .run import Run
from ..errors import EXIT_USAGE, RigdError

# The .mat's signal groups, by the record's declared field names (rigd/runtime/record.py; per-tank ones
# unexpanded). `t` is every group's time base; every other field is in exactly one group: the
# law's record fields (the controller registry) in `law`, a field today's record does not
# declare (another rigd version, a law not installed here) in `other`.
GROUPS: dict[str, tuple[str, ...]] = {
    "timing": ("seq", "k", "wall_ns", "lateness_us", "compute_us", "read_us", "update_us",
               "write_us", "sink_us"),
    "levels": ("y", "yr", "yr_dot"),
    "pumps": ("u", "u_raw"),
    "observer": ("xhat", "dhat", "dhat_dot"),
    "law": ("sigma",),
    "mode": ("saturated", "held", "closed_loop"),
}
FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO)  # a resource fault (exit 3)
EXTRA = "analysis"  # the pyproject extra that brings scipy, pandas, pyarrow and matplotlib


class ExportError(RigdError):
    """An export that cannot be made as asked (bad output path, a file in the way); the
    message names the path and the reason."""

    exit_code = EXIT_USAGE


def groups(run: Run) -> dict[str, list[str]]:
    """The run's sample fields (t aside) by .mat group, in record order within each."""
    from ..runtime import record
    from ..control import controllers

    home = {base: g for g, bases in GROUPS.items() for base in bases}
    home |= {f.name: "law" for f in controllers.record_fields()}
    base = {n: f.name for f in record.declared() for n in f.names(run.tanks)}
    out: dict[str, list[str]] = {g: [] for g in GROUPS}
    for n in run.fields:
        if n != "t":
            out.setdefault(home.get(base.get(n, ""), "other"), []).append(n)
    return out


def about(run: Run) -> dict[str, Any]:
    """What the run is, beside its samples: the same keys in the .mat's `meta` and the
    Parquet file's metadata."""
    return {"name": run.name, "path": os.path.abspath(run.path), "rigd_version": run.rigd_version,
            "created_utc": run.created_utc, "controller": run.controller, "tanks": run.tanks,
            "fields": list(run.fields), "losses": run.losses(), "config": run.config,
            "toml": run.toml}


def _cells(values: list[str]) -> Any:
    """Text as a MATLAB column cell array of char (cellstr)."""
    import numpy as np

    return np.array(values, dtype=object)


def _table(rows: list[tuple], names: tuple[str, ...]) -> dict[str, Any]:
    """A table-like struct: one column per name, `t` float64 and the rest cellstr
    (struct2table in MATLAB makes it a table)."""
    import numpy as np

    cols = list(zip(*rows)) if rows else [()] * len(names)
    return {n: np.array(c, dtype=np.float64) if n == "t" else _cells(list(c))
            for n, c in zip(names, cols)}


def write_mat(run: Run, paths: list[Path]) -> None:
    """MATLAB 5 .mat (scipy.io.savemat): a struct per signal group (GROUPS), each with its
    `units`; `events`, `commands` and `marks` as table-like structs; `meta`."""
    import scipy.io

    units = run.units()
    doc: dict[str, Any] = {}
    for g, names in groups(run).items():
        cols = ["t", *names]
        doc[g] = {n: run[n] for n in cols} | {"units": {n: units[n] for n in cols}}
    doc["events"] = _table(run.events, ("t", "severity", "code", "message"))
    doc["commands"] = _table([(c.t, c.method, c.by, json.dumps(c.params)) for c in run.commands],
                             ("t", "method", "by", "params"))
    doc["marks"] = _table(run.marks, ("t", "note", "by"))
    meta = about(run)
    doc["meta"] = meta | {"config": json.dumps(meta["config"]), "fields": _cells(meta["fields"]),
                          "losses": _cells(meta["losses"])}
    with open(paths[0], "r+b") as f:
        scipy.io.savemat(f, doc, long_field_names=True, oned_as="column", do_compression=True)
        f.seek(0)  # the header's 116 bytes of text: what made it, not the clock (reproducible)
        from .. import __version__

        head = f"MATLAB 5.0 MAT-file, written by rigd {__version__} export from the run of " \
               f"{run.created_utc}"
        f.write(head.encode("ascii", "replace")[:116].ljust(116))


def write_parquet(run: Run, paths: list[Path]) -> None:
    """One Parquet table, a column per field with its own type, rig time first; the units
    (also each field's `unit` metadata), events, commands, marks and config as JSON in the
    schema's metadata under b"rigd"."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    units = run.units()
    order = ["t", *(n for n in run.fields if n != "t")]
    cols = [np.ascontiguousarray(run[n]) for n in order]
    schema = pa.schema([pa.field(n, pa.from_numpy_dtype(c.dtype), nullable=False,
                                 metadata={"unit": units[n]}) for n, c in zip(order, cols)],
                       metadata={"rigd": json.dumps(about(run) | {
                           "units": units,
                           "events": [e._asdict() for e in run.events],
                           "commands": [c._asdict() for c in run.commands],
                           "marks": [m._asdict() for m in run.marks]})})
    table = pa.Table.from_arrays([pa.array(c) for c in cols], schema=schema)
    # no dictionary for floats: its memo table takes every NaN for one, which would lose bits
    plain = [n for n, c in zip(order, cols) if c.dtype.kind != "f"]
    pq.write_table(table, str(paths[0]), use_dictionary=plain, compression="zstd")


def samples_csv(run: Run, path: str | Path) -> None:
    """Every sample, one row per tick, the log's field names as the header; floats as repr
    (exact: float(text) gives the same number back), bool as 0/1 (`rigd replay --csv`)."""
    import numpy as np

    s = run.samples
    cols = [(s[n].astype(np.uint8) if s[n].dtype == np.bool_ else s[n]).tolist()
            for n in run.fields]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(run.fields)
        w.writerows(zip(*cols))


def write_csv(run: Run, paths: list[Path]) -> None:
    """The samples (samples_csv), and beside them every event: t, severity, code, message
    (commands are the `cmd_<method>` events, marks `cmd_mark`)."""
    samples_csv(run, paths[0])
    with open(paths[1], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(("t", "severity", "code", "message"))
        w.writerows(run.events)


class Format(NamedTuple):
    write: Callable[[Run, list[Path]], None]  # writes the run to each of outputs()' paths
    suffix: str
    siblings: tuple[str, ...] = ()  # further files, named stem + each
    needs: tuple[str, ...] = ()  # modules of the `analysis` extra it imports

    def outputs(self, out: Path) -> list[Path]:
        stem = out.name.removesuffix(self.suffix)
        return [out, *(out.with_name(stem + s) for s in self.siblings)]


FORMATS: dict[str, Format] = {
    "mat": Format(write_mat, ".mat", needs=("scipy.io",)),
    "parquet": Format(write_parquet, ".parquet", needs=("pyarrow.parquet",)),
    "csv": Format(write_csv, ".csv", siblings=("-events.csv",)),
}


def targets(run: Run, fmt: Format, output: str | Path | None) -> list[Path]:
    """Where the export goes: next to the log (X.mcap, or a split run's X/, -> X.mat), into
    -o's directory if it is one, else -o itself."""
    out = Path(output) if output is not None else None
    if out is None or out.is_dir():
        base = Path(run.path).parent if out is None else out
        out = base / (run.name + fmt.suffix)
    if not out.parent.is_dir():
        raise ExportError(f"{_shown(out)}: its directory {_shown(out.parent)} does not exist")
    return fmt.outputs(out)


def export(run: Run, to: str, output: str | Path | None = None,
           force: bool = False) -> list[Path]:
    """Write the run in format `to` (a FORMATS key); the paths written. ExportError if a
    target exists (without force) or cannot be written; ImportError naming the missing
    library of the analysis extra."""
    fmt = FORMATS[to]
    for mod in fmt.needs:
        importlib.import_module(mod)
    paths = targets(run, fmt, output)
    logs = _log_files(run)
    for p in paths:
        try:
            st = os.lstat(p)
        except FileNotFoundError:
            continue
        except OSError as exc:
            raise ExportError(f"{_shown(p)}: {exc.strerror}") from None
        if not (stat.S_ISREG(st.st_mode) or stat.S_ISLNK(st.st_mode)):
            raise ExportError(f"{_shown(p)}: exists and is not a file (a directory, FIFO or "
                              f"device): --force replaces only a file")
        if (st.st_dev, st.st_ino) in logs or (p.exists() and _identity(p) in logs):
            raise ExportError(f"{_shown(p)}: is the log being exported")
        if not force:
            raise ExportError(f"{_shown(p)}: exists (--force replaces it)")
    temps: list[Path] = []
    try:
        for p in paths:
            fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".part")
            os.close(fd)
            temps.append(Path(tmp))
        fmt.write(run, temps)
        mode = 0o666 & ~_umask()  # mkstemp's 0600 -> what a new file would have had
        for tmp, p in zip(temps, paths):
            os.chmod(tmp, mode)
            os.replace(tmp, p)
    except ValueError as exc:  # e.g. a field name the format cannot hold
        raise ExportError(f"{_shown(paths[0])}: cannot be written as {to}: {exc}") from None
    except OSError as exc:  # name the target, not its temporary file
        where = dict(zip(map(str, temps), map(str, paths))).get(str(exc.filename), paths[0])
        raise OSError(exc.errno, exc.strerror or str(exc), str(where)) from None
    finally:  # a failed or interrupted export leaves nothing (after os.replace: no-op)
        for tmp in temps:
            tmp.unlink(missing_ok=True)
    return paths


def _shown(p: object) -> str:
    """A path in a message: one printable line, whatever its name holds (a newline, ESC)."""
    from ..console import shown

    return shown(str(p))


def _identity(p: Path) -> tuple[int, int]:
    st = os.stat(p)
    return st.st_dev, st.st_ino


def _log_files(run: Run) -> set[tuple[int, int]]:
    """The files the run was read from (a split run: its directory's parts), so that no
    --force replaces the log with its own export."""
    where = Path(run.path)
    files = sorted(where.glob("*.mcap")) if where.is_dir() else [where]
    out = set()
    for f in files:
        try:
            out.add(_identity(f))
        except OSError:
            pass
    return out


def _umask() -> int:
    old = os.umask(0)
    os.umask(old)
    return old


def main(args) -> int:
    """`rigd export LOG --to FORMAT [-o OUT] [--force]`: the paths written on stdout."""
    from ..console import say
    from ..errors import EXIT_DRIVER, EXIT_ERROR, EXIT_OK, EXIT_USAGE
    from .read import LogError
    from .run import load

    try:
        run = load(args.log)
    except LogError as exc:
        say(f"rigd export: {exc}")
        return EXIT_USAGE
    for loss in run.losses():
        say(f"rigd export: {_shown(run.path)}: {loss}")
    try:
        written = export(run, args.to, args.output, args.force)
    except ImportError as exc:
        say(f"rigd export: --to {args.to} needs {exc.name or 'a library'}, which is not "
            f"installed: pip install 'rigd[{EXTRA}]'")
        return EXIT_ERROR
    except ExportError as exc:
        say(f"rigd export: {exc}")
        return EXIT_USAGE
    except OSError as exc:
        say(f"rigd export: {_shown(exc.filename)}: {exc.strerror}")
        return EXIT_DRIVER if exc.errno in FULL else EXIT_USAGE
    for p in written:
        say(_shown(p), out=True)
    return EXIT_OK
