"""Figures of a fit: data against the fitted model, residuals, correlation matrix,
the posterior's corner plot and a prediction's band (`caterjax predict`)."""

from __future__ import annotations

import math
import textwrap

import jax
import numpy as np

from ..inference.measurements import EventTime, PointValue, TraceMeasurement, column
from ..io.traces import trace_unit
from .decimate import DECIMATE_ABOVE, bar_runs, line_samples, pixel_grid, point_samples
from .figures import SAVE_DPI, plt, save
from .fit_report import shorten

# how a column's unit is shown: angles in degrees (label unit, factor from SI)
_SHOWN = {
    "rad": ("deg", 180 / math.pi),
    "rad/s": ("deg/s", 180 / math.pi),
    "degC": ("°C", 1.0),
}


def _axis(name: str):
    """(label, factor) for a trajectory column of any model (its unit from the trace
    schema, `trace_unit`); angles are shown in degrees."""
    if name == "phi":
        return "angle φ (deg)", 180 / math.pi
    if name == "omega":
        return "angular rate ω (deg/s)", 180 / math.pi
    unit = trace_unit(name) or "1"
    shown, factor = _SHOWN.get(unit, (unit, 1.0))
    return f"{name} ({shown})", factor


def _line(fig, x, y):
    """(x, y) of a curve to draw: all samples up to DECIMATE_ABOVE, else those that
    draw it the same at the figure's pixels (`decimate.line_samples`)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size <= DECIMATE_ABOVE:
        return x, y
    keep = line_samples(x, y, pixel_grid(fig, SAVE_DPI)[0])
    return x[keep], y[keep]


def _points(fig, x, y, y_range=None):
    """Indices of the points of a scatter to draw: all up to DECIMATE_ABOVE, else one
    per pixel cell (`decimate.point_samples`; y_range: of all the axes show)."""
    if len(x) <= DECIMATE_ABOVE:
        return np.arange(len(x))
    return point_samples(x, y, *pixel_grid(fig, SAVE_DPI), y_range)


DATA_STYLE = dict(color="C1", ms=3, lw=0.6, label="data ± 1σ")


def _data(fig, ax, t, y, sigma) -> None:
    """A trace's data ± 1σ as error bars; above DECIMATE_ABOVE samples its markers one
    per pixel cell and its bars their union per pixel column (`decimate.bar_runs`),
    the legend's entry as before."""
    if len(t) <= DECIMATE_ABOVE:
        ax.errorbar(t, y, yerr=sigma, fmt=".", **DATA_STYLE)
        return
    at, lo, hi = bar_runs(t, y - sigma, y + sigma, *pixel_grid(fig, SAVE_DPI))
    style = {k: v for k, v in DATA_STYLE.items() if k != "label"}
    ax.errorbar(at, (lo + hi) / 2, yerr=(hi - lo) / 2, fmt="none", **style)
    # the markers' cells over the bars' range, which holds them
    drawn = _points(fig, t, y, (lo.min(), hi.max()) if lo.size else None)
    ax.plot(t[drawn], y[drawn], ".", color=style["color"], ms=style["ms"])
    ax.errorbar([], [], yerr=[], fmt=".", **DATA_STYLE)  # the legend's entry


