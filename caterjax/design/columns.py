"""A sweep's results table: its columns, their units, and one chunk's rows as CSV
cells."""

from __future__ import annotations

import numpy as np

from ..models.protocol import coordinate_unit
from . import metrics
from .chunks import Chunk
from .constraints import VIOLATED_NOTE, feasible
from .spec import SweepSpec

ESTIMATES = ("err_est", "dt_used")  # per-row columns of the error estimate (m or rad, s)


def metric_columns(spec: SweepSpec) -> list[str]:
    """The metric columns (of the largest n_segments: the others leave theirs empty)."""
    return list(metrics.names(spec.setup.model(max(spec.setup.n_segments))))


def columns(spec: SweepSpec) -> list[str]:
    """Table header: design, varied parameters, n_segments, metrics, err_est (the
    error estimate of the final coordinates, m or rad), dt_used (s), tol_met, ok,
    (feasible with constraints), status."""
    feasible = ["feasible"] if spec.constraints else []
    head = ["design", *spec.names, "n_segments"]
    extra = [*ESTIMATES, "tol_met"]
    return [*head, *metric_columns(spec), *extra, "ok", *feasible, "status"]


def chunk_rows(spec, model, chunk: Chunk, points, values, flags) -> list[list]:
    """The table rows of one chunk; floats as repr (exact), '' where not applicable."""
    rows = slice(0, chunk.stop - chunk.start)
    design = slice(chunk.start, chunk.stop)
    offset = spec.setup.n_segments.index(chunk.n_segments) * spec.n_points
    n = rows.stop
    cells = [range(offset + design.start, offset + design.stop)]
    cells += [map(repr, points[name][design].tolist()) for name in spec.names]
    cells.append([chunk.n_segments] * n)
    # a diverged run's metrics are no numbers of the model (a crawl at 100x its
    # stability limit "travelled" -6.3e266 m): left empty, the status says why
    diverged = ~flags["finite"][rows] | ~flags.get("estimate", flags["finite"])[rows]
    for name in metric_columns(spec):
        text = _float_cells(values[name][rows]) if name in values else [""] * n
        cells.append(["" if d else c for c, d in zip(text, diverged, strict=True)])
    for name in ESTIMATES:
        cells.append(_float_cells(values[name][rows]))
    cells.append(flags["tol"][rows].astype(int).tolist())
    cells.append(flags["ok"][rows].astype(int).tolist())
    status = metrics.status(model, {k: v[rows] for k, v in flags.items()})
    if spec.constraints:
        here = {k: v[rows] for k, v in values.items()}
        held = np.asarray(feasible(spec.constraints, here))
        cells.append(held.astype(int).tolist())
        status = [
            s if ok else ("" if s == "ok" else s + "; ") + VIOLATED_NOTE
            for s, ok in zip(status, held, strict=True)
        ]
    cells.append(status)
    return list(zip(*cells, strict=True))


def _float_cells(a: np.ndarray) -> list[str]:
    """A float column's cells: the shortest text that reads back exactly in the
    column's own type (float32: '0.001', not the float64 0.0010000000474974513)."""
    if a.dtype == np.float32:
        return [str(x) for x in a]
    return list(map(repr, a.tolist()))


def unit(spec: SweepSpec, name: str) -> str:
    """Unit of a results column: a varied parameter's, a metric's, or '' (design,
    n_segments, ok)."""
    if name in spec.names:
        return spec.setup.params_type.info(name)["unit"]
    if name in ("design", "n_segments", "ok", "feasible", "tol_met"):
        return ""
    if name == "dt_used":
        return "s"
    if name == "err_est":
        return coordinate_unit(spec.setup.model(max(spec.setup.n_segments)))
    return metrics.unit(spec.setup.model(max(spec.setup.n_segments)), name)
