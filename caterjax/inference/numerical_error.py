"""How far a fit's integration step moves what it found (docs/model.md 8.5, "The step's
error in a fit").

At the fitted values p, every experiment is run again at half its step. The change of
each normalised residual, extrapolated as Richardson's (the scheme's order q),

    dz = (z_{h/2} - z_h) 2^q / (2^q - 1)    (an estimate of z_exact - z_h, in sigmas),

is the step's error in each prediction in units of its sigma. To first order the fit
to the exact solution lies one Gauss-Newton step away, at p - Cov J^T dz (Cov =
(J^T J)^-1, J = dz/dp at p: the fit's own), so the step's bias in the parameters is

    bias = p_h - p_exact = Cov J^T dz,

reported in each parameter's units and in its standard errors. Each experiment's
`err_est` (m or rad) is the simulator's own step-doubling estimate of its run at p
(`simulate(..., estimate_error=True)`), the quantity an experiment's `tol` bounds, as
`caterjax simulate --tol` does.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..models.protocol import coordinate_unit
from ..solvers.integrate import simulate
from ..solvers.schemes import DEFAULT_SCHEME


@dataclasses.dataclass(frozen=True)
class ExperimentError:
    """One experiment's step and its error at the fitted values."""

    name: str
    dt: float  # the step used, s
    err_est: float  # the run's step-doubling estimate (`unit`)
    unit: str  # of err_est: "m", "rad", "m/rad"
    tol: float | None  # the experiment's tolerance on err_est, or None
    largest_z: float  # the largest |dz| of its measurements' points, in sigmas
    worst: str  # the label of the measurement that has it

    @property
    def met(self) -> bool:
        """err_est within tol (True without one)."""
        return self.tol is None or self.err_est <= self.tol


@dataclasses.dataclass(frozen=True)
class NumericalError:
    """The step's error of a fit: per experiment, and its bias in each parameter."""

    experiments: tuple  # ExperimentError, in the problem's order
    bias: dict  # parameter -> p_h - p_exact (its units); NaN where not identifiable
    bias_se: dict  # parameter -> bias / its standard error; NaN where that is undefined

    @property
    def met(self) -> bool:
        """Every experiment with a tolerance meets it."""
        return all(e.met for e in self.experiments)


def step_error(exp, values: dict) -> tuple[float, float]:
    """(err_est in the model's coordinate unit, step used in s) of experiment `exp`'s run
    with the free `values` (name -> physical value)."""
    traj = simulate(
        exp.model,
        exp.with_values(values),
        exp.t_end,
        exp.dt,
        scheme=exp.scheme,
        estimate_error=True,
    )
    return float(traj.err_est), float(traj.h)


def halved(exp):
    """`exp` at exactly half the step it runs at (twice its steps)."""
    return dataclasses.replace(exp, dt=exp.t_end / (2 * exp.steps))


def _order(exp) -> int:
    return (exp.scheme or DEFAULT_SCHEME).order


def numerical_error(problem, p_hat, covariance, stderr) -> NumericalError:
    """The step's error of the fit of `problem` at physical values p_hat (p,):
    covariance (p, p) the unscaled (J^T J)^-1 of `uncertainty.analyse` (NaN where not
    identifiable), stderr (p,) the reported standard errors."""
    p_hat = np.asarray(p_hat, dtype=float)
    values = dict(zip(problem.names, p_hat, strict=True))
    z_h, J = (np.asarray(a, dtype=float) for a in problem.jacobian(p_hat))
    half = dataclasses.replace(problem, experiments=tuple(map(halved, problem.experiments)))
    trajs = half.trajectories(p_hat, every_step=False)
    by_name = {e.name: e for e in half.experiments}
    dz, start = np.zeros_like(z_h), 0
    worst = {e.name: (0.0, "") for e in problem.experiments}
    for m in problem.measurements:
        exp = by_name[m.experiment]
        z_half = np.atleast_1d(np.asarray(m.residuals(exp, trajs[m.experiment], values)))
        stop = start + z_half.size
        gain = 2 ** _order(exp) / (2 ** _order(exp) - 1)
        d = (z_half - z_h[start:stop]) * gain
        dz[start:stop] = d
        size = np.where(np.isnan(d), math.inf, np.abs(d))  # a failed run: no estimate
        largest = float(np.max(size, initial=0.0))
        if largest >= worst[m.experiment][0]:
            worst[m.experiment] = (largest, m.label)
        start = stop
    rows = []
    for exp in problem.experiments:
        err, h = step_error(exp, values)
        largest, label = worst[exp.name]
        unit = coordinate_unit(exp.model)
        rows.append(ExperimentError(exp.name, h, err, unit, exp.tol, largest, label))
    cov = np.asarray(covariance, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        bias = cov @ (J.T @ np.where(np.isfinite(dz), dz, 0.0))
        bias = np.where(np.all(np.isfinite(cov), axis=1), bias, np.nan)  # not identified
        se = np.asarray(stderr, dtype=float)
        ratio = np.where((se > 0) & np.isfinite(se), bias / se, np.nan)
    names = problem.names
    return NumericalError(
        experiments=tuple(rows),
        bias={n: float(b) for n, b in zip(names, bias, strict=True)},
        bias_se={n: float(r) for n, r in zip(names, ratio, strict=True)},
    )
