"""The figures of `simulate --plot` (caterjax/report/figures.py)."""

from __future__ import annotations

import itertools

import numpy as np

import caterjax as cj
import caterjax.report.figures as figures
from caterjax.io.programme import load_programme
from caterjax.models import registry

# 2 segments: the rear one lifted over in 0.3 s, then both magnets on
SLAM = """n_segments = 2
[[block]]
  [[block.phase]]
  duration = 0.3
  magnets = [1]
  lifts = [1]
  [[block.phase]]
  duration = 1.0
  magnets = [1, 2]
"""


def test_a_legend_does_not_cover_the_t90_marker(tmp_path, monkeypatch):
    """Segment 2 passes -90 deg at 0.21 s. matplotlib's "best" legend counts a marker
    as one point against a curve's 1,301 samples, and put the angle panel's legend
    over the t_90 marker (until 2026-12-24); it now goes to a corner without one."""
    (tmp_path / "slam.toml").write_text(SLAM)
    options = {"programme": load_programme(tmp_path / "slam.toml")}
    model, params = registry.build("planar", options=options, values={"k_L_hot": 600.0})
    traj = cj.simulate(model, params, 1.3, 1e-3)
    assert bool(traj.ok)
    covered, save = [], figures.save

    def check(fig, path, rect=None):
        fig.tight_layout(rect=rect)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        for ax in fig.axes:
            legend = ax.get_legend()
            marks = [ln for ln in ax.lines if ln.get_marker() == "o"]
            for mark in marks:
                xy = ax.transData.transform(mark.get_xydata()[0])
                covered.append(legend.get_window_extent(renderer).contains(*xy))
        save(fig, path, rect)

    monkeypatch.setattr(figures, "save", check)
    figures.plot_run(model, params, traj, tmp_path / "planar.png")
    assert covered == [False]


def test_the_t90_label_names_the_angle_its_marker_is_at(tmp_path, monkeypatch):
    """Found 2026-12-25: the rear segment tips clockwise (docs/planar.md section 3:
    theta is counter-clockwise), so it passes theta = -90° and its marker sat at -90°,
    while the legend said "segment 2: 90° at ..."; the label now names the signed
    angle, that of the marker and of the curve there."""
    (tmp_path / "slam.toml").write_text(SLAM)
    options = {"programme": load_programme(tmp_path / "slam.toml")}
    model, params = registry.build("planar", options=options, values={"k_L_hot": 600.0})
    traj = cj.simulate(model, params, 1.3, 1e-3)
    seen, save = [], figures.save

    def check(fig, path, rect=None):
        ax = fig.axes[3]  # D. the angles
        curve = next(ln for ln in ax.lines if ln.get_label() == "segment 2")
        for mark in (ln for ln in ax.lines if ln.get_marker() == "o"):
            (x, y), label = mark.get_xydata()[0], mark.get_label()
            seen.append((label, x, y, np.interp(x, *curve.get_data())))
        save(fig, path, rect)

    monkeypatch.setattr(figures, "save", check)
    figures.plot_run(model, params, traj, tmp_path / "planar.png")
    ((label, x, y, on_curve),) = seen
    assert y == -90.0 and abs(on_curve - y) < 1.0  # the marker: on the curve
    assert label == f"segment 2: θ = -90° at {x:.3f} s", label


def _plot(tmp_path, monkeypatch, programme: str, t_end: float, look) -> None:
    """Draw the figure of a run of `programme` (TOML text) to t_end (s); look(fig)
    sees it laid out, just before it is saved."""
    (tmp_path / "p.toml").write_text(programme)
    options = {"programme": load_programme(tmp_path / "p.toml")}
    model, params = registry.build("planar", options=options)
    traj = cj.simulate(model, params, t_end, 1e-3)
    save = figures.save

    def check(fig, path, rect=None):
        fig.tight_layout(rect=rect)
        look(fig)
        save(fig, path, rect)

    monkeypatch.setattr(figures, "save", check)
    figures.plot_run(model, params, traj, tmp_path / "planar.png")


