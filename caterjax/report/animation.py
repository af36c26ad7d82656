"""`simulate --animate`: a GIF of a model's scene (`Model.scene`) over the floor.

Bodies are filled grey when free and dark red where their magnet is on (with a bar
under them); each spring is a line from blue (cold) to red (hot, activation 1); the
time stamp is in the upper left corner. Drawn with matplotlib, written with pillow.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LinearSegmentedColormap  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from ..io.files import atomic_path  # noqa: E402

HEAT = LinearSegmentedColormap.from_list("heat", ["#2b6cb0", "#a0a0a0", "#d62828"])
FREE, ANCHORED = np.array([0.78, 0.80, 0.84]), np.array([0.55, 0.10, 0.10])


def frame_times(t_end: float, fps: float = 10.0, max_frames: int = 200) -> np.ndarray:
    """Frame times from 0 to t_end (s): fps frames per simulated second, at most
    max_frames (the playback runs at fps, so real time when it is not capped)."""
    n = int(min(max_frames, max(2, round(t_end * fps) + 1)))
    return np.linspace(0.0, t_end, n)


class _Drawing:
    """One figure whose artists are updated frame by frame."""

    def __init__(self, scene, width_in: float = 8.0, not_ok=()):
        self.scene = scene
        pts = np.asarray(scene.bodies)
        xs = np.concatenate(
            [pts[..., 0].ravel()] + [np.ravel(s.ends[..., 0]) for s in scene.springs]
        )
        zs = np.concatenate(
            [pts[..., 1].ravel()] + [np.ravel(s.ends[..., 1]) for s in scene.springs]
        )
        span = xs.max() - xs.min()
        pad = 0.05 * span + 0.02
        top = max(zs.max(), scene.floor) + pad
        bottom = scene.floor - 0.3 * pad - 0.01
        self.fig, ax = plt.subplots(figsize=(width_in, width_in * 0.32))
        ax.set_xlim(xs.min() - pad, xs.max() + pad)
        ax.set_ylim(bottom, top)
        ax.set_aspect("equal")
        ax.axhspan(bottom, scene.floor, color="#d9c9a3", zorder=0)
        ax.axhline(scene.floor, color="#6b5b3e", lw=1, zorder=1)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")
        if not_ok:  # the reasons are in summary.json's not_ok
            ax.set_title(
                f"{scene.title}: run not ok (summary.json not_ok)",
                fontsize=10,
                color="#b00000",
            )
        else:
            ax.set_title(scene.title, fontsize=10)
        self.ax = ax
        n = pts.shape[1]
        self.polys = [
            ax.add_patch(Polygon(pts[0, i], closed=True, ec="k", lw=1, zorder=3))
            for i in range(n)
        ]
        # above the springs (zorder 5): a segment rolled over has its links' springs
        # across its face, and they hid its number (until 2026-12-25). Never rotated:
        # upright at every angle of the body.
        self.labels = [
            ax.text(
                0, 0, str(i + 1), ha="center", va="center", fontsize=8, zorder=6, color="w"
            )
            for i in range(n)
        ]
        (self.bars,) = ax.plot(
            [], [], color=ANCHORED, lw=4, solid_capstyle="butt", zorder=2
        )
        self.lines = [
            ax.plot([], [], lw=s.width, zorder=5, solid_capstyle="round")[0]
            for s in scene.springs
        ]
        self.stamp = ax.text(
            0.01,
            0.95,
            "",
            transform=ax.transAxes,
            ha="left",
            va="top",
            fontsize=10,
            family="monospace",
        )
        ax.text(
            0.99,
            0.95,
            "magnet on: dark red   springs: blue cold, red hot",
            transform=ax.transAxes,
            ha="right",
            va="top",
            fontsize=7,
        )
        self.fig.tight_layout()

    def draw(self, k: int):
        s = self.scene
        pts = np.asarray(s.bodies[k])
        on = np.clip(np.asarray(s.anchored[k]), 0, 1)
        bar_x, bar_z = [], []
        for i, poly in enumerate(self.polys):
            poly.set_xy(pts[i])
            poly.set_facecolor(FREE + on[i] * (ANCHORED - FREE))
            centre = pts[i].mean(axis=0)
            self.labels[i].set_position(centre)
            self.labels[i].set_color("w" if on[i] > 0.5 else "k")
            if on[i] > 0.5:  # a bar on the floor under the anchored body
                bar_x += [centre[0] - 0.02, centre[0] + 0.02, np.nan]
                bar_z += [s.floor - 0.002] * 2 + [np.nan]
        self.bars.set_data(bar_x, bar_z)
        for line, spring in zip(self.lines, s.springs, strict=True):
            ends = np.asarray(spring.ends[k])
            line.set_data(ends[:, 0], ends[:, 1])
            line.set_color(HEAT(float(np.clip(spring.heat[k], 0, 1))))
        self.stamp.set_text(f"t = {float(s.t[k]):6.2f} s")
        return [*self.polys, *self.labels, self.bars, *self.lines, self.stamp]


def save_frame(model, params, traj, t: float, path, dpi: int = 120) -> None:
    """One frame of the animation at time t (s) as a PNG."""
    scene = model.scene(params, traj, np.asarray([0.0, t, float(traj.t[-1])]))
    drawing = _Drawing(scene)
    drawing.draw(1)
    with atomic_path(path) as tmp:
        drawing.fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(drawing.fig)


def animate(model, params, traj, path, fps: float = 10.0, dpi: int = 80, not_ok=()) -> None:
    """Write the model's scene over the run as an animated GIF (atomically); with
    `not_ok` (the reasons the run is not trustworthy) its title says so in red."""
    from PIL import Image

    times = frame_times(float(traj.t[-1]), fps)
    drawing = _Drawing(model.scene(params, traj, times), not_ok=not_ok)
    drawing.fig.set_dpi(dpi)
    canvas = drawing.fig.canvas
    frames = []
    for k in range(len(times)):
        drawing.draw(k)
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        frames.append(Image.fromarray(rgba[..., :3]).quantize(colors=64))
    plt.close(drawing.fig)
    with atomic_path(path) as tmp:
        frames[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=frames[1:],
            duration=int(round(1000 / fps)),
            loop=0,
        )
