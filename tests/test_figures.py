"""The figures of `simulate --plot` (caterjax/report/figures.py)."""

from __future__ import annotations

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
