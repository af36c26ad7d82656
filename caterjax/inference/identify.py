"""Parameter identification end to end: fit, then uncertainty, identifiability, profiles.

`identify(problem, settings)` is the Python entry point behind `caterjax fit`.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from ..optim.bounds import Transform
from ..optim.engine import Settings, best_start, minimize, start_points
from .measurements import EventTime, TraceMeasurement, data_sigma, data_values
from .problem import Problem
from .uncertainty import (
    Identifiability,
    Misfit,
    analyse,
    misfit_test,
    profile,
    profile_batch,
)


@dataclasses.dataclass(frozen=True)
class FitResult:
    """Everything a fit found. Values are physical (the parameters' own units)."""

    names: tuple
    params: dict  # name -> fitted value
    stderr: dict  # name -> 1 s.e. or None where not identifiable
    identifiability: Identifiability
    profile: dict  # name -> (lo, hi) 95 % interval ends, None where open
    residuals: list  # one dict per measurement: label, model, data, sigma, normalised
    chi2: float
    dof: int
    converged: bool
    starts: list  # one dict per start: init, final, loss, status, iterations
    trajectories: dict  # experiment name -> Trajectory at the fitted values
    misfit: Misfit | None = None  # the chi^2 test (stderr already scaled on a misfit)


def residual_table(problem: Problem, p_hat) -> tuple[list, dict]:
    """Per-measurement model values against data at p_hat, and the trajectories."""
    _, _, reached, trajs, predictions = problem.evaluate(jnp.asarray(p_hat))
    found = dict(zip(problem.events, np.asarray(reached), strict=True))
    rows = []
    for m, prediction in zip(problem.measurements, predictions, strict=True):
        model = np.asarray(prediction, dtype=float)
        data, sigma = data_values(m), data_sigma(m)
        row = {
            "label": m.label,
            "experiment": m.experiment,
            "type": m.kind,
            "column": m.column,
            "data": data,
            "model": model,
            "sigma": sigma,
            "normalized": (model - data) / sigma,
        }
        if isinstance(m, TraceMeasurement):
            row["times"] = np.asarray(m.times, dtype=float)
        if isinstance(m, EventTime):
            row["reached"] = bool(found[m])
        rows.append(row)
    return rows, trajs


def _mark_stalled(problem, transform, result):
    """A start that ends with an event time never reached has not fitted it: say so."""
    if result.status.startswith("failed"):
        return result
    _, _, reached, *_ = problem.evaluate(transform.to_physical(jnp.asarray(result.z)))
    for m, ok in zip(problem.events, np.asarray(reached), strict=True):
        if not ok:
            return dataclasses.replace(result, status=f"stalled: {m.label} not reached")
    return result


def identify(problem: Problem, settings: Settings | None = None):
    """Fit the free parameters of `problem`; return a FitResult."""
    settings = settings or Settings()
    problem.validate()
    transform = Transform(problem.free)
    starts = start_points(transform, settings)

    # the fit and the profiles share one residual function and one batch size, so the
    # Levenberg-Marquardt program is compiled once for both
    aux = np.zeros((len(starts), 2 * len(problem.free)))
    batch = profile_batch(problem, settings)
    results = [
        _mark_stalled(problem, transform, r)
        for r in minimize(problem.fit_residuals, starts, settings, aux, batch=batch)
    ]
    best = best_start(results)
    p_hat = np.asarray(transform.to_physical(jnp.asarray(best.z)), dtype=float)
    ident = analyse(problem, p_hat)
    prof = profile(problem, p_hat, ident, settings) if settings.profile else {}
    rows, trajs = residual_table(problem, p_hat)
    chi2 = float(sum(np.sum(r["normalized"] ** 2) for r in rows))
    n_res = sum(len(r["data"]) for r in rows)
    names = problem.names
    fit_test = misfit_test(chi2, n_res - len(names))
    stderr = ident.stderr * (fit_test.scale if fit_test.misfit else 1.0)
    if fit_test.misfit:
        verdicts = {k: f"{fit_test.note}; {v}" for k, v in ident.verdicts.items()}
        ident = dataclasses.replace(ident, stderr=stderr, verdicts=verdicts)
    return FitResult(
        names=names,
        params={n: float(v) for n, v in zip(names, p_hat, strict=True)},
        stderr={
            n: (None if not np.isfinite(se) else float(se))
            for n, se in zip(names, stderr, strict=True)
        },
        identifiability=ident,
        profile=prof,
        residuals=rows,
        chi2=chi2,
        dof=n_res - len(names),
        converged=best.status == "converged",
        starts=[
            {
                "init": np.asarray(transform.to_physical(jnp.asarray(r.z_init))),
                "final": np.asarray(transform.to_physical(jnp.asarray(r.z))),
                "loss": r.loss,
                "status": r.status,
                "iterations": r.iterations,
            }
            for r in results
        ],
        trajectories=trajs,
        misfit=fit_test,
    )
