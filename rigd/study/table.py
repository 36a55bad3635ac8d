"""A study's one table: a row per run with its parameters (grid levels, varied values) and its
summary record, as columns; written as Parquet (pyarrow) and CSV."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from .plan import Study
from .spec import METRICS
from .worker import failed

RECORD = ("status", "error", "controller", "exit_code", "stop_reason", "trips", "warnings",
          "ticks", "wall_s", "ticks_per_s", "cpu_s")


def columns(study: Study, records: dict[int, dict[str, Any]]) -> dict[str, list[Any]]:
    """Column name -> values, one per row in row order; a row without a record is 'missing'."""
    axes = [a.label for a in study.spec.grid]
    keys = list(dict.fromkeys(k for r in study.rows for k in r.params))
    n = study.base.rig.tanks
    metric_cols = [f"tank{i}.{m}" for i in range(1, n + 1) for m in (*METRICS, "ss_bad_samples")]
    names = ["id", "sample", *axes, *keys, *RECORD, *metric_cols, "command"]
    cols: dict[str, list[Any]] = {c: [] for c in names}
    for row in study.rows:
        rec = records.get(row.id) or {**failed("not run"), "status": "missing"}
        values = {"id": row.id, "sample": row.sample, **row.cell, **row.params, **rec,
                  "command": study.command(row)}
        for c in names:
            cols[c].append(values.get(c))
    return cols


def _array(values: list[Any], nan_null: bool = False):
    """A pyarrow array of one type: numbers as float64/int64, else strings (None stays null;
    NaN too with nan_null)."""
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.array(values, pa.bool_())
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.array(values, pa.int64())
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       for v in present):
        return pa.array([None if v is None else float(v) for v in values], pa.float64(), from_pandas=nan_null)
    return pa.array([None if v is None else str(v) for v in values], pa.string())


def to_arrow(cols: dict[str, list[Any]], nan_null: bool = False):
    import pyarrow as pa

    return pa.table({name: _array(v, nan_null) for name, v in cols.items()})


def write(cols: dict[str, list[Any]], out: Path, stem: str = "results") -> tuple[Path, Path]:
    """<stem>.parquet and <stem>.csv in out (NaN stays NaN in Parquet, empty in CSV)."""
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    from .store import write_atomic

    pq_path, csv_path = out / f"{stem}.parquet", out / f"{stem}.csv"
    sink = io.BytesIO()
    pq.write_table(to_arrow(cols), sink)
    write_atomic(pq_path, sink.getvalue())
    sink = io.BytesIO()
    pcsv.write_csv(to_arrow(cols, nan_null=True), sink)
    write_atomic(csv_path, sink.getvalue().decode("utf-8"))
    return pq_path, csv_path
