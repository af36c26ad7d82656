"""Figures in the manner of the paper's Figure 9 (crawl) and Figure 10 (lift)."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..io.files import atomic_path  # noqa: E402
from ..solvers.trajectory import time_to_angle  # noqa: E402


def _save(fig, path) -> None:
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)


def plot_crawl(model, traj, accel, path) -> None:
    """Fig. 9 layout: A signals, B position, C velocity, D acceleration (+ temperatures).

    accel: (N+1, n) accelerations in m/s^2 at the saved samples.
    """
    n = model.n_segments
    t = np.asarray(traj.t)
    sig = {k: np.asarray(v) for k, v in traj.signals.items()}
    thermal = model.activation == "thermal"
    rows = 5 if thermal else 4
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.3 * rows), sharex=True)
    ax = axes[0]
    lanes = [(f"magnet {i + 1}", sig["magnets"][:, i]) for i in range(n)]
    for link in range(n - 1):
        lanes.append((f"heater E{link + 1}", sig["heat_E"][:, link]))
        lanes.append((f"heater C{link + 1}", sig["heat_C"][:, link]))
    for lane, (_, values) in enumerate(lanes):
        ax.plot(t, 0.8 * values + lane, color=f"C{lane}")
    # one lane per channel, 0 at the lane's line and 1 at 0.8 above it
    ax.set_yticks(np.arange(len(lanes)) + 0.4, [name for name, _ in lanes], fontsize=8)
    ax.set_ylim(-0.2, len(lanes))
    ax.set_ylabel("on / off")
    ax.set_title("A. Magnet and heater signals (each lane 0 to 1)")
    ax.grid(alpha=0.3, axis="x")
    panels = [
        (np.asarray(traj.q), "position x (m)", "B. Position of the segments"),
        (np.asarray(traj.v), "velocity v (m/s)", "C. Velocity of the segments"),
        (np.asarray(accel), "acceleration (m/s²)", "D. Acceleration of the segments"),
    ]
    for ax, (values, label, title) in zip(axes[1:4], panels, strict=True):
        for i in range(n):
            ax.plot(t, values[:, i], label=f"segment {i + 1}")
        ax.set_ylabel(label)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    if thermal:
        ax = axes[4]
        temps = np.asarray(traj.T)
        names = model.columns()["T"]
        for i, name in enumerate(names):
            ax.plot(t, temps[:, i], label=name)
        ax.set_ylabel("temperature (°C)")
        ax.set_title("E. SMA element temperatures")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time t (s)")
    _save(fig, path)


def plot_lift(model, traj, path) -> None:
    """Fig. 10 layout: angle against time with 90 deg and the time to 90 deg marked."""
    t = np.asarray(traj.t)
    phi = np.degrees(np.asarray(traj.q[:, 0]))
    t90, found = (float(x) for x in time_to_angle(traj, math.pi / 2))
    thermal = model.activation == "thermal"
    rows = 3 if thermal else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.6 * rows + 1), sharex=True)
    ax = axes[0]
    ax.plot(t, phi, label="angle φ")
    ax.axhline(90, color="k", ls="--", lw=1, label="90°")
    if found:
        ax.axvline(t90, color="r", ls=":", lw=1)
        ax.plot([t90], [90], "ro", label=f"t_90 = {t90:.3f} s")
    ax.set_ylabel("angle φ (deg)")
    ax.set_title("Lift: angle of the segment" + ("" if found else " (90° not reached)"))
    ax.set_yticks(range(0, 181, 30))
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax = axes[1]
    for name, label in (("heater", "heater h_L"), ("magnet", "return magnet s_L")):
        ax.plot(t, np.asarray(traj.signals[name])[:, 0], label=label)
    ax.plot(t, np.asarray(traj.signals["a_L"])[:, 0], "--", label="activation a_L")
    ax.set_ylabel("signal (0–1)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if thermal:
        ax = axes[2]
        ax.plot(t, np.asarray(traj.T)[:, 0], label="T_L")
        ax.set_ylabel("temperature (°C)")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time t (s)")
    _save(fig, path)