def test_long_phase_names_stay_inside_the_figure(tmp_path, monkeypatch):
    """The programme phases' legend under the panels had three columns whatever the
    names' length: 'block 1, step 1: a rather long and descriptive phase name' ran off
    both sides of the 8 in figure, cut at its edges (until 2026-12-25). Names are now
    wrapped to fit a column, and the legend fits the figure's width."""
    name = "block {}, step {}: a rather long and descriptive phase name"
    text = "n_segments = 2\n[[block]]\nrepeat = 1\n"
    for k in range(6):
        text += f'[[block.phase]]\nname = "{name.format(k // 2 + 1, k % 2 + 1)}"\n'
        text += f"duration = 0.05\nmagnets = [{k % 2 + 1}]\n"
    extents = []

    def look(fig):
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        extents.append((fig.legends[0].get_window_extent(renderer), fig.bbox))

    _plot(tmp_path, monkeypatch, text, 0.3, look)
    ((legend, page),) = extents
    assert page.x0 <= legend.x0 and legend.x1 <= page.x1, (legend, page)
    assert page.y0 <= legend.y0, (legend, page)


def test_eleven_phases_are_shaded_apart(tmp_path, monkeypatch):
    """The phases were shaded in the ten colours C0..C9, the eleventh as the first:
    'p11' and 'p1' alike in the panels and the legend (until 2026-12-25). After ten
    colours the next ten labels are hatched, so each of the first 60 has its own."""
    text = "n_segments = 2\n[[block]]\n"
    for k in range(12):
        text += f'[[block.phase]]\nname = "p{k + 1}"\nduration = 0.03\n'
    seen = []

    def look(fig):
        legend = fig.legends[0]
        for patch, text in zip(legend.get_patches(), legend.get_texts(), strict=True):
            seen.append((text.get_text(), tuple(patch.get_facecolor()), patch.get_hatch()))
        spans = [p for p in fig.axes[1].patches]  # panel B's shaded phases, in order
        seen.append([(tuple(p.get_facecolor()), p.get_hatch()) for p in spans])

    _plot(tmp_path, monkeypatch, text, 0.36, look)
    *entries, spans = seen
    assert [name for name, _, _ in entries] == [f"p{k + 1}" for k in range(12)]
    styles = [(face[:3], hatch) for _, face, hatch in entries]
    assert len(set(styles)) == 12, styles
    assert len(set(spans)) == 12, spans
    styles = figures.span_styles([(0, 1, f"p{k}") for k in range(60)]).values()
    assert len({(s["facecolor"], s["hatch"]) for s in styles}) == 60


def test_the_crawl_legends_stand_beside_the_panels(tmp_path, monkeypatch):
    """Found 2026-12-25: crawl.png's legends were inside their panels ("best") and
    covered the peaks of the velocity and acceleration curves; they now stand beside
    the panels, inside the figure and apart from each other, and the figure is wider
    by them, so the panels keep their width."""
    model, params = registry.build("crawl")
    traj = cj.simulate(model, params, 6.0)
    seen, save = [], figures.save

    def check(fig, path, rect=None):
        fig.tight_layout(rect=rect)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        boxes = []
        for ax in fig.axes:
            panel = ax.get_window_extent(renderer)
            seen.append(("width", panel.width / fig.dpi))
            if ax.get_legend() is None:
                continue
            box = ax.get_legend().get_window_extent(renderer)
            seen.append(("beside", box.x0 > panel.x1))
            seen.append(("inside", fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1))
            covered = sum(
                int(box.contains(*p))
                for line in ax.lines
                for p in ax.transData.transform(line.get_xydata())
            )
            seen.append(("covered", covered))
            boxes.append(box)
        apart = not any(a.overlaps(b) for a, b in itertools.combinations(boxes, 2))
        seen.append(("apart", apart))
        save(fig, path, rect)

    monkeypatch.setattr(figures, "save", check)
    figures.plot_run(model, params, traj, tmp_path / "crawl.png")
    legends = [k for k, _ in seen].count("beside")
    assert legends == 3, seen  # panels B, C and D
    # samples of the curves under each legend (old: 0, 85 and 38)
    assert [v for k, v in seen if k == "covered"] == [0, 0, 0], seen
    assert all(v for k, v in seen if k in ("beside", "inside", "apart")), seen
    widths = [v for k, v in seen if k == "width"]
    assert min(widths) > 0.8 * figures.FIGURE_WIDTH, widths
