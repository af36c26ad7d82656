"""Decimation of long curves and dense scatters in the fit's figures
(caterjax/report/decimate.py, caterjax/report/fit_figures.py)."""

from __future__ import annotations

import types

import matplotlib.pyplot as plt
import numpy as np

import caterjax.report.fit_figures as fit_figures
from caterjax.report.decimate import DECIMATE_ABOVE, bar_runs, line_samples, point_samples

COLUMNS, ROWS = 960, 384  # an 8 x 3.2 inch figure at 120 dpi


def _columns(x, n, over=None):
    """Pixel column of each x over the range of `over` (default x itself), as the
    decimation lays them."""
    over = x if over is None else over
    return np.clip(np.floor((x - over.min()) / (over.max() - over.min()) * n), 0, n - 1)


def _noisy_line(n, seed=0):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 6, n))
    return t, np.where(t < 3, 0.1 * t**2, 0.9 - 0.05 * (t - 3)) + rng.normal(0, 2e-3, n)


def test_a_decimated_line_keeps_each_columns_first_last_min_and_max():
    t, y = _noisy_line(200_000)
    keep = line_samples(t, y, COLUMNS)
    assert keep.size <= 4 * COLUMNS and np.all(np.diff(keep) > 0)
    col, kept_col = _columns(t, COLUMNS), _columns(t[keep], COLUMNS)
    for c in np.unique(col)[::7]:
        every, kept = np.flatnonzero(col == c), keep[kept_col == c]
        assert y[kept].min() == y[every].min() and y[kept].max() == y[every].max()
        # where the line enters and leaves the column
        assert kept[0] == every[0] and kept[-1] == every[-1]
    assert keep[0] == 0 and keep[-1] == t.size - 1


def test_a_line_that_comes_back_into_a_column_keeps_each_visit():
    """x not increasing (there and back): each run of samples in a column keeps its
    ends, so the segments between the visits are drawn."""
    x = np.r_[np.linspace(0, 1, 5000), np.linspace(1, 0, 5000)]
    y = np.r_[np.zeros(5000), np.ones(5000)]
    keep = set(line_samples(x, y, 10).tolist())
    col = _columns(x, 10)
    change = np.flatnonzero(np.diff(col)) + 1
    runs = np.split(np.arange(x.size), change)
    assert len(runs) == 19  # 10 columns out, 9 back (the last column is one run)
    for run in runs:
        assert {run[0], run[-1]} <= keep


def test_a_gap_in_a_line_stays_a_gap():
    t, y = _noisy_line(50_000)
    y[20_000] = np.nan
    keep = line_samples(t, y, COLUMNS)
    assert 20_000 in keep and np.isnan(y[keep]).sum() == 1


def _rows(v, lo, hi, n):
    return np.clip(np.floor((v - lo) / (hi - lo) * n), 0, n - 1)


def test_decimated_points_cover_every_pixel_the_full_scatter_covers():
    t, y = _noisy_line(200_000)
    keep = point_samples(t, y, COLUMNS, ROWS)
    assert keep.size < t.size / 5
    col, row = _columns(t, COLUMNS), _rows(y, y.min(), y.max(), ROWS)
    assert set(zip(col[keep], row[keep], strict=True)) == set(zip(col, row, strict=True))
    # each column's lowest and highest point: the axes' limits stay
    for c in np.unique(col)[::11]:
        every, kept = y[col == c], y[keep][col[keep] == c]
        assert kept.min() == every.min() and kept.max() == every.max()


def test_bar_runs_cover_the_pixels_of_all_bars():
    """Per pixel column the union of the bars, one bar per covered run of rows, from
    the lowest to the highest end of the bars in it: a bar standing apart stays
    apart."""
    t, y = _noisy_line(100_000)
    lo, hi = y - 3e-3, y + 3e-3
    lo[5000], hi[5000] = 2.0, 2.1  # far above the others in its column
    at, low, high = bar_runs(t, lo, hi, COLUMNS, ROWS)
    assert at.size < 2 * COLUMNS
    bottom, top = lo.min(), hi.max()

    def covered(x, a, b):
        cells = set()
        for c, r0, r1 in zip(
            _columns(x, COLUMNS, over=t),
            _rows(a, bottom, top, ROWS),
            _rows(b, bottom, top, ROWS),
            strict=True,
        ):
            cells.update((c, r) for r in range(int(r0), int(r1) + 1))
        return cells

    assert covered(at, low, high) == covered(t, lo, hi)
    apart = _columns(at, COLUMNS, over=t) == _columns(t, COLUMNS)[5000]
    assert apart.sum() == 2 and high[apart].max() == 2.1 and 2.0 in low[apart]
    assert low.min() == bottom and high.max() == top


def _residual_figure(monkeypatch, path, n, decimate):
    """plot_residuals of two traces of n normalised residuals to `path`; returns (the
    PNG's pixels (H, W, 4), the number of points each trace drew)."""
    rng = np.random.default_rng(1)
    times = np.linspace(0, 6, n)
    rows = [
        {"label": "trace", "column": c, "normalized": rng.normal(0, 1, n), "times": times}
        for c in ("x1", "x2")
    ]
    rows[0]["normalized"][[100, 200]] = [7.5, -6.0]  # outliers stay visible
    drawn, save = [], fit_figures.save
    with monkeypatch.context() as patch:
        if not decimate:
            patch.setattr(fit_figures, "DECIMATE_ABOVE", 10**9)

        def look(fig, path, rect=None):
            lines = fig.axes[0].lines
            drawn.extend(len(ln.get_xdata()) for ln in lines if ln.get_marker() == ".")
            save(fig, path, rect)

        patch.setattr(fit_figures, "save", look)
        fit_figures.plot_residuals(types.SimpleNamespace(residuals=rows), path)
    return plt.imread(path), drawn


def test_decimated_residuals_look_as_all_of_them(tmp_path, monkeypatch):
    """100,000 residuals per trace: the figure of the decimated points differs from the
    one of all of them only at the edges of the dense band (antialiasing), and draws
    fewer (one per pixel they cover: at most some 190,000 however many there are)."""
    n = 100_000
    full, all_drawn = _residual_figure(monkeypatch, tmp_path / "a.png", n, False)
    fewer, few_drawn = _residual_figure(monkeypatch, tmp_path / "b.png", n, True)
    assert all_drawn == [n, n]
    assert all(k < 0.7 * n for k in few_drawn), few_drawn
    assert full.shape == fewer.shape
    differs = np.abs(full - fewer).max(axis=2) > 0.25
    assert differs.mean() < 0.005


def test_short_traces_are_drawn_whole(tmp_path, monkeypatch):
    _, drawn = _residual_figure(monkeypatch, tmp_path / "a.png", DECIMATE_ABOVE, True)
    assert drawn == [DECIMATE_ABOVE, DECIMATE_ABOVE]
