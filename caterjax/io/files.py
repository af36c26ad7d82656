"""Files that outside tools read (docs/model.md), written atomically.

Every file is written to a temporary name in its destination folder and renamed into
place, so a failed run never leaves a half-written or corrupted output; a command that
writes several files stages them all and renames them together at its end (`staged`).
"""

from __future__ import annotations

import contextlib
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


def _plain(obj):
    """JSON-ready copy: arrays to lists, non-finite floats to null."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if hasattr(obj, "shape"):
        return _plain(np.asarray(obj).tolist())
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
    if isinstance(obj, dict) and obj:
        items = (f"{inner}{json.dumps(k)}: {dumps(v, level + 1)}" for k, v in obj.items())
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, list) and any(isinstance(v, (dict, list)) for v in obj):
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
