"""Metrics of one simulated design: what a sweep keeps and what an optimisation targets.

`evaluate` runs one design, `evaluate_batch` a chunk of them, and both return metrics
only: compiled with the simulation, so trajectories never leave a chunk. Names (one
column each):

crawl  displacement_i (m)       final minus initial position of segment i
       mean_speed_i (m/s)       displacement_i / t_end
       slip_i (m)               slip of segment i while anchored: integral of s_i |v_i| dt
       mean_speed (m/s)         centre-of-mass speed, sum m_i displacement_i / (M t_end)
                                (the segment mean when the masses are equal)
       heat_input (J)           thermal only: integral of P_el h(t) dt over all elements
       cost_of_transport (-)    thermal only: heat_input / (M g centre-of-mass travel),
                                NaN (and flagged) when that travel is <= 0
lift   t_90 (s)                 first upward crossing of 90 deg, +inf if never reached
       peak_angle (rad)         largest sampled angle
       heat_input (J)           thermal only, the lift spring's heater

Quadrature: the integrals use the trapezoidal rule on the saved samples, which are
`save_every(dt, metric_dt)` steps apart, i.e. at most metric_dt (default 5 ms) when
dt <= metric_dt. Against 1 ms samples of the default 6 s crawl at dt = 1e-3 s, 5 ms
samples change slip_i by <= 3e-7 m of 1.2e-3 m, 10 ms samples by 1e-6 m; the crawl's
smoothed (w = 20 ms), periodic heater windows integrate to rounding error. t_90 is
interpolated (cubic Hermite in phi and omega), so it does not depend on the spacing.

A design is flagged not ok when it diverged: a saved state is non-finite or beyond
DIVERGED_LIMIT in SI units (|x|, |v|, |phi|, |omega| or |T|), or a metric that must be
finite is not; or, in the crawl, when it ran away: a link stretched or compressed by
more than RUNAWAY_FACTOR times the larger stroke (at least RUNAWAY_FLOOR). The model's
SMA elements do work when their stiffness switches, so some stiff, long-stroke gaits
pump energy into the link's oscillation until the segments fly apart (parametric
resonance) - a real property of the equations, not of the numerics, and no robot.
"""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np

from ..models import thermal
from ..models.parameters import G_GRAVITY
from ..solvers.integrate import simulate, simulate_batch
from ..solvers.trajectory import displacement, peak_angle, time_to_angle

DIVERGED_LIMIT = 1e6
RUNAWAY_FACTOR, RUNAWAY_FLOOR = 10.0, 0.01  # -, m

_UNITS = {
    "displacement": "m",
    "mean_speed": "m/s",
    "slip": "m",
    "heat_input": "J",
    "cost_of_transport": "",
    "t_90": "s",
    "peak_angle": "rad",
}
_LABELS = {
    "displacement": "displacement of segment {i}",
    "mean_speed": "mean speed of segment {i}",
    "slip": "slip of segment {i} while anchored",
    "heat_input": "heat input",
    "cost_of_transport": "cost of transport",
    "t_90": "time to 90°",
    "peak_angle": "peak angle",
}
_MAXIMIZE = ("displacement", "mean_speed", "peak_angle")


def names(model) -> tuple[str, ...]:
    """The metric columns of a model (CrawlModel or LiftModel), in table order."""
    thermal_run = model.activation == "thermal"
    if model.kind == "lift":
        return ("t_90", "peak_angle") + (("heat_input",) if thermal_run else ())
    n = model.n_segments
    per_segment = tuple(
        f"{family}_{i}"
        for family in ("displacement", "mean_speed", "slip")
        for i in range(1, n + 1)
    )
    extra = ("heat_input", "cost_of_transport") if thermal_run else ()
    return (*per_segment, "mean_speed", *extra)


def _split(name: str) -> tuple[str, str]:
    match = re.fullmatch(r"(.+)_(\d+)", name)
    return (match[1], match[2]) if match and match[1] in _UNITS else (name, "")


def unit(name: str) -> str:
    return _UNITS[_split(name)[0]]


def label(name: str) -> str:
    """Axis label with the unit, e.g. 'mean speed, centre of mass (m/s)'."""
    family, i = _split(name)
    text = "mean speed, centre of mass" if name == "mean_speed" else _LABELS[family]
    text = text.format(i=i)
    return f"{text} ({_UNITS[family]})" if _UNITS[family] else f"{text} (-)"


def maximize_default(name: str) -> bool:
    """Whether larger is better for this metric by default (speed, travel, angle)."""
    return _split(name)[0] in _MAXIMIZE


def save_every(dt: float, metric_dt: float) -> int:
    """Steps between the saved samples: the most that keeps them <= metric_dt apart."""
    return max(1, int(metric_dt / dt * (1 + 1e-9)))


