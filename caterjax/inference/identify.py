"""Parameter identification end to end: fit, then uncertainty, identifiability, profiles.

`identify(problem, settings)` is the Python entry point behind `caterjax fit`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import InputError
from ..optim.bounds import Transform
from ..optim.engine import Settings, best_start, minimize, start_points
from ..optim.screening import screen_starts
from ..solvers.schemes import DEFAULT_SCHEME
from ..solvers.tolerance import MAX_REFINEMENTS, next_level
from .measurements import (
    DOWN_WEIGHTED,
    EventTime,
    TraceMeasurement,
    data_sigma,
    data_values,
    robust_weight,
)
from .numerical_error import NumericalError, numerical_error, step_errors
from .numerical_error import program as step_error_program
from .problem import Problem
from .uncertainty import (
    Identifiability,
    Misfit,
    analyse,
    misfit_test,
    profile,
    profile_batch,
    profile_notes,
    rescaled,
)

# a normalised residual this large overflows the loss once squared and summed
OVERFLOWS = 1e150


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
    # sigma = "fit" columns: name -> {value, stderr, n, column, experiment}
    noise: dict = dataclasses.field(default_factory=dict)
    # points a robust loss down-weighted (weight < DOWN_WEIGHTED): one dict each
    downweighted: list = dataclasses.field(default_factory=list)
    problem: object = None  # the problem at the result (its sigmas and steps)
    numerics: NumericalError | None = None  # the step's error at the result
    # the refits from the best start (a tol's finer step, a fitted sigma's new value),
    # in order: one dict each (reason, loss, status, iterations); `converged` is the
    # last one's status when there are any
    refits: list = dataclasses.field(default_factory=list)


def residual_table(problem: Problem, p_hat) -> tuple[list, dict]:
    """Per-measurement model values against data at p_hat, and the trajectories."""
    _, _, reached, saved, predictions = problem.evaluate(p_hat)
    trajs = problem.trajectories_every_step(p_hat, saved)
    found = dict(zip(problem.events, np.asarray(reached), strict=True))
    experiments = {e.name: e for e in problem.experiments}
    rows = []
    for m, prediction in zip(problem.measurements, predictions, strict=True):
        model = np.asarray(prediction, dtype=float)
        data, sigma = data_values(m), data_sigma(m)
        row = {
            "label": m.label,
            "experiment": m.experiment,
            "type": m.kind,
            "column": m.column,
            "unit": m.unit(experiments[m.experiment]),  # of data, model and sigma
            "data": data,
            "model": model,
            "sigma": sigma,
            "normalized": (model - data) / sigma,
        }
        if isinstance(m, TraceMeasurement):
            row["times"] = np.asarray(m.times, dtype=float)
            row["missing"] = m.missing
            if m.loss != "l2":
                row["loss"] = m.loss
                row["weight"] = robust_weight(row["normalized"], m.loss, m.loss_k)
        if isinstance(m, EventTime):
            row["reached"] = bool(found[m])
        rows.append(row)
    return rows, trajs


def _mark_stalled(problem, transform, results):
    """A start that ends with an event time never reached has not fitted it, and one
    whose run at its end is not ok (diverged, or outside the model's envelope) has not
    found a trustworthy fit: say so. One call of the fit's program for all starts."""
    z = np.stack([r.z for r in results])
    _, _, reached, trajs, _ = problem.evaluate_rows(transform.physical_and_slope(z)[0])
    out = []
    for i, result in enumerate(results):
        missed = [m for m, ok in zip(problem.events, reached[i], strict=True) if not ok]
        not_ok = [name for name, traj in trajs.items() if not bool(traj.ok[i])]
        if not result.status.startswith("failed"):
            if missed:
                result = dataclasses.replace(
                    result, status=f"stalled: {missed[0].label} not reached"
                )
            elif not_ok:
                result = dataclasses.replace(
                    result, status=f"stalled: the run of experiment {not_ok[0]} is not ok"
                )
        out.append(result)
    return out


def noise_name(m) -> str:
    """The name of a fitted noise level: sigma_<column>.<experiment>."""
    return f"sigma_{m.column}.{m.experiment}"


def _with_sigma(problem: Problem, base: Problem, p_hat):
    """(problem with each sigma = "fit" column's sigma at its maximum-likelihood value
    sqrt(RSS_c / n_c) at p_hat, largest relative change of a sigma). The predictions
    come from `base` (the same measurements, any sigmas): its program is compiled."""
    _, _, _, _, predictions = base.evaluate(p_hat)
    changed, change = [], 0.0
    for m, pred in zip(problem.measurements, predictions, strict=True):
        if isinstance(m, TraceMeasurement) and m.sigma_fit:
            rss = float(np.sum((np.asarray(pred) - m.values) ** 2))
            new = max(np.sqrt(rss / len(m.values)), 1e-300)
            change = max(change, abs(new / float(m.sigma[0]) - 1))
            m = dataclasses.replace(m, sigma=np.full_like(m.sigma, new))
        changed.append(m)
    return dataclasses.replace(problem, measurements=tuple(changed)), change


SIGMA_PASSES = 8  # sigma = "fit": refits at most
SIGMA_RTOL = 1e-3  # ... until no fitted sigma changes by more than this (relative)


def _check_posterior(posterior) -> None:
    """Settings.posterior: None or a PosteriorSettings (InputError otherwise: True or
    a dict was taken and then nothing sampled, nor said)."""
    from .posterior import PosteriorSettings

    if posterior is not None and not isinstance(posterior, PosteriorSettings):
        raise InputError(
            f"Settings.posterior = {posterior!r} is not allowed: None or a"
            " caterjax.inference.posterior.PosteriorSettings (identify does not sample"
            " it: caterjax.inference.posterior.sample(problem, result, settings.posterior)"
            " does, as `caterjax fit` does after the fit)"
        )


def identify(problem: Problem, settings: Settings | None = None):
    """Fit the free parameters of `problem`; return a FitResult.

    With sigma = "fit" columns, the maximum-likelihood fit of parameters and sigmas is
    found by alternation: fit with the current sigmas, set each fitted sigma_c to
    sqrt(RSS_c / n_c) (its maximum-likelihood value given the parameters), refit from
    the result (one start), until no sigma changes by more than SIGMA_RTOL. When every
    residual belongs to one fitted column, the parameters do not depend on its sigma
    and one fit suffices. Standard errors are then Gauss-Newton at the final sigmas;
    s.e.(sigma_c) = sigma_c / sqrt(2 n_c) (Fisher information of a Gaussian scale).
    A `settings.posterior` is not sampled here: `inference.posterior.sample(problem,
    result, settings.posterior)` does that after it (as `caterjax fit` does).
    """
    settings = settings or Settings()
    if not isinstance(settings, Settings) or not isinstance(problem, Problem):
        wrong, name, want = (
            (settings, "settings", "a caterjax.Settings or None")
            if isinstance(problem, Problem)
            else (problem, "problem", "a caterjax.Problem")
        )
        raise InputError(f"{name} is of type {type(wrong).__name__}; allowed: {want}")
    _check_posterior(settings.posterior)
    problem.validate()
    # the fit, its profiles and the analysis share one compiled program of these rows
    problem = dataclasses.replace(problem, rows=profile_batch(problem, settings))
    if not problem.saves_every_step:
        problem.every_step  # noqa: B018 - the figures' runs compile on a thread meanwhile
    step_error_program(problem)  # (and the step's error, unless the fit changes problem)
    fitted = [m for m in problem.measurements if getattr(m, "sigma_fit", False)]
    p_hat, results, transform = _fit(problem, settings)
    problem, p_hat, refits = _meet_tolerances(problem, settings, p_hat)
    if fitted:
        # one plain least-squares column alone: its sigma does not move the parameters
        alone = len(problem.measurements) == 1 and fitted[0].loss == "l2"
        base = problem
        for k in range(SIGMA_PASSES):
            problem, change = _with_sigma(problem, base, p_hat)
            if alone or change <= SIGMA_RTOL:
                break
            reason = f"sigma pass {k + 1}: a fitted sigma changed by {change:.3g}"
            p_hat, refit = _refit(problem, settings, p_hat, reason)
            refits.append(refit)
    return _finish(problem, settings, p_hat, results, transform, refits)


def _refit(problem: Problem, settings: Settings, p_hat, reason: str):
    """The fit of `problem` from one start, p_hat (physical, (p,)): (physical values,
    the refit's record for FitResult.refits, its `reason` first)."""
    warm = tuple(
        dataclasses.replace(f, init=float(np.clip(v, f.lower, f.upper)))
        for f, v in zip(problem.free, p_hat, strict=True)
    )
    one = dataclasses.replace(settings, starts=1, screen=0, progress=False)
    p_new, results, _ = _fit(dataclasses.replace(problem, free=warm), one)
    (result,) = results
    record = {
        "reason": reason,
        "loss": result.loss,
        "status": result.status,
        "iterations": result.iterations,
    }
    return p_new, record


def _meet_tolerances(problem: Problem, settings: Settings, p_hat):
    """(problem, p_hat, refits) with each experiment that has a tol run at a step whose
    error estimate at the fitted values meets it: an experiment above its tol has its
    step divided by 2^L (L the halvings `next_level` expects to meet it, at most
    MAX_REFINEMENTS from its own), then the fit is redone from p_hat (one start; its
    record in refits), until every one meets its tol or has been halved MAX_REFINEMENTS
    times (the result's `numerics` then says which did not). Without tolerances:
    unchanged, no refits."""
    first = {e.name: e.t_end / e.steps for e in problem.experiments}  # steps used, s
    level = dict.fromkeys(first, 0)
    refits = []
    while any(e.tol is not None for e in problem.experiments):
        errors = step_errors(problem, p_hat)[0]
        experiments, refined = [], []
        for e, err in zip(problem.experiments, errors, strict=True):
            # (a NaN estimate refines too)
            if e.tol is not None and level[e.name] < MAX_REFINEMENTS and not err <= e.tol:
                order = (e.scheme or DEFAULT_SCHEME).order
                level[e.name] = int(
                    next_level(level[e.name], err, e.tol, order, MAX_REFINEMENTS)
                )
                e = dataclasses.replace(e, dt=first[e.name] / 2 ** level[e.name])
                refined.append(
                    f"experiment {e.name}: err_est {err:.3g} above tol {e.tol:.3g},"
                    f" dt {e.dt:.4g} s"
                )
            experiments.append(e)
        if not refined:
            break
        problem = dataclasses.replace(problem, experiments=tuple(experiments))
        p_hat, refit = _refit(problem, settings, p_hat, "tol: " + "; ".join(refined))
        refits.append(refit)
    return problem, p_hat, refits


def _fit(problem: Problem, settings: Settings):
    transform = Transform(problem.free)
    if settings.screen:
        progress = settings.progress or None
        starts = screen_starts(
            problem.fit_residuals, transform, settings, 2 * len(problem.free), progress
        )
    else:
        starts = start_points(transform, settings)

    # the fit, the profiles and the analysis call one program of problem.rows rows
    aux = np.zeros((len(starts), 2 * len(problem.free)))
    found = minimize(
        problem.fit_residuals,
        starts,
        settings,
        aux,
        batch=problem.rows,
        evaluate=problem.fit_jacobian,
    )
    results = _mark_stalled(problem, transform, found)
    try:
        best = best_start(results)
    except InputError:
        p0 = transform.physical_and_slope(starts[0])[0]
        raise InputError(
            f"every start of the fit failed (non-finite loss): {_overflowing(problem, p0)}"
        ) from None
    p_hat = transform.physical_and_slope(best.z)[0]
    return p_hat, results, transform


def _overflowing(problem: Problem, p) -> str:
    """Which measurements make the loss at physical values p (p,) non-finite: their
    normalised residuals, squared, overflow (a start fails only so: a run that
    diverged is a large finite residual, `problem.NONFINITE_RESIDUAL`)."""
    predictions = problem.evaluate(p)[-1]
    named = []
    for m, prediction in zip(problem.measurements, predictions, strict=True):
        model = np.ravel(np.asarray(prediction, dtype=float))
        with np.errstate(over="ignore", invalid="ignore"):
            z = np.abs(model - np.ravel(data_values(m))) / np.ravel(data_sigma(m))
        if np.all(np.isnan(z)) or np.nanmax(z) < OVERFLOWS:
            continue
        i = int(np.nanargmax(z))
        named.append(f"{m.label}: model {model[i]:.3g}, |z| = {z[i]:.3g}")
    values = ", ".join(f"{n} = {v:.6g}" for n, v in zip(problem.names, p, strict=True))
    if not named:  # many large residuals together
        return f"at the first start ({values}) the sum of squares overflows"
    return (
        f"at the first start ({values}) {'; '.join(named)}; allowed: starts where every"
        " |z| = |model - data| / sigma is below 1e150"
    )


def _finish(problem, settings, p_hat, results, transform, refits):
    best = best_start(results)
    # the result is the last refit's when there were any (from the best start)
    status = refits[-1]["status"] if refits else best.status
    ident = analyse(problem, p_hat)
    rows, trajs = residual_table(problem, p_hat)
    chi2 = float(sum(np.nansum(r["normalized"] ** 2) for r in rows))
    n_res = sum(int(np.sum(np.isfinite(r["normalized"]))) for r in rows)  # not missing
    names = problem.names
    # a combination the data leave undetermined (a null direction) is no degree of
    # freedom used: n - rank, as for a rank-deficient linear least-squares fit
    dof = n_res - ident.rank
    fit_test = misfit_test(chi2, dof)
    scale = 1.0
    if fit_test.misfit:
        ident = rescaled(ident, problem, fit_test.scale, fit_test.note)
        scale = fit_test.scale
    # on a misfit the profiles are of chi^2 / scale^2, as the scaled standard errors
    # are: an interval at the stated sigmas beside them was scale times too narrow
    prof = profile(problem, p_hat, ident, settings, scale) if settings.profile else {}
    notes = profile_notes(problem, p_hat, ident.stderr, prof)
    if notes:
        verdicts = {k: v + notes.get(k, "") for k, v in ident.verdicts.items()}
        ident = dataclasses.replace(ident, verdicts=verdicts)
    stderr = ident.stderr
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
        dof=dof,
        converged=status == "converged",
        starts=[
            {
                "init": transform.physical_and_slope(r.z_init)[0],
                "final": transform.physical_and_slope(r.z)[0],
                "loss": r.loss,
                "status": r.status,
                "iterations": r.iterations,
            }
            for r in results
        ],
        refits=refits,
        trajectories=trajs,
        misfit=fit_test,
        noise={
            noise_name(m): {
                "value": float(m.sigma[0]),
                "stderr": float(m.sigma[0] / np.sqrt(2 * len(m.values))),
                "n": len(m.values),
                "column": m.column,
                "experiment": m.experiment,
                "unit": row["unit"],  # of value and stderr: the column's
            }
            for m, row in zip(problem.measurements, rows, strict=True)
            if getattr(m, "sigma_fit", False)
        },
        downweighted=[
            {
                "label": row["label"],
                "unit": row["unit"],  # of data and model
                "time": float(row["times"][i]),
                "data": float(row["data"][i]),
                "model": float(row["model"][i]),
                "normalized": float(row["normalized"][i]),
                "weight": float(row["weight"][i]),
            }
            for row in rows
            if "weight" in row
            for i in np.flatnonzero(row["weight"] < DOWN_WEIGHTED)
        ],
        problem=problem,
        numerics=numerical_error(problem, p_hat, ident.covariance, stderr),
    )
