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
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..models.protocol import coordinate_unit
from ..solvers.integrate import simulate
from ..solvers.schemes import DEFAULT_SCHEME
from .compile_ahead import CompiledAhead


@dataclasses.dataclass(frozen=True)
class ExperimentError:
    """One experiment's step and its error at the fitted values."""

    name: str
    dt: float  # the step used, s
    err_est: float  # the run's step-doubling estimate (`unit`)
    unit: str  # of err_est: "m", "rad", "m or rad"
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


def halved(exp):
    """`exp` at exactly half the step it runs at (twice its steps)."""
    return dataclasses.replace(exp, dt=exp.t_end / (2 * exp.steps))


def _order(exp) -> int:
    return (exp.scheme or DEFAULT_SCHEME).order


@functools.lru_cache(maxsize=4)
def program(problem):
    """p (p,) -> ([normalised residuals (K_m,) of each measurement with every experiment
    at half its step], err_est (E,), step used (E,) s of each experiment's own run with
    its estimate): one jitted program per problem (measured on fit/prototype_lift.toml,
    cold: 0.8 s to compile, against 2.2 s for the same run, estimate and residuals as
    separate programs and eager operations), which starts compiling on a background
    thread when first asked for (`CompiledAhead`): `identify` asks at once, so it
    compiles while the fit runs."""
    half = dataclasses.replace(problem, experiments=tuple(map(halved, problem.experiments)))
    by_name = {e.name: e for e in half.experiments}

    def run(p):
        values = dict(zip(problem.names, p, strict=True))
        trajs = half.trajectories(p, every_step=False)
        z = [
            jnp.atleast_1d(m.residuals(by_name[m.experiment], trajs[m.experiment], values))
            for m in problem.measurements
        ]
        runs = [
            simulate(
                e.model,
                e.with_values(values),
                e.t_end,
                e.dt,
                scheme=e.scheme,
                estimate_error=True,
            )
            for e in problem.experiments
        ]
        return z, jnp.stack([r.err_est for r in runs]), jnp.stack([r.h for r in runs])

    return CompiledAhead(jax.jit(run), np.zeros(len(problem.free)))


def step_errors(problem, p) -> tuple[np.ndarray, np.ndarray]:
    """(err_est (E,) in each model's coordinate unit, step used (E,) s) of each
    experiment's run of `problem` at physical values p (p,)."""
    _, err, h = program(problem)(jnp.asarray(p, dtype=float))
    return np.asarray(err, dtype=float), np.asarray(h, dtype=float)


def numerical_error(problem, p_hat, covariance, stderr) -> NumericalError:
    """The step's error of the fit of `problem` at physical values p_hat (p,):
    covariance (p, p) the unscaled (J^T J)^-1 of `uncertainty.analyse` (NaN where not
    identifiable), stderr (p,) the reported standard errors."""
    p_hat = np.asarray(p_hat, dtype=float)
    z_h, J = (np.asarray(a, dtype=float) for a in problem.jacobian(p_hat))
    halves, err, h = program(problem)(jnp.asarray(p_hat))
    dz, start = np.zeros_like(z_h), 0
    worst = {e.name: (0.0, "") for e in problem.experiments}
    by_name = {e.name: e for e in problem.experiments}
    for m, z_half in zip(problem.measurements, halves, strict=True):
        order = _order(by_name[m.experiment])
        stop = start + z_half.size
        d = (np.asarray(z_half, dtype=float) - z_h[start:stop]) * 2**order / (2**order - 1)
        dz[start:stop] = d
        size = np.where(np.isnan(d), math.inf, np.abs(d))  # a failed run: no estimate
        largest = float(np.max(size, initial=0.0))
        if largest >= worst[m.experiment][0]:
            worst[m.experiment] = (largest, m.label)
        start = stop
    rows = [
        ExperimentError(
            e.name, float(dt), float(est), coordinate_unit(e.model), e.tol, *bad
        )
        for e, est, dt, bad in zip(problem.experiments, err, h, worst.values(), strict=True)
    ]
    cov = np.asarray(covariance, dtype=float)
    # the identified parameters' block alone: a parameter that is not identifiable
    # (NaN row and column) stays where it is and has no bias; its NaN column must not
    # make every other parameter's bias NaN too
    known = np.isfinite(np.diag(cov))
    block = cov[np.ix_(known, known)]
    bias = np.full(len(p_hat), np.nan)
    with np.errstate(over="ignore", invalid="ignore"):
        shift = block @ (J[:, known].T @ np.where(np.isfinite(dz), dz, 0.0))
        bias[known] = np.where(np.all(np.isfinite(block), axis=1), shift, np.nan)
        se = np.asarray(stderr, dtype=float)
        ratio = np.where((se > 0) & np.isfinite(se), bias / se, np.nan)
    names = problem.names
    return NumericalError(
        experiments=tuple(rows),
        bias={n: float(b) for n, b in zip(names, bias, strict=True)},
        bias_se={n: float(r) for n, r in zip(names, ratio, strict=True)},
    )
