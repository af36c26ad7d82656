"""Drawing: a model's figure from its panels, and saving figures atomically.

Models describe their figure as data (`Model.panels`: titles, labelled curves,
reference lines, markers); this module draws any of them the same way, so the paper's
Figure 9 (crawl) and Figure 10 (lift) layouts come out of one function.
"""

from __future__ import annotations

import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..io.files import atomic_path  # noqa: E402

SAVE_DPI = 120  # pixels per inch of every PNG written


def save(fig, path, rect=None) -> None:
    """Lay out (within rect, figure fractions, if given), write as PNG at SAVE_DPI
    (atomically: temporary file, then rename) and close."""
    fig.tight_layout(rect=rect)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=SAVE_DPI, format="png")
    plt.close(fig)


SPAN_ALPHA = 0.12
FIGURE_WIDTH = 8.0  # inches of a run's figure, plus its panels' legends beside them
PANEL_HEIGHT = 2.4  # inches per panel of a run's figure
LANE_HEIGHT = 0.16  # inches per lane of a signal panel, where that is more
LEGEND_ROWS = 8  # entries per column of a panel's legend
PHASE_COLUMNS = 3  # columns of the programme phases' legend under the panels
# characters of a phase name per line in that legend: a column is a third of the 8 in
# figure, 192 pt, less the colour patch and padding, at about 3.9 pt a character at
# fontsize 7 (longer names ran off both sides of the figure until 2026-12-25)
PHASE_LABEL_WIDTH = 38


# after the 10 colours, the next 10 labels hatched, and so on: the 11th phase of a
# programme was shaded as the 1st, its name the 1st's colour too (until 2026-12-25)
SPAN_HATCHES = ("", "//", "\\\\", "xx", "..", "++")


def span_styles(spans) -> dict:
    """Label -> matplotlib patch style (facecolor, edgecolor, hatch) of shaded spans,
    in order of first appearance: distinct for the first 60 labels."""
    styles = {}
    for _, _, label in spans:
        if label not in styles:
            k = len(styles)
            colour = f"C{k % 10}"
            hatch = SPAN_HATCHES[(k // 10) % len(SPAN_HATCHES)]
            styles[label] = dict(facecolor=colour, edgecolor=colour, hatch=hatch or None)
    return styles


def _draw(ax, t, panel) -> None:
    styles = span_styles(panel.spans)
    for t0, t1, label in panel.spans:
        ax.axvspan(t0, t1, alpha=SPAN_ALPHA, lw=0, **styles[label])
    if panel.lanes:
        # one lane per channel, 0 at the lane's line and 1 at 0.8 above it
        for lane, line in enumerate(panel.lines):
            ax.plot(t, 0.8 * np.asarray(line.values) + lane, color=f"C{lane}")
        ax.set_yticks(
            np.arange(len(panel.lines)) + 0.4, [ln.label for ln in panel.lines], fontsize=8
        )
        ax.set_ylim(-0.2, len(panel.lines))
        ax.grid(alpha=0.3, axis="x")
    else:
        for line in panel.lines:
            ax.plot(t, np.asarray(line.values), line.style, label=line.label)
        for value, label in panel.hlines:
            ax.axhline(value, color="k", ls="--", lw=1, label=label)
        for x, y, label in panel.points:
            ax.axvline(x, color="r", ls=":", lw=1)
            ax.plot([x], [y], "ro", label=label)
        if panel.yticks is not None:
            ax.set_yticks(panel.yticks)
        ax.grid(alpha=0.3)
        entries = len(ax.get_legend_handles_labels()[0])
        # beside the panel, in columns of at most LEGEND_ROWS (a 40-segment body has
        # 40 curves a panel): inside it, "best" covered crawl.png's velocity and
        # acceleration peaks, and a corner without a marker still crossed curves
        # (until 2026-12-25)
        ax.legend(
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            fontsize=8,
            ncol=max(1, -(-entries // LEGEND_ROWS)),
        )
    ax.set_ylabel(panel.ylabel)
    ax.set_title(panel.title)


def phase_label(name: str) -> str:
    """A phase's name for the legend under the panels: wrapped into lines of at most
    PHASE_LABEL_WIDTH characters (a word longer than that is broken)."""
    return "\n".join(textwrap.wrap(name, PHASE_LABEL_WIDTH)) or name


def plot_run(model, params, traj, path, not_ok=()) -> None:
    """The model's figure of one run (its `panels`, sharing the time axis) to `path`;
    `not_ok`: the reasons the run is not trustworthy (summary.json's), written in red
    above the panels."""
    panels = model.panels(params, traj)
    warning = textwrap.fill("run not ok: " + "; ".join(not_ok), width=110) if not_ok else ""
    t = np.asarray(traj.t)
    spans, note = next(((p.spans, p.spans_note) for p in panels if p.spans), ((), ""))
    styles = span_styles(spans)
    labels = [phase_label(name) for name in styles]
    # the phases' legend: rows of entries, each as tall as the tallest (wrapped) name
    lines = max((label.count("\n") + 1 for label in labels), default=1)
    rows = -(-len(styles) // PHASE_COLUMNS) * (1 + 0.6 * (lines - 1))
    # a panel of lanes gets LANE_HEIGHT per lane (a 40-segment body has 119 lanes)
    heights = [
        max(PANEL_HEIGHT, LANE_HEIGHT * len(p.lines)) if p.lanes else PANEL_HEIGHT
        for p in panels
    ]
    legend = (0.25 + 0.2 * rows) if spans else 0.0
    top = 0.2 * (warning.count("\n") + 1) + 0.1 if warning else 0.0
    fig, axes = plt.subplots(
        len(panels),
        1,
        figsize=(FIGURE_WIDTH, sum(heights) + 0.6 + legend + top),
        sharex=True,
        squeeze=False,
        height_ratios=heights,
    )
    for ax, panel in zip(axes[:, 0], panels, strict=True):
        _draw(ax, t, panel)
    # the legends stand beside the panels: the figure is wider by the widest, so that
    # the panels keep the width they had with the legends inside
    renderer = fig.canvas.get_renderer()
    legends = [ax.get_legend() for ax in axes[:, 0] if ax.get_legend() is not None]
    beside = max((lg.get_window_extent(renderer).width for lg in legends), default=0.0)
    fig.set_figwidth(FIGURE_WIDTH + beside / fig.dpi)
    axes[-1, 0].set_xlabel("time t (s)")
    axes[-1, 0].set_xlim(t[0], t[-1])  # a shaded phase may end after the run
    if warning:
        fig.suptitle(warning, color="#b00000", fontsize=9)
    if not spans:
        save(fig, path)
        return
    from matplotlib.patches import Patch

    handles = [
        Patch(alpha=3 * SPAN_ALPHA, label=label, **style)
        for style, label in zip(styles.values(), labels, strict=True)
    ]
    bottom = legend / fig.get_figheight()
    fig.legend(
        handles=handles,
        loc="lower center",
        ncol=PHASE_COLUMNS,
        fontsize=7,
        title="shaded: programme phases" + (f" ({note})" if note else ""),
        title_fontsize=8,
        frameon=False,
    )
    save(fig, path, rect=(0, bottom, 1, 1))