def plot_fit(problem, result, path, posterior=None) -> None:
    """One panel per (experiment, column) measured: model curve, data and targets; with
    a `posterior` (inference.posterior.Posterior) also the model's 95 % band over it."""
    by_name = {e.name: e for e in problem.experiments}
    panels = []
    for m in problem.measurements:
        key = (m.experiment, m.column)
        if key not in panels:
            panels.append(key)
    bands = {}
    if posterior is not None:
        from ..inference.posterior import predictive_columns

        bands = predictive_columns(problem, posterior.thinned(), panels)
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 3.2 * len(panels)), squeeze=False)
    for ax, (exp_name, col) in zip(axes[:, 0], panels, strict=True):
        exp = by_name[exp_name]
        traj = jax.tree.map(np.asarray, result.trajectories[exp_name])
        label, factor = _axis(col)
        y, _ = column(exp.model, traj, col)
        if (exp_name, col) in bands:
            t, lo, hi = bands[(exp_name, col)]
            ax.fill_between(
                t,
                factor * lo,
                factor * hi,
                color="C0",
                alpha=0.25,
                lw=0,
                label="95% posterior band of the model",
            )
        ax.plot(*_line(fig, traj.t, factor * np.asarray(y)), "C0", label="fitted model")
        # the residual table's rows follow the measurements: an event's model time and
        # whether it was reached come from there, not from a crossing computed again
        for m, row in zip(problem.measurements, result.residuals, strict=True):
            if (m.experiment, m.column) != (exp_name, col):
                continue
            if isinstance(m, TraceMeasurement):
                # data at model time (data time - fitted offset), as the fit saw it
                shift = result.params[m.offset] if m.offset else 0.0
                _data(fig, ax, m.times - shift, factor * m.values, factor * m.sigma)
            elif isinstance(m, PointValue):
                ax.errorbar(
                    [m.time],
                    [factor * m.value],
                    yerr=[factor * m.sigma],
                    fmt="s",
                    color="C3",
                    ms=6,
                    capsize=3,
                    label=f"target {shorten(m.label, 40)}",
                )
            elif isinstance(m, EventTime):
                ax.axhline(factor * m.level, color="k", ls="--", lw=0.8)
                ax.axvspan(m.value - m.sigma, m.value + m.sigma, color="C3", alpha=0.2)
                ax.axvline(
                    m.value,
                    color="C3",
                    lw=1,
                    label=f"target time {m.value:g} ± {m.sigma:g} s",
                )
                t_model = float(row["model"][0])
                if row["reached"]:
                    ax.plot(
                        [t_model],
                        [factor * m.level],
                        "o",
                        color="C0",
                        label=f"model crossing {t_model:.3f} s",
                    )
        ax.set_title(f"experiment {exp_name} ({exp.model.name}, {exp.model.activation})")
        ax.set_xlabel("time t (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        # beside the panel: inside it, "best" still covered residuals of a trace fit
        # (fit/synthetic_crawl_instant.toml's 242 fill the panel; until 2026-12-25)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    save(fig, path)


def plot_residuals(result, path) -> None:
    """Normalised residuals (model - data)/sigma: traces against time, others as bars."""
    traces = [r for r in result.residuals if len(r["normalized"]) > 1]
    scalars = [r for r in result.residuals if len(r["normalized"]) == 1]
    rows = int(bool(traces)) + int(bool(scalars))
    fig, axes = plt.subplots(rows, 1, figsize=(8, 3.2 * rows), squeeze=False)
    axes = list(axes[:, 0])
    if traces:
        ax = axes.pop(0)
        # one vertical scale for all the traces' points, as the axes has
        finite = np.concatenate([r["normalized"] for r in traces]).astype(float)
        finite = finite[np.isfinite(finite)]
        shown = (finite.min(), finite.max()) if finite.size else None
        for r in traces:
            z = np.asarray(r["normalized"], dtype=float)
            times = np.linspace(0, 1, len(z)) if "times" not in r else r["times"]
            times = np.asarray(times, dtype=float)
            drawn = _points(fig, times, z, shown)
            ax.plot(
                times[drawn],
                z[drawn],
                ".",
                ms=3,
                label=shorten(f"{r['column']}: {r['label']}", 50),
            )
        ax.set_xlabel("time t (s)")
        ax.set_ylabel("(model − data)/σ")
        ax.set_title("Trace residuals")
    if scalars:
        ax = axes.pop(0)
        z = [r["normalized"][0] for r in scalars]
        ax.barh(range(len(z)), z, color="C0")
        ax.plot(z, range(len(z)), "o", color="C0", ms=4)  # visible even when z ~ 0
        labels = [shorten(r["label"], 45) for r in scalars]
        ax.set_yticks(range(len(z)), labels, fontsize=7)
        ax.set_xlabel("(model − data)/σ")
        ax.set_title("Event and point residuals")
    for ax in fig.axes:
        horizontal = ax.get_title().startswith("Event")
        line = ax.axvline if horizontal else ax.axhline
        span = ax.axvspan if horizontal else ax.axhspan
        line(0, color="k", lw=0.8)
        span(-1, 1, color="g", alpha=0.12, label="±1σ")
        span(-2, 2, color="g", alpha=0.06, label="±2σ")
        ax.grid(alpha=0.3)
        # beside the panel: inside it, "best" still covered residuals of a trace fit
        # (fit/synthetic_crawl_instant.toml's 242 fill the panel; until 2026-12-25)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    save(fig, path)


def _luminance(rgb) -> float:
    """Relative luminance (WCAG 2) of an sRGB colour, components in [0, 1]."""
    linear = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in rgb]
    return 0.2126 * linear[0] + 0.7152 * linear[1] + 0.0722 * linear[2]


def _ink(rgb) -> str:
    """Black or white, whichever contrasts more with a cell of colour `rgb`."""
    level = _luminance(rgb[:3])
    return "white" if 1.05 / (level + 0.05) > (level + 0.05) / 0.05 else "black"


