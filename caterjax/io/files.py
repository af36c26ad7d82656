"""Files that outside tools read (docs/model.md), written atomically.

Every file is written to a temporary name in its destination folder and renamed into
place, so a failed run never leaves a half-written or corrupted output; a command that
writes several files stages them all and renames them together at its end (`staged`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..models.protocol import column_unit


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside `path`; rename it onto `path` only on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would make outputs private
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


@contextlib.contextmanager
def staged(folder, outputs=()):
    """Yield a hidden temporary folder inside `folder` for all of one command's output
    files; on success each is renamed into `folder`, on failure (an error, Ctrl-C) the
    temporary folder is removed. Renaming is the only step that replaces anything, and
    it comes last, so a failed command leaves the previous outputs as they were, none
    mixed with new ones.

    outputs: the names of every file the command can write (its figures with and
    without their options). Those of them this run did not write are removed from
    `folder` after the renames: an earlier run's posterior.png or crawl.png would
    otherwise sit beside the new outputs as if it were theirs."""
    folder = Path(folder)
    stage = Path(tempfile.mkdtemp(dir=folder, prefix=".caterjax-staging-"))
    try:
        yield stage
        written = sorted(stage.iterdir())
        for item in written:
            os.replace(item, folder / item.name)
        for name in set(outputs) - {item.name for item in written}:
            stale = folder / name
            if stale.is_file() or stale.is_symlink():
                stale.unlink()
    finally:
        shutil.rmtree(stage, ignore_errors=True)


class _Text(str):
    """JSON text already written: a numeric array's (`_array_text`)."""


def _array_text(a: np.ndarray, memo: dict) -> str:
    """A 1-D array of numbers (bool, int or float) as one JSON list, as json.dumps
    writes the list of its values (floats by repr: they read back exactly), non-finite
    floats as null. An array equal to one written before in the same document (a
    trace's times, in each of its columns' residuals) is written once; a constant one
    (a column's sigma) formats its value once. json.dumps of a list of floats is the
    fastest writer here: ~1.3 s per 1e6 floats on the 2-core machine, against 1.6-1.8 s
    for numpy's astype(str) or %.17g (2026-12-25); the recursive copy this replaced
    took as long again per value."""
    key = (a.dtype.str, a.shape, hashlib.blake2b(a.tobytes(), digest_size=16).digest())
    if key in memo:
        return memo[key]
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        values = a.astype(object)
        values[~np.isfinite(a)] = None
        text = json.dumps(values.tolist())
    elif a.size > 1 and (a == a[0]).all() and (np.signbit(a) == np.signbit(a[0])).all():
        text = "[" + ", ".join([json.dumps(a[:1].tolist())[1:-1]] * a.size) + "]"
    else:
        text = json.dumps(a.tolist())
    memo[key] = _Text(text)
    return memo[key]


def _plain(obj, memo=None):
    """JSON-ready copy: arrays to lists (1-D numeric ones to their JSON text,
    `_array_text`), non-finite floats to null."""
    memo = {} if memo is None else memo
    if isinstance(obj, dict):
        return {str(k): _plain(v, memo) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v, memo) for v in obj]
    if hasattr(obj, "shape"):
        a = np.asarray(obj)
        if a.ndim == 1 and a.dtype.kind in "biuf":
            return _array_text(a, memo)
        if a.ndim >= 2 and a.dtype.kind in "biuf":
            return [_plain(row, memo) for row in a]
        return _plain(a.tolist(), memo)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def dumps(obj, level: int = 0) -> str:
    """JSON text of a `_plain` object: objects and lists of lists indented by 2 per
    level, a list of numbers, strings or nulls on one line (a trace's residuals are
    one line per array, not one per sample)."""
    pad, inner = "  " * level, "  " * (level + 1)
    if isinstance(obj, _Text):
        return obj
    if isinstance(obj, dict) and obj:
        items = (f"{inner}{json.dumps(k)}: {dumps(v, level + 1)}" for k, v in obj.items())
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, list) and any(isinstance(v, (dict, list, _Text)) for v in obj):
        items = (inner + dumps(v, level + 1) for v in obj)
        return "[\n" + ",\n".join(items) + "\n" + pad + "]"
    return json.dumps(obj)


def write_json(path, obj) -> None:
    """Write `obj` as indented JSON (NaN/inf become null; `dumps`)."""
    with atomic_path(path) as tmp:
        tmp.write_text(dumps(_plain(obj)) + "\n")


def write_table(path, columns: dict) -> None:
    """Write equal-length 1-D columns (name -> array) as CSV with a header row."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    with atomic_path(path) as tmp:
        np.savetxt(
            tmp, data, delimiter=",", header=",".join(names), comments="", fmt="%.10g"
        )


def trajectory_columns(model, traj) -> dict:
    """Trajectory as CSV columns: t, coordinates, rates, temperatures (SI, rad, degC)."""
    names = model.columns()
    columns = {"t": np.asarray(traj.t)}
    for field in ("q", "v", "T"):
        values = np.asarray(getattr(traj, field))
        for i, name in enumerate(names[field]):
            columns[name] = values[:, i]
    return columns


def trajectory_table(model, traj) -> dict:
    """`trajectory_columns` with 'name [unit]' keys, the trace CSV schema's header
    (data/README.md): `caterjax simulate`'s trajectory.csv is a valid trace file."""
    columns = trajectory_columns(model, traj)
    return {
        f"{name} [{'s' if name == 't' else column_unit(model, name)}]": values
        for name, values in columns.items()
    }
