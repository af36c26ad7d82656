"""The fitting engine: weighted least squares over any named free parameters.

    loss(theta) = 1/2 sum_k r_k(theta)^2,   r_k = (model_k(theta) - data_k) / sigma_k

over any mix of measurements from several experiments that share parameters. Free
parameters live in an unconstrained space z: bounds and positivity are transforms
(log for a one-sided bound, a scaled logistic for two). Gradients come from forward-mode
sensitivities (jacfwd of the residual vector, a handful of parameters), wired into a
custom VJP so optax's L-BFGS (default) or Adam can use them. All starts of a multi-start
run are vmapped into one compiled program, advanced in chunks so progress is shown.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .errors import InputError
from .measurements import EventTime
from .params import NONNEG, NONPOS, POSITIVE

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
            r, reached = self._residuals_and_reached(y)
            return r, (r, reached)

        def run(p):
            J, (r, reached) = jax.jacfwd(both, has_aux=True)(p)
            trajs = self.trajectories(p)
            J = jnp.where(jnp.isfinite(J), J, 0.0)
            return r, J, reached, trajs, self._predictions(trajs)

        return jax.jit(run)

    def jacobian(self, p):
        """(residuals (M,), d residuals / d p (M, p)) by forward mode."""
        r, J, *_ = self.evaluate(jnp.asarray(p))
        return r, J


def _value_and_jacobian(fn, x):
    """(fn(x), jacfwd(fn)(x)) in one forward-mode pass; non-finite entries -> 0."""

    def both(y):
        r = fn(y)
        return r, r

    J, r = jax.jacfwd(both, has_aux=True)(x)
    return r, jnp.where(jnp.isfinite(J), J, 0.0)


def least_squares_loss(residual_fn):
    """loss(z, aux) = 1/2 |r(z, aux)|^2, its z-gradient J^T r from forward mode.

    aux carries per-start constants (for example a profiled parameter's fixed value);
    it is not differentiated.
    """

    @jax.custom_vjp
    def loss(z, aux):
        r = residual_fn(z, aux)
        return 0.5 * jnp.sum(r * r)

    def fwd(z, aux):
        r, J = _value_and_jacobian(lambda x: residual_fn(x, aux), z)
        return 0.5 * jnp.sum(r * r), (J, r, aux)

    def bwd(res, g):
        J, r, aux = res
        return (g * (J.T @ r), jnp.zeros_like(aux))

    loss.defvjp(fwd, bwd)
    return loss


@dataclasses.dataclass(frozen=True)
class Settings:
    """Optimiser settings (recipe section [fit])."""

    optimizer: str = "lbfgs"  # or "adam"
    learning_rate: float = 0.05  # Adam only, in z units
    starts: int = 4
    seed: int = 0
    max_iter: int = 200
    chunk: int = 10  # iterations per compiled call (progress granularity)
    gtol: float = 1e-6  # stop when |grad loss| in z < gtol
    ftol: float = 1e-10  # ... or when the loss changed by < ftol (relative) over a chunk
    progress: bool = True
    profile: bool = True  # profile-likelihood intervals after the fit


@dataclasses.dataclass(frozen=True)
class StartResult:
    z_init: np.ndarray  # (p,) unconstrained starting values
    z: np.ndarray  # (p,) final unconstrained values
    loss: float
    grad_norm: float
    status: str  # "converged", "max_iter" or "failed: ..."
    iterations: int


def start_points(transform: Transform, settings: Settings) -> np.ndarray:
    """(S, p) unconstrained starts: the given init first, then seeded random draws.

    Two-sided bounds: uniform between them; one-sided: log-uniform within a factor 4 of
    init; unbounded: init +- 2 |init|. Deterministic for a given seed.
    """
    rng = np.random.default_rng(settings.seed)
    z0 = transform.to_unconstrained([f.init for f in transform.free])
    rows = [z0]
    for _ in range(settings.starts - 1):
        z = np.where(
            transform.has_lo & transform.has_hi,
            rng.uniform(-2.5, 2.5, z0.shape),
            np.where(
                transform.has_lo | transform.has_hi,
                z0 + rng.uniform(-math.log(4), math.log(4), z0.shape),
                z0 + rng.uniform(-2, 2, z0.shape),
            ),
        )
        rows.append(z)
    return np.stack(rows)


def _optimizer(settings: Settings):
    if settings.optimizer == "lbfgs":
        return optax.lbfgs()
    if settings.optimizer == "adam":
        return optax.adam(settings.learning_rate)
    raise InputError(
        f"fit.optimizer = {settings.optimizer!r} is not allowed: choose lbfgs or adam"
    )


def _chunk_runner(loss_with_aux, opt, settings: Settings):
    """A jitted, vmapped function advancing every start by `settings.chunk` iterations."""
    lbfgs = settings.optimizer == "lbfgs"

    def iterate(carry, aux):
        z, state, frozen = carry

        def loss(x):
            return loss_with_aux(x, aux)

        if lbfgs:
            value_and_grad = optax.value_and_grad_from_state(loss)
            value, grad = value_and_grad(z, state=state)
            updates, new_state = opt.update(
                grad, state, z, value=value, grad=grad, value_fn=loss
            )
        else:
            value, grad = jax.value_and_grad(loss)(z)
            updates, new_state = opt.update(grad, state, z)
        new_z = optax.apply_updates(z, updates)
        stay = frozen | ~jnp.all(jnp.isfinite(new_z))
        z = jnp.where(stay, z, new_z)
        state = jax.tree.map(lambda a, b: jnp.where(stay, a, b), state, new_state)
        return (z, state, frozen), None

    def run(z, state, frozen, aux):
        steps = jnp.broadcast_to(aux, (settings.chunk, *aux.shape))
        (z, state, _), _ = jax.lax.scan(iterate, (z, state, frozen), steps)
        if lbfgs:
            # the line search keeps value and gradient at the accepted point: reusing
            # them keeps one copy fewer of the simulation in the compiled program
            value = optax.tree_utils.tree_get(state, "value")
            grad = optax.tree_utils.tree_get(state, "grad")
        else:
            value, grad = jax.value_and_grad(loss_with_aux)(z, aux)
        return z, state, value, jnp.linalg.norm(grad)

    return jax.jit(jax.vmap(run)), jax.jit(jax.vmap(opt.init))


def minimize(residual_fn, z_starts, settings: Settings, aux=None, label="fit"):
    """Minimise 1/2 |residual_fn(z, aux)|^2 from each row of z_starts (S, p).

    aux: (S, k) per-start constants (default none). Returns one StartResult per start.
    A start whose loss becomes non-finite is marked failed and frozen; it never stops
    the others.
    """
    loss = least_squares_loss(residual_fn)
    opt = _optimizer(settings)
    run, init = _chunk_runner(loss, opt, settings)
    z = jnp.asarray(z_starts)
    aux = jnp.zeros((len(z), 0)) if aux is None else jnp.asarray(aux)
    state = init(z)
    n = len(z_starts)
    status = np.array([""] * n, dtype=object)
    last = np.full(n, np.inf)
    iterations = np.zeros(n, dtype=int)
    t0 = time.perf_counter()
    value, gnorm = np.full(n, np.nan), np.full(n, np.nan)
    for done_iter in range(
        settings.chunk, settings.max_iter + settings.chunk, settings.chunk
    ):
        frozen = jnp.asarray(status != "")
        z, state, value, gnorm = run(z, state, frozen, aux)
        value, gnorm = np.asarray(value), np.asarray(gnorm)
        for s in range(n):
            if status[s]:
                continue
            iterations[s] = done_iter
            if not (np.isfinite(value[s]) and np.all(np.isfinite(np.asarray(z[s])))):
                status[s] = "failed: non-finite loss"
            elif (
                gnorm[s] < settings.gtol
                or value[s] < 1e-24
                or abs(last[s] - value[s]) <= settings.ftol * max(abs(value[s]), 1e-300)
            ):
                status[s] = "converged"
            last[s] = value[s]
        if settings.progress:
            alive = [
                v for v, st in zip(value, status, strict=True) if not st.startswith("f")
            ]
            best = min(alive) if alive else float("nan")
            running = int(np.sum(status == ""))
            print(
                f"  {label}: iter {done_iter:4d}  best loss {best:.6g}"
                f"  running {running}/{n}  ({time.perf_counter() - t0:.1f} s)",
                file=sys.stderr,
            )
        if np.all(status != ""):
            break
    status[status == ""] = "max_iter"
    z0 = np.asarray(z_starts)
    return [
        StartResult(
            z0[s],
            np.asarray(z[s]),
            float(value[s]),
            float(gnorm[s]),
            status[s],
            int(iterations[s]),
        )
        for s in range(n)
    ]


def best_start(results):
    """The lowest finite loss, preferring starts that did not stall; InputError if every
    start failed."""
    good = [
        r for r in results if not r.status.startswith("failed") and math.isfinite(r.loss)
    ]
    fitted = [r for r in good if not r.status.startswith("stalled")]
    good = fitted or good
    if not good:
        raise InputError(
            "every start of the fit failed (non-finite loss); check the recipe"
        )
    return min(good, key=lambda r: r.loss)