def evaluate(model, params, t_end: float, dt: float, metric_dt: float):
    """Simulate one design and return (metrics, flags), each name -> scalar."""
    traj = simulate(model, params, t_end, dt, save_every=save_every(dt, metric_dt))
    return compute(model, params, traj)


def evaluate_batch(model, params, t_end: float, dt: float, metric_dt: float):
    """Simulate B designs at once with `simulate_batch` (each parameter a scalar shared
    by all, or one value per design, shape (B,)); (metrics, flags), name -> (B,)."""
    traj = simulate_batch(model, params, t_end, dt, save_every=save_every(dt, metric_dt))
    axes = jax.tree.map(lambda x: 0 if jnp.ndim(x) else None, params)
    return jax.vmap(lambda p, tr: compute(model, p, tr), in_axes=(axes, 0))(params, traj)


def compute(model, params, traj):
    """(metrics, flags) of one trajectory sampled as described in the module doc.

    flags: finite (no divergence, the required metrics finite), ok (finite and, crawl,
    no runaway); crawl thermal: moved (centre of mass travelled forward); lift: reached
    (90 deg crossed).
    """
    state_ok = jnp.all(
        jnp.array([jnp.all(jnp.abs(a) < DIVERGED_LIMIT) for a in (traj.q, traj.v, traj.T)])
    )
    thermal_run = model.activation == "thermal"
    if model.kind == "lift":
        t90, reached = time_to_angle(traj)
        values = {"t_90": t90, "peak_angle": peak_angle(traj)}
        if thermal_run:
            power = thermal.coil(params, "L_").P_el
            values["heat_input"] = power * _integral(traj.signals["heater"][:, 0], traj.t)
        finite = [v for k, v in values.items() if k != "t_90"]
        ok = state_ok & ~jnp.isnan(t90) & jnp.all(jnp.isfinite(jnp.array(finite)))
        return values, {"finite": ok, "ok": ok, "reached": reached}
    n = model.n_segments
    disp = displacement(traj)
    duration = traj.t[-1] - traj.t[0]
    slip = _integral(traj.signals["magnets"] * jnp.abs(traj.v), traj.t)
    mass = jnp.broadcast_to(jnp.asarray(params.m), (n,))
    travel = jnp.sum(mass * disp) / jnp.sum(mass)  # centre of mass, m
    values = {}
    for family, per in (("displacement", disp), ("mean_speed", disp / duration)):
        values.update({f"{family}_{i + 1}": per[i] for i in range(n)})
    values.update({f"slip_{i + 1}": slip[i] for i in range(n)})
    values["mean_speed"] = travel / duration
    flags = {}
    if thermal_run:
        heat = thermal.coil(params, "E_").P_el * jnp.sum(
            _integral(traj.signals["heat_E"], traj.t)
        ) + thermal.coil(params, "C_").P_el * jnp.sum(
            _integral(traj.signals["heat_C"], traj.t)
        )
        moved = travel > 0
        weight = jnp.sum(mass) * G_GRAVITY * jnp.where(moved, travel, 1.0)
        values["heat_input"] = heat
        values["cost_of_transport"] = jnp.where(moved, heat / weight, jnp.nan)
        flags["moved"] = moved
    finite = [v for k, v in values.items() if k != "cost_of_transport"]
    flags["finite"] = state_ok & jnp.all(jnp.isfinite(jnp.array(finite)))
    stroke = jnp.maximum(jnp.maximum(params.delta_E, -params.delta_C), RUNAWAY_FLOOR)
    extension = jnp.abs(traj.q[:, :-1] - traj.q[:, 1:])
    flags["ok"] = flags["finite"] & jnp.all(extension <= RUNAWAY_FACTOR * stroke)
    return values, flags


def _integral(y, t):
    """Trapezoidal integral over the samples (axis 0) of y (N+1, ...), t (N+1,) in s."""
    return jnp.trapezoid(y, t, axis=0)


def status(flags: dict) -> list[str]:
    """One status text per design from the flags (name -> (B,) arrays): 'ok', or the
    notes that apply joined by '; '."""
    notes = [
        []
        if ok
        else ["diverged (non-finite or |state| > 1e6)"]
        if not finite
        else ["runaway (a link beyond 10x the stroke)"]
        for ok, finite in zip(
            np.asarray(flags["ok"]), np.asarray(flags["finite"]), strict=True
        )
    ]
    if "reached" in flags:
        for row, reached in zip(notes, np.asarray(flags["reached"]), strict=True):
            if not reached:
                row.append("90 deg not reached (t_90 = inf)")
    if "moved" in flags:
        for row, moved in zip(notes, np.asarray(flags["moved"]), strict=True):
            if not moved:
                row.append("no forward travel (cost_of_transport undefined)")
    return ["; ".join(row) or "ok" for row in notes]
