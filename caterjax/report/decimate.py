"""Fewer samples that draw the same picture: a figure's long curves and dense scatters.

A line of 1e6 samples on a plot 960 pixels wide crosses each pixel column ~1000 times;
drawing it costs seconds and shows no more than the samples where it enters and
leaves each column and its lowest and highest there (M4 decimation: Jugel et al.,
"M4: a visualization-oriented time series data aggregation", VLDB 2014). A dense
scatter likewise shows no more than one point per pixel cell it covers. The pixel
cells here are the figure's own pixels laid over the data's range: an axes is never
wider or taller than its figure and its view never narrower than its data, so a cell
is at most one pixel of the saved image.

`line_samples` and `point_samples` return sorted indices into the arrays given,
`bar_runs` the bars to draw in place of the given ones; a figure decimates only above
`DECIMATE_ABOVE` samples (report/fit_figures.py).
"""

from __future__ import annotations

import numpy as np

# a curve or scatter of more samples than this is decimated (some 20 per pixel column
# of an 8-inch figure at 120 dpi: already a solid band of markers and error bars)
DECIMATE_ABOVE = 20_000


def pixel_grid(fig, dpi: float) -> tuple[int, int]:
    """(columns, rows): the figure's size in pixels at `dpi`, the cells a decimation
    uses."""
    width, height = fig.get_size_inches() * dpi
    return max(1, int(np.ceil(width))), max(1, int(np.ceil(height)))


def _cells(values, n: int, over=None) -> np.ndarray:
    """Cell index 0 .. n-1 of each of the finite `values` over the range `over` (lo,
    hi), by default their own (all 0 where that range is a single value)."""
    lo, hi = over if over is not None else (values.min(), values.max())
    span = hi - lo
    if not (span > 0 and np.isfinite(span)):
        return np.zeros(values.shape, dtype=np.int64)
    # truncation is floor here (values >= lo); the few below lo (outside `over`) clip
    cells = ((values - lo) / span * n).astype(np.int64)
    return np.clip(cells, 0, n - 1, out=cells)


def _group_ends(keys, values) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the smallest and the largest value within each key's group (the
    first of equal ones). Keys in order (a trace's times: its columns) take one pass;
    others are sorted (lexsort: ~10x slower for 1e6)."""
    if keys.size and np.all(keys[1:] >= keys[:-1]):
        start = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
        group = np.repeat(np.arange(start.size), np.diff(np.r_[start, keys.size]))
        ends = []
        for extreme in (np.minimum, np.maximum):
            hit = np.flatnonzero(values == extreme.reduceat(values, start)[group])
            ends.append(hit[np.r_[True, group[hit][1:] != group[hit][:-1]]])
        return ends[0], ends[1]
    order = np.lexsort((values, keys))
    sorted_keys = keys[order]
    first = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    last = np.r_[first[1:], len(order)] - 1
    return order[first], order[last]


def _first_in_cell(cells, n: int) -> np.ndarray:
    """Index of the first sample in each of the n cells that any falls in (cells (N,)
    of 0 .. n-1), in cell order; one pass (np.unique sorts)."""
    first = np.full(n, cells.size, dtype=np.int64)
    np.minimum.at(first, cells, np.arange(cells.size))
    return first[first < cells.size]


def line_samples(x, y, columns: int) -> np.ndarray:
    """Indices of the samples of a line through (x, y) (N,) that draw it as all N do
    on a plot `columns` pixels wide: in each pixel column of x the first and the last
    sample (in order along the line) and the lowest and the highest y; and every
    sample where x or y is not finite (a gap in the line, drawn as one)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    finite = np.isfinite(x) & np.isfinite(y)
    at = np.flatnonzero(finite)
    if at.size == 0:
        return np.flatnonzero(~finite)
    col = _cells(x[at], columns)
    low, high = _group_ends(col, y[at])
    # along the line a column's samples are one run between changes of column, and a
    # line leaving a column and coming back (x not increasing) has several runs
    change = np.flatnonzero(np.r_[True, col[1:] != col[:-1]])
    enter, leave = change, np.r_[change[1:], at.size] - 1
    kept = at[np.concatenate([low, high, enter, leave])]
    return np.union1d(kept, np.flatnonzero(~finite))


def point_samples(x, y, columns: int, rows: int, y_range=None) -> np.ndarray:
    """Indices of the points (x, y) (N,) to draw for a scatter of all N on a plot of
    `columns` x `rows` pixels: one point (the first) per pixel cell that any covers,
    and in each pixel column the lowest and the highest, and the points of the
    smallest and the largest x, so the data's range (the axes' limits) stays the same.
    The rows are laid over y_range (lo, hi), which must hold every finite y: the range
    of all the axes show (default y's own). Points where x or y is not finite are not
    drawn by matplotlib either and are left out."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    at = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    if at.size == 0:
        return at
    x, y = (x, y) if at.size == x.size else (x[at], y[at])
    col, row = _cells(x, columns), _cells(y, rows, y_range)
    first = _first_in_cell(col * rows + row, columns * rows)
    ends = [int(np.argmin(x)), int(np.argmax(x))]
    kept = np.concatenate([first, ends, *_group_ends(col, y)])
    return at[np.unique(kept)]


def bar_runs(x, lo, hi, columns: int, rows: int):
    """Vertical error bars from lo to hi at x (N,), as the few bars that cover the same
    pixels on a plot of `columns` x `rows` pixels: in each pixel column of x, the
    bars' union, one bar per run of pixel rows it covers (usually one), from the lowest
    lo to the highest hi of the bars in that run, at their mean x. Returns (x, lo, hi)
    of the runs, (K,) each. A dense trace's bars cover their column solidly, as each
    run does; matplotlib builds a path object per bar (1e5 bars took 4.5 s,
    2026-12-25)."""
    x, lo, hi = (np.asarray(v, dtype=float) for v in (x, lo, hi))
    at = np.flatnonzero(np.isfinite(x) & np.isfinite(lo) & np.isfinite(hi))
    if at.size == 0:
        return np.empty(0), np.empty(0), np.empty(0)
    x, lo, hi = x[at], np.minimum(lo[at], hi[at]), np.maximum(lo[at], hi[at])
    col = _cells(x, columns)
    ends = np.split(_cells(np.r_[lo, hi], rows), 2)
    # rows each column's bars cover: +1 where a bar starts, -1 after it ends
    cover = np.zeros((columns, rows + 1), dtype=np.int64)
    np.add.at(cover, (col, ends[0]), 1)
    np.add.at(cover, (col, ends[1] + 1), -1)
    covered = np.cumsum(cover, axis=1)[:, :rows] > 0
    starts = covered & ~np.pad(covered, ((0, 0), (1, 0)))[:, :rows]
    run = np.cumsum(starts.ravel()).reshape(covered.shape) - 1  # run of each cell
    which = run[col, ends[0]]  # each bar's run: the one it starts in
    n = int(starts.sum())
    low, high = np.full(n, np.inf), np.full(n, -np.inf)
    np.minimum.at(low, which, lo)
    np.maximum.at(high, which, hi)
    mean = np.bincount(which, weights=x, minlength=n) / np.bincount(which, minlength=n)
    return mean, low, high
