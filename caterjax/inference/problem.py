"""The fitting engine: weighted least squares over any named free parameters.

    loss(theta) = 1/2 sum_k r_k(theta)^2,   r_k = (model_k(theta) - data_k) / sigma_k

over any mix of measurements from several experiments that share parameters. Free
parameters live in an unconstrained space z: bounds and positivity are transforms
(log for a one-sided bound, a scaled logistic for two). The optimiser loop is in
`caterjax.optimizer`.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from ..models.parameters import NONNEG, NONPOS, POSITIVE
from .measurements import EventTime

# A residual that is not finite (a diverged run) is replaced by this many sigmas, with
# zero sensitivity, so a line search backs off instead of propagating NaN.
NONFINITE_RESIDUAL = 1e6


@dataclasses.dataclass(frozen=True)
class FreeParameter:
    """A fitted parameter: its name, starting value and bounds (same units)."""

    name: str
    init: float
    lower: float = -math.inf
    upper: float = math.inf

    def check(self, where: str = "free") -> None:
        lo, hi, x0 = self.lower, self.upper, self.init
        if not math.isfinite(x0):
            raise InputError(
                f"{where}.{self.name}.init = {x0!r} is not allowed: finite only"
            )
        if not lo < hi:
            raise InputError(
                f"{where}.{self.name}: lower = {lo!r} and upper = {hi!r} are reversed or"
                " equal; allowed: lower < upper"
            )
        if not lo < x0 < hi:
            raise InputError(
                f"{where}.{self.name}.init = {x0!r} is not allowed: it must lie strictly"
                f" between lower = {lo!r} and upper = {hi!r}"
            )


def default_bounds(params_type, name: str) -> tuple[float, float]:
    """Bounds implied by a parameter's allowed range: > 0 or >= 0 -> (0, inf), etc."""
    allowed = params_type.info(name)["allowed"]
    if allowed in (POSITIVE, NONNEG):
        return 0.0, math.inf
    if allowed == NONPOS:
        return -math.inf, 0.0
    return -math.inf, math.inf


class Transform:
    """Maps unconstrained z (p,) to physical values (p,) and back, per parameter."""

    def __init__(self, free: tuple[FreeParameter, ...]):
        self.free = free
        self.lower = np.array([f.lower for f in free])
        self.upper = np.array([f.upper for f in free])
        self.scale = np.array([max(abs(f.init), 1e-12) for f in free])
        self.has_lo = np.isfinite(self.lower)
        self.has_hi = np.isfinite(self.upper)

    def to_physical(self, z):
        lo = np.where(self.has_lo, self.lower, 0.0)
        hi = np.where(self.has_hi, self.upper, 0.0)
        both = lo + (hi - lo) * jax.nn.sigmoid(z)
        above = lo + self.scale * jnp.exp(z)
        below = hi - self.scale * jnp.exp(z)
        free = self.scale * z
        return jnp.where(
            self.has_lo & self.has_hi,
            both,
            jnp.where(self.has_lo, above, jnp.where(self.has_hi, below, free)),
        )

    def to_unconstrained(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        lo = np.where(self.has_lo, self.lower, 0.0)
        hi = np.where(self.has_hi, self.upper, 1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = (p - lo) / (hi - lo)
            both = np.log(u) - np.log1p(-u)
            above = np.log((p - lo) / self.scale)
            below = np.log((hi - p) / self.scale)
        free = p / self.scale
        return np.where(
            self.has_lo & self.has_hi,
            both,
            np.where(self.has_lo, above, np.where(self.has_hi, below, free)),
        )


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """Experiments, the measurements on them, and the free parameters."""

    experiments: tuple
    measurements: tuple
    free: tuple

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.free)

    def validate(self) -> None:
        if not self.free:
            raise InputError("no free parameters: name at least one to fit")
        if not self.measurements:
            raise InputError("no measurements: give at least one to fit to")
        by_name = {e.name: e for e in self.experiments}
        for f in self.free:
            f.check()
            if not any(f.name in e.params.names() for e in self.experiments):
                raise InputError(
                    f"free parameter {f.name!r} belongs to none of the experiments' models"
                )
        for m in self.measurements:
            if m.experiment not in by_name:
                raise InputError(
                    f"{m.label}: experiment = {m.experiment!r} is not defined; allowed:"
                    f" {', '.join(by_name)}"
                )
            m.validate(by_name[m.experiment])

    def trajectories(self, p):
        """Physical free values (p,) -> {experiment name: Trajectory}."""
        values = dict(zip(self.names, p, strict=True))
        return {e.name: e.run(values) for e in self.experiments}

    @property
    def events(self) -> tuple:
        """The EventTime measurements, in order (their `reached` flags follow it)."""
        return tuple(m for m in self.measurements if isinstance(m, EventTime))

    def _predictions(self, trajs):
        by_name = {e.name: e for e in self.experiments}
        return [
            m.predict(by_name[m.experiment], trajs[m.experiment]) for m in self.measurements
        ]

    def _residuals_and_reached(self, p):
        trajs = self.trajectories(p)
        by_name = {e.name: e for e in self.experiments}
        parts = [
            m.residuals(by_name[m.experiment], trajs[m.experiment])
            for m in self.measurements
        ]
        r = jnp.concatenate([jnp.atleast_1d(x) for x in parts])
        reached = [
            m.crossing(by_name[m.experiment], trajs[m.experiment])[1] for m in self.events
        ]
        return (
            jnp.where(jnp.isfinite(r), r, NONFINITE_RESIDUAL),
            jnp.asarray(reached, dtype=bool).reshape(len(reached)),
            trajs,
        )

    def residuals(self, p):
        """Weighted residual vector (M,) at physical free values p (p,)."""
        return self._residuals_and_reached(p)[0]

    @functools.cached_property
    def evaluate(self):
        """Jitted p (p,) -> (residuals (M,), Jacobian (M, p), reached (n_events,),
        {experiment: Trajectory}, [model prediction of each measurement]).

        One compiled forward-mode program serves the analysis after a fit (stall check,
        Gauss-Newton, one-parameter profiles, residual table), instead of one each.
        """

        def both(y):
            r, reached, trajs = self._residuals_and_reached(y)
            return r, (r, reached, trajs)

        def run(p):
            # the trajectories come out of the same forward-mode pass, not a second run
            J, (r, reached, trajs) = jax.jacfwd(both, has_aux=True)(p)
            J = jnp.where(jnp.isfinite(J), J, 0.0)
            return r, J, reached, trajs, self._predictions(trajs)

        return jax.jit(run)

    def jacobian(self, p):
        """(residuals (M,), d residuals / d p (M, p)) by forward mode."""
        r, J, *_ = self.evaluate(jnp.asarray(p))
        return r, J
