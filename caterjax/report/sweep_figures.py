"""The figure of a sweep: line plots for 1-D sweeps, heatmaps for 2-D slices.

One varied parameter (or none: then against n_segments): one panel per key metric
against it, one line per n_segments. Two or more: a heatmap of the ranking metric over
the first two varied parameters per n_segments (a grid is sliced through the best
design's values of the others; random and Latin-hypercube designs, which share no
values, are all drawn as points: a projection). The best design is marked with a star
and its values are written in the legend or title.
Designs that are not ok are left out (grey cells in a heatmap); ok designs that break
a constraint are drawn with a cross over them, since they cannot be the best, and a
1-D panel of a constrained metric has a dashed line at each bound. A panel with
nothing to draw says why.
"""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.ticker import MaxNLocator

from ..design import metrics
from ..design.table import no_best_reason
from .figures import plt, save

# A linear axis over positive values spanning more decades than this is one point and a
# wall; a log axis shows them
LOG_SPAN = 1e6
# Beyond this magnitude a linear axis cannot be drawn (its ticks overflow): a sweep may
# vary a parameter up to its allowed 1.7e308
LINEAR_LIMIT = 1e150
# Nor can a log axis reach the float range's ends (its decade ticks overflow): axes
# stop at these magnitudes, and a design beyond them is off the axes
DRAWABLE = (1e-300, 1e200)


