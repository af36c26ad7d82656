"""Metrics of simulated designs: what a sweep keeps and what an optimisation targets.

`evaluate` runs one design, `evaluate_batch` a chunk of them, and both return metrics
only: compiled with the simulation, so trajectories never leave a chunk. Which metrics
exist, their units and their flags are the model's (`Model.metric_info`,
`Model.metrics`; docs/model.md lists them per model).

Quadrature: the models integrate on the saved samples, which are
`save_every(dt, metric_dt)` steps apart, i.e. at most metric_dt (default 5 ms) when
dt <= metric_dt. Against 1 ms samples of the default 6 s crawl at dt = 1e-3 s, 5 ms
samples change slip_i by <= 3e-7 m of 1.2e-3 m, 10 ms samples by 1e-6 m; the crawl's
smoothed (w = 20 ms), periodic heater windows integrate to rounding error. t_90 is
interpolated (cubic Hermite in phi and omega), so it does not depend on the spacing.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..solvers.integrate import simulate, simulate_batch

DIVERGED_NOTE = "diverged (non-finite or |state| > 1e6)"


def names(model) -> tuple[str, ...]:
    """The metric columns of a model, in table order."""
    return tuple(model.metric_info())


def unit(model, name: str) -> str:
    """Unit of one of the model's metrics ('' if dimensionless)."""
    return model.metric_info()[name].unit


def label(model, name: str) -> str:
    """Axis label with the unit, e.g. 'mean speed, centre of mass (m/s)'."""
    info = model.metric_info()[name]
    return f"{info.label} ({info.unit or '-'})"


def maximize_default(model, name: str) -> bool:
    """Whether larger is better for this metric by default (speed, travel, angle)."""
    return model.metric_info()[name].maximize


def save_every(dt: float, metric_dt: float) -> int:
    """Steps between the saved samples: the most that keeps them <= metric_dt apart."""
    return max(1, int(metric_dt / dt * (1 + 1e-9)))


def evaluate(model, params, t_end: float, dt: float, metric_dt: float):
    """Simulate one design and return (metrics, flags), each name -> scalar."""
    traj = simulate(model, params, t_end, dt, save_every=save_every(dt, metric_dt))
    return model.metrics(params, traj)


def evaluate_batch(model, params, t_end: float, dt: float, metric_dt: float):
    """Simulate B designs at once with `simulate_batch` (each parameter a scalar shared
    by all, or one value per design, shape (B,)); (metrics, flags), name -> (B,)."""
    traj = simulate_batch(model, params, t_end, dt, save_every=save_every(dt, metric_dt))
    axes = jax.tree.map(lambda x: 0 if jnp.ndim(x) else None, params)
    return jax.vmap(model.metrics, in_axes=(axes, 0))(params, traj)


def status(model, flags: dict) -> list[str]:
    """One status text per design from the flags (name -> (B,) arrays): 'ok', or the
    notes that apply joined by '; '."""
    explain = model.flag_notes()
    unphysical = explain.get("ok", "not ok")
    notes = [
        [] if ok else [DIVERGED_NOTE] if not finite else [unphysical]
        for ok, finite in zip(
            np.asarray(flags["ok"]), np.asarray(flags["finite"]), strict=True
        )
    ]
    for flag, note in explain.items():
        if flag in flags and flag not in ("ok", "finite"):
            for row, value in zip(notes, np.asarray(flags[flag]), strict=True):
                if not value:
                    row.append(note)
    return ["; ".join(row) or "ok" for row in notes]
