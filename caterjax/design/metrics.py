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

from collections import Counter

import numpy as np

from ..models.protocol import run_check_notes
from ..solvers.integrate import simulate, simulate_batch

TOL_NOTE = "the error estimate exceeds tol at the smallest step tried (err_est, dt_used)"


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


def sample_spacing(dt: float, metric_dt: float) -> float:
    """Spacing (s) of the saved samples of a run at largest step dt, save_every(dt,
    metric_dt) steps of dt. A tolerance's refinements of it (dt / 2^L) keep it, passing
    it as their metric_dt, so that each can compare with its last run's samples."""
    return save_every(dt, metric_dt) * dt


def evaluate(model, params, t_end: float, dt: float, metric_dt: float):
    """Simulate one design and return (metrics, flags), each name -> scalar.

    flags: the run's checks (Trajectory.checks: "finite" and the model's envelope), the
    model's metric flags, and "ok": the run is trustworthy and its metrics defined.
    """
    traj = simulate(model, params, t_end, dt, save_every=save_every(dt, metric_dt))
    return _with_checks(model, params, traj)


def _with_checks(model, params, traj):
    values, flags = model.metrics(params, traj)
    return values, {**traj.checks, **flags, "ok": flags["ok"] & traj.ok}


def _with_estimate(model, params, traj):
    values, flags = _with_checks(model, params, traj)
    return {**values, "err_est": traj.err_est, "dt_used": traj.h}, flags


def _with_samples(model, params, traj):
    return _with_estimate(model, params, traj), traj.q


def evaluate_batch(
    model,
    params,
    t_end: float,
    dt: float,
    metric_dt: float,
    estimate_error=False,
    dtype=None,
    scheme=None,
    samples=False,
    coarse=None,
    substeps=None,
):
    """Simulate B designs at once with `simulate_batch` (each parameter a scalar shared
    by all, or one value per design, shape (B,)) in `dtype` with `scheme`
    (simulate_batch's defaults if None); (metrics, flags), name -> (B,). With
    `estimate_error` the metrics also hold "err_est" (Trajectory.err_est) and "dt_used"
    (the step, s). The metrics are computed inside the run (simulate_batch's `reduce`),
    where its saved samples lie.

    samples (with estimate_error): return ((metrics, flags), q), q the saved
    coordinates (B, n_saves + 1, n_q), which a refinement of these designs at half the
    step with the same sample times (metric_dt = `sample_spacing` of this run) can pass
    as `coarse` (simulate_batch's) to estimate its error without the run at twice its
    step. substeps: simulate_batch's (each step of dt split into that many, a run-time
    value), with the samples at the same times."""
    if estimate_error:
        reduce = _with_samples if samples else _with_estimate
    else:
        reduce = _with_checks
    return simulate_batch(
        model,
        params,
        t_end,
        dt,
        save_every=save_every(dt, metric_dt),
        estimate_error=estimate_error,
        dtype=dtype,
        scheme=scheme,
        reduce=reduce,
        coarse=coarse,
        substeps=substeps,
    )


UNDEFINED_NOTE = "a metric is not finite"  # not ok, and no flag says why


def notes(model) -> dict[str, str]:
    """flag name -> the note a design's status gives when that flag is False."""
    return {**run_check_notes(model), **model.flag_notes(), "tol": TOL_NOTE}


def status_counts(model, ok, statuses, extra=()) -> list[dict]:
    """Each note the designs' statuses give (a design may give several), counted over
    all the designs, ok or not (a thermal spring that never switched, t_90 = inf: notes
    of designs that stay ok): {"note", "designs", "ok", "not_ok"} (how many give it, of
    them ok, not ok), most frequent first, notes no design gives left out. A status is
    searched for whole notes (a note may itself contain '; '), each distinct status
    once (a million statuses are a few distinct texts). `extra`: notes a caller adds to
    the model's (a sweep's "violates a constraint")."""
    distinct = Counter(zip(statuses, (bool(f) for f in ok), strict=True))
    found = []
    for note in dict.fromkeys([*notes(model).values(), UNDEFINED_NOTE, *extra]):  # ties
        entry = {"note": note, "designs": 0, "ok": 0, "not_ok": 0}
        for (text, good), n in distinct.items():
            if note in text:
                entry["designs"] += n
                entry["ok" if good else "not_ok"] += n
        if entry["designs"]:
            found.append(entry)
    return sorted(found, key=lambda e: -e["designs"])


def status(model, flags: dict) -> list[str]:
    """One status text per design from the flags (name -> (B,) arrays): 'ok', or the
    notes that apply joined by '; '."""
    n = len(np.asarray(flags["ok"]))
    notes_of = [[] for _ in range(n)]
    for flag, note in notes(model).items():
        if flag in flags:
            for row, value in zip(notes_of, np.asarray(flags[flag]), strict=True):
                if not value:
                    row.append(note)
    for row, ok in zip(notes_of, np.asarray(flags["ok"]), strict=True):
        if not ok and not row:
            row.append(UNDEFINED_NOTE)
    return ["; ".join(row) or "ok" for row in notes_of]
