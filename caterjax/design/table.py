"""The results table of a sweep: CSV text <-> columns, merging chunks, the best row,
Parquet.

Columns by name: numpy float arrays ('' -> NaN), int arrays for design, n_segments,
ok, feasible and tol_met, a list of str for status.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import sys
from pathlib import Path

import numpy as np

from ..io.files import atomic_path

INTEGER = ("design", "n_segments", "ok", "feasible", "tol_met")  # int columns; status: str


def to_csv(rows) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    return buffer.getvalue()


def read_table(path) -> dict:
    """A results CSV -> columns by name: numpy float arrays ('' -> NaN), int arrays for
    design, n_segments, tol_met and ok, a list of str for status."""
    return parse_table(Path(path).read_text())


def parse_table(text: str) -> dict:
    header, *rows = list(csv.reader(io.StringIO(text)))
    table = {}
    for j, name in enumerate(header):
        cells = [row[j] for row in rows]
        if name == "status":
            table[name] = [sys.intern(c) for c in cells]  # a few distinct texts
        elif name in INTEGER:
            table[name] = np.array(cells, dtype=int)
        else:
            table[name] = np.array([float(c) if c else math.nan for c in cells])
    return table


def best_design(spec, table: dict) -> dict | None:
    """The ok (and, with constraints, feasible) design with the best spec.metric (first
    on ties), or None."""
    good = table["ok"] == 1
    if "feasible" in table:
        good = good & (table["feasible"] == 1)
    score = np.where(good, table[spec.metric], np.nan)
    score = score if spec.maximize else -score
    if not np.any(np.isfinite(score)):
        return None
    i = int(np.nanargmax(np.where(np.isfinite(score), score, np.nan)))
    row = {k: (v[i] if isinstance(v, list) else v[i].item()) for k, v in table.items()}
    return dict(row, metric=spec.metric, maximize=spec.maximize, row=i)


def no_best_reason(spec, table: dict) -> str:
    """Why `best_design` found none: no design ok, none ok that meets the
    constraints, or none of those with a finite spec.metric."""
    good = table["ok"] == 1
    if not np.any(good):
        return "no design is ok (their reasons are in results.csv, column status)"
    if "feasible" in table and not np.any(good & (table["feasible"] == 1)):
        return "no ok design meets the constraints (results.csv, column feasible)"
    return (
        f"no ok design has a finite {spec.metric} to rank (e.g. inf: never reached;"
        " results.csv, column status)"
    )


def concat_tables(tables) -> dict:
    """Tables of consecutive chunks -> one table (same columns)."""
    parts = {}
    for table in tables:
        for name, column in table.items():
            parts.setdefault(name, []).append(column)
    return {
        name: list(itertools.chain.from_iterable(cols))
        if name == "status"
        else np.concatenate(cols)
        for name, cols in parts.items()
    }


def write_parquet(path, table: dict) -> bool:
    """Write a table (columns as `parse_table` returns them) as Parquet, atomically: int64
    columns for design, n_segments, ok, feasible and tol_met, string for status, float64
    for the rest (NaN where the CSV cell is empty). False, writing nothing, when pyarrow
    (the optional extra `parquet`) is not installed."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    arrays = {}
    for name, column in table.items():
        if name == "status":
            arrays[name] = pa.array(column, type=pa.string())
        else:
            dtype = np.int64 if name in INTEGER else np.float64
            arrays[name] = pa.array(np.asarray(column, dtype=dtype))
    with atomic_path(path) as tmp:
        pq.write_table(pa.table(arrays), tmp)
    return True