def plot_correlation(result, path) -> None:
    """Correlation matrix of the fitted parameters (grey: not identifiable)."""
    names = list(result.names)
    corr = np.asarray(result.identifiability.correlation, dtype=float)
    size = 2.5 + 0.7 * len(names)
    fig, ax = plt.subplots(figsize=(size + 1, size))
    cmap = plt.get_cmap("RdBu_r").with_extremes(bad="lightgrey")
    image = ax.imshow(np.ma.masked_invalid(corr), cmap=cmap, vmin=-1, vmax=1)
    for i in range(len(names)):
        for j in range(len(names)):
            text = "n/a" if not np.isfinite(corr[i, j]) else f"{corr[i, j]:+.2f}"
            # black on the strong correlations' dark red and blue was hard to read
            # (until 2026-12-25: "+1.00" on every diagonal cell)
            ink = _ink(cmap(image.norm(corr[i, j])))  # NaN: the grey of "bad"
            ax.text(j, i, text, ha="center", va="center", fontsize=9, color=ink)
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right")
    ax.set_yticks(range(len(names)), names)
    ax.set_title("Parameter correlations (Gauss–Newton)")
    fig.colorbar(image, ax=ax, label="correlation")
    save(fig, path)


def _unit(problem, name) -> str:
    unit = problem.unit(name)
    return f" ({unit})" if unit else ""


def plot_corner(problem, result, post, path, truth=None) -> None:
    """Corner plot of the posterior draws: histograms on the diagonal, draws below,
    the fit's optimum (and the truth, when known) marked."""
    names = list(post.names)
    n = len(names)
    draws = post.thinned(4000)
    labels = [f"{name}{_unit(problem, name)}" for name in names]
    size = 2.0 + 2.3 * n
    fig, axes = plt.subplots(n, n, figsize=(size, size), squeeze=False)
    for i in range(n):
        for j in range(n):
            ax = axes[i, j]
            if j > i:
                ax.set_visible(False)
                continue
            if i == j:
                ax.hist(draws[:, i], bins=40, color="C0", alpha=0.7, density=True)
                q = post.summary[names[i]]
                for x in (q["q2.5"], q["q97.5"]):
                    ax.axvline(x, color="C0", ls=":", lw=1)
                ax.axvline(result.params[names[i]], color="C3", lw=1.2, label="fit optimum")
                if truth and names[i] in truth:
                    ax.axvline(truth[names[i]], color="k", ls="--", lw=1.2, label="truth")
                ax.set_yticks([])
                if i == 0:
                    ax.legend(fontsize=7, loc="best")
            else:
                ax.plot(draws[:, j], draws[:, i], ".", ms=1.5, color="C0", alpha=0.3)
                ax.plot(
                    result.params[names[j]], result.params[names[i]], "+", color="C3", ms=12
                )
                if truth and names[i] in truth and names[j] in truth:
                    ax.plot(truth[names[j]], truth[names[i]], "x", color="k", ms=9)
            if i == n - 1:
                ax.set_xlabel(labels[j])
            else:
                ax.set_xticklabels([])
            if j == 0 and i > 0:
                ax.set_ylabel(labels[i])
            ax.tick_params(labelsize=7)
            # at most 4 ticks: 5-digit labels of neighbouring ticks would overlap
            ax.xaxis.set_major_locator(plt.MaxNLocator(4))
            if j < i:
                ax.yaxis.set_major_locator(plt.MaxNLocator(4))
    s = post.settings
    # the key names what is drawn: "black: truth" was on every figure, with a truth
    # or not (until 2026-12-25), and the dotted interval was not named
    key = ["red: fit optimum", "dotted: 95 % interval"]
    if truth and any(name in truth for name in names):
        key.insert(1, "black: truth")
    chains = f"{s.chains} chain{'s' if s.chains != 1 else ''}"  # "1 chains" until 12-25
    fig.suptitle(
        f"Posterior: {chains} x {s.samples} draws, {post.divergences} divergent\n"
        + ", ".join(key),
        fontsize=9,
    )
    save(fig, path)


def plot_prediction(t, panels, title, path) -> None:
    """A prediction's figure: per panel (column, lo, median, hi), the median and the
    shaded band between lo and hi (arrays over the times t, s, in the column's SI
    unit), one panel under the other; `title` above them. Axes labelled as fit.png's
    (`_axis`: units in round brackets, angles in degrees)."""
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.6 * len(panels)), squeeze=False)
    for ax, (col, lo, mid, hi) in zip(axes[:, 0], panels, strict=True):
        label, factor = _axis(col)
        ax.fill_between(
            t, factor * lo, factor * hi, color="C0", alpha=0.3, lw=0, label="95 % band"
        )
        ax.plot(t, factor * mid, "C0", label="median")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    # wrapped: a few --set values ran the one line past both edges of the figure
    # (until 2026-12-25); 80 characters of the title's 12 pt fit its 8 in
    axes[0, 0].set_title(textwrap.fill(title, 80))
    # beside the panel, as fit.png's: inside, "best" weighs the median's vertices but
    # not the band, and could cover it
    axes[0, 0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    axes[-1, 0].set_xlabel("time t (s)")
    save(fig, path)