def _scale(values, log: bool = False) -> str:
    """The axis scale for these values: "log" if asked for or if they are positive and
    span more than LOG_SPAN; "symlog" if some exceed LINEAR_LIMIT in magnitude; else
    "linear". Non-finite values are ignored."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if log or (v.size and v.min() > 0 and np.log(v.max() / LOG_SPAN) > np.log(v.min())):
        return "log"
    if v.size and np.abs(v).max() > LINEAR_LIMIT:
        return "symlog"
    return "linear"


def _has_segments_option(spec) -> bool:
    return "n_segments" in spec.setup.model_type.options


def _axis_label(spec, name: str) -> str:
    if name == "n_segments":
        return "number of segments n"
    unit = spec.setup.params_type.info(name)["unit"]
    return f"{name} ({unit})" if unit else f"{name} (-)"


# per-segment families drawn as their largest value, not summed over the segments
LARGEST = {"peak_angle"}  # a sum of peak angles is no angle any segment reached


def _family_label(name: str) -> str:
    return "largest over the segments" if name in LARGEST else "all segments summed"


def _value(spec, table: dict, name: str) -> np.ndarray:
    """A metric column (or a per-segment family summed: "slip" = sum of slip_<i>; the
    largest of them for a peak angle) with designs that are not ok (diverged or outside
    the envelope) as NaN."""
    if name not in table:
        family = [c for c in table if c.rpartition("_")[0] == name]
        cols = np.nan_to_num([table[c] for c in family if c.rpartition("_")[2].isdigit()])
        values = np.max(cols, axis=0) if name in LARGEST else np.sum(cols, axis=0)
    else:
        values = np.asarray(table[name], dtype=float)
    return np.where((table["ok"] == 1) & np.isfinite(values), values, np.nan)


def _panels(spec) -> list[tuple[str, str]]:
    """(column, axis label) of the panels of a 1-D figure, the ranking metric first."""
    model = spec.setup.model(max(spec.setup.n_segments))
    names = metrics.names(model)
    panels = []
    for name in dict.fromkeys([spec.metric, *model.sweep_overview()]):
        if name in names:
            panels.append((name, metrics.label(model, name)))
        elif f"{name}_1" in names:  # a per-segment family, summed (or the largest)
            info = model.metric_info()[f"{name}_1"]
            panels.append((name, f"{name}, {_family_label(name)} ({info.unit})"))
    return panels


def _infeasible(table) -> np.ndarray:
    """Ok designs that break a constraint (no constraints: none)."""
    feasible = table.get("feasible")
    if feasible is None:
        return np.zeros(len(table["ok"]), bool)
    return (table["ok"] == 1) & (np.asarray(feasible) == 0)


def _mark_infeasible(ax, x, y, bad) -> None:
    """Cross out the points (x, y) of designs that break a constraint."""
    if np.any(bad):
        ax.plot(
            x[bad],
            y[bad],
            "x",
            color="0.15",
            ms=6,
            mew=1.2,
            ls="none",
            label="breaks a constraint",
        )


def _mark_bounds(ax, spec, name: str) -> None:
    """A dashed line at each finite bound of the constraints on metric `name` (the
    panel's), labelled as the constraint (`t_90 <= 8`); none on a log axis at a bound
    it cannot show."""
    for c in spec.constraints:
        if c.metric != name:
            continue
        label = f"constraint {c.text()}"
        for bound in (c.lower, c.upper):
            if np.isfinite(bound) and (ax.get_yscale() != "log" or bound > 0):
                ax.axhline(bound, color="0.25", ls="--", lw=1, label=label)
                label = "_nolegend_"  # one legend entry for both sides


def _say_empty(ax, text: str) -> None:
    ax.text(
        0.5,
        0.5,
        textwrap.fill(text, 50),
        transform=ax.transAxes,
        ha="center",
        va="center",
        fontsize=9,
        color="0.3",
    )


def _best_text(spec, best, table) -> str:
    if best is None:
        return no_best_reason(spec, table)
    parts = [f"{n} = {best[n]:.4g}" for n in spec.names]
    if _has_segments_option(spec):
        parts.append(f"n = {best['n_segments']}")
    unit = metrics.unit(spec.setup.model(max(spec.setup.n_segments)), spec.metric)
    return f"best: {', '.join(parts)}: {spec.metric} = {best[spec.metric]:.4g} {unit}"


def _plot_lines(spec, table, best, path) -> None:
    panels = _panels(spec)
    x_name = spec.names[0] if spec.names else "n_segments"
    # one x axis for all panels: each had its own, fitted to its finite values, so a
    # t_90 panel without the designs that never lifted was shifted against the others
    # and the best design's dotted line stood elsewhere in each (until 2026-12-25)
    fig, axes = plt.subplots(
        len(panels), 1, figsize=(7.5, 2.5 * len(panels) + 0.8), sharex=True
    )
    axes = np.atleast_1d(axes)
    groups = [None] if not spec.names else spec.setup.n_segments
    bad = _infeasible(table)
    for ax, (name, ylabel) in zip(axes, panels, strict=True):
        y_all = _value(spec, table, name)
        if spec.axes:
            _set_axis(ax, "x", table[x_name], spec.axes[0].log)
        else:
            # (one n_segments value: integer ticks still, not 1.9, 1.925, ...)
            ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
        _set_axis(ax, "y", y_all)
        for n in groups:
            mask = np.ones(len(y_all), bool) if n is None else table["n_segments"] == n
            x, y = table[x_name][mask], y_all[mask]
            order = np.argsort(x, kind="stable")
            style = "o-" if spec.method == "grid" else "o"
            label = (
                f"n_segments = {n}"
                if n is not None and _has_segments_option(spec)
                else None
            )
            ax.plot(x[order], y[order], style, ms=3, lw=1.2, label=label)
        _mark_infeasible(ax, table[x_name], y_all, bad & np.isfinite(y_all))
        _mark_bounds(ax, spec, name)
        if not np.any(np.isfinite(y_all)):
            x = np.asarray(table[x_name], float)
            if np.any(np.isfinite(x)) and ax.get_xscale() == "linear":
                ends = _limits(x, "linear")
                ax.set_xlim(ends)
            _say_empty(ax, f"nothing to draw: no ok design has a finite {name}")
        if best is not None:
            ax.axvline(best[x_name], color="0.5", ls=":", lw=1)
            if name == spec.metric:
                ax.plot(
                    [best[x_name]],
                    [best[name]],
                    "*",
                    color="crimson",
                    ms=14,
                    label=_best_text(spec, best, table),
                )
        ax.set_ylabel(ylabel, fontsize=9)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="best")
    axes[-1].set_xlabel(_axis_label(spec, x_name))
    reason = "" if best is not None else f"\n{_best_text(spec, best, table)}"
    axes[0].set_title(_title(spec, table) + reason, fontsize=10 if reason else None)
    save(fig, path)


def _title(spec, table) -> str:
    failed = int(np.sum(table["ok"] == 0))
    # ok = 0: diverged or outside the model's envelope (the row's checks say which)
    note = f", {failed} not ok (left out)" if failed else ""
    return (
        f"{spec.setup.model_name} sweep ({spec.setup.activation}, {spec.method}):"
        f" {len(table['ok']):,} designs{note}"
    )


# The coordinate in which a heatmap's cell edges are midpoints, and back, per scale
_CELL_SPACE = {
    "linear": (lambda v: v, lambda u: u),
    "log": (np.log, np.exp),
    "symlog": (np.arcsinh, np.sinh),
}


def _limits(values, scale: str) -> tuple[float, float] | None:
    """Axis limits around the finite values (positive ones on a log axis) with 5 %
    margins in the scale's coordinate, within DRAWABLE: matplotlib's own
    margins overflow near 1.7e308 and it falls back to (1, 10). None without values."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v) & ((v > 0) if scale == "log" else True)]
    if not v.size:
        return None
    forward, back = _CELL_SPACE[scale]
    lo, hi = forward(v.min()), forward(v.max())
    pad = 0.05 * (hi - lo) if hi > lo else 0.1
    with np.errstate(over="ignore"):
        ends = back(np.array([lo - pad, hi + pad]))
    big = DRAWABLE[1]
    low = DRAWABLE[0] if scale == "log" else -big
    first, last = float(np.clip(ends[0], low, big)), float(np.clip(ends[1], low, big))
    # all values beyond what can be drawn: the whole drawable range, the values off it
    return (first, last) if first < last else (low, big)


def _set_axis(ax, which: str, values, log: bool = False, limits: bool = True) -> str:
    """Set axis `which` ("x" or "y") of ax to `_scale`'s scale for these values, before
    anything is drawn (a linear axis over extreme values fails as soon as a line is
    added to it), and on a scale other than linear to `_limits` unless `limits` is
    False. Returns the scale."""
    scale = _scale(values, log)
    getattr(ax, f"set_{which}scale")(scale)
    ends = _limits(values, scale) if limits and scale != "linear" else None
    if ends:
        getattr(ax, f"set_{which}lim")(ends)
    return scale


def _edges(values: np.ndarray, scale: str) -> np.ndarray:
    """Cell edges around sorted centres: midpoints in the coordinate of the axis'
    scale, within the DRAWABLE magnitudes; on a linear axis the outer cells of values
    of one sign stop at zero (a phase of 0.3 and 1.5 s drew an axis from -0.3 s)."""
    forward, back = _CELL_SPACE[scale]
    v = forward(np.asarray(values, float))
    if len(v) == 1:
        mid = v[0] + (np.array([-0.5, 0.5]) if scale == "linear" else np.array([-0.1, 0.1]))
    else:
        inner = v[1:] / 2 + v[:-1] / 2
        mid = np.concatenate([[2 * v[0] - inner[0]], inner, [2 * v[-1] - inner[-1]]])
    with np.errstate(over="ignore"):
        edges = back(mid)
    low = DRAWABLE[0] if scale == "log" else -DRAWABLE[1]
    edges = np.clip(edges, low, DRAWABLE[1])
    values = np.asarray(values, float)
    if scale == "linear" and np.all(values >= 0) and np.any(values > 0):
        edges[0] = max(edges[0], 0.0)
    if scale == "linear" and np.all(values <= 0) and np.any(values < 0):
        edges[-1] = min(edges[-1], 0.0)
    return edges


def _plot_map(spec, table, best, path) -> None:
    model = spec.setup.model(max(spec.setup.n_segments))
    x_axis, y_axis = spec.axes[0], spec.axes[1]
    groups = spec.setup.n_segments
    fig, axes = plt.subplots(
        1, len(groups), figsize=(5.6 * len(groups) + 0.6, 4.8), squeeze=False
    )
    z_all = _value(spec, table, spec.metric)
    finite = z_all[np.isfinite(z_all)]
    limits = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
    cmap = plt.get_cmap("viridis" if spec.maximize else "viridis_r").with_extremes(
        bad="0.85"
    )
    # a grid is sliced through the best design; scattered designs share no values
    sliced_axes = spec.axes[2:] if spec.method == "grid" else ()
    rest = {a.name: (best or {}).get(a.name, table[a.name][0]) for a in sliced_axes}
    projected = ", ".join(a.name for a in spec.axes[2:] if a not in sliced_axes)
    for ax, n in zip(axes[0], groups, strict=True):
        mask = table["n_segments"] == n
        for name, value in rest.items():
            mask &= table[name] == value
        x, y, z = table[x_axis.name][mask], table[y_axis.name][mask], z_all[mask]
        # a grid's cells set its limits; a scatter is autoscaled unless extreme
        scattered = spec.method != "grid"
        x_scale = _set_axis(ax, "x", x, x_axis.log, limits=scattered)
        y_scale = _set_axis(ax, "y", y, y_axis.log, limits=scattered)
        if spec.method == "grid":
            xs, ix = np.unique(x, return_inverse=True)
            ys, iy = np.unique(y, return_inverse=True)
            grid = np.full((len(ys), len(xs)), np.nan)
            grid[iy, ix] = z
            x_edges, y_edges = _edges(xs, x_scale), _edges(ys, y_scale)
            image = ax.pcolormesh(
                x_edges,
                y_edges,
                np.ma.masked_invalid(grid),
                cmap=cmap,
                vmin=limits[0],
                vmax=limits[1],
                shading="flat",
            )
            # the cells' extent, not the finite values' (none finite: no extent at all)
            ax.set_xlim(x_edges[0], x_edges[-1])
            ax.set_ylim(y_edges[0], y_edges[-1])
        else:
            # not ok designs (no finite value) in the colour map's grey, as in a grid
            image = ax.scatter(
                x,
                y,
                c=z,
                s=12,
                cmap=cmap,
                vmin=limits[0],
                vmax=limits[1],
                plotnonfinite=True,
            )
        _mark_infeasible(ax, x, y, _infeasible(table)[mask] & np.isfinite(z))
        if not np.any(np.isfinite(z)):
            _say_empty(ax, f"nothing to draw: no ok design has a finite {spec.metric}")
        starred = best is not None and best["n_segments"] == n
        if starred:
            ax.plot(
                [best[x_axis.name]],
                [best[y_axis.name]],
                "*",
                color="crimson",
                ms=16,
                mec="white",
            )
        ax.set_xlabel(_axis_label(spec, x_axis.name))
        ax.set_ylabel(_axis_label(spec, y_axis.name))
        parts = [f"n_segments = {n}"] if _has_segments_option(spec) else []
        parts += [f"{k} = {v:.4g}" for k, v in rest.items()]
        if projected:
            parts.append(f"all {projected}")
        # in the title, not a legend: a best design in a corner must not hide behind it
        title = ", ".join(parts) or spec.setup.model_name
        marks = "; ★ best" if starred else ""
        marks += "; × breaks a constraint" if np.any(_infeasible(table)[mask]) else ""
        # grey says nothing by itself: a design not ok, or one whose metric is not
        # finite (a t_roll of a design that never rolls over)
        marks += f"; grey: not ok or no {spec.metric}" if np.any(~np.isfinite(z)) else ""
        ax.set_title(textwrap.fill(title + marks, 60), fontsize=9)
        fig.colorbar(image, ax=ax, label=metrics.label(model, spec.metric))
    width = int(11 * fig.get_figwidth())  # characters of a 10 pt title line
    text = f"{_title(spec, table)}\n{textwrap.fill(_best_text(spec, best, table), width)}"
    fig.suptitle(text, fontsize=10)
    save(fig, path)


def plot_sweep(spec, table: dict, best: dict | None, path) -> None:
    """Draw the sweep figure to `path` (PNG, written atomically)."""
    # a log axis up to 1.7e308 places ticks beyond the float range: matplotlib's
    # overflow there is harmless and is not the user's to read
    with np.errstate(over="ignore"):
        if len(spec.axes) >= 2:
            _plot_map(spec, table, best, path)
        else:
            _plot_lines(spec, table, best, path)
