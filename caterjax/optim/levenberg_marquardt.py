"""Multi-start Levenberg–Marquardt for least squares, 1/2 |r(z, aux)|^2 over
unconstrained z.

Each iteration solves (J^T J + lambda D) dz = -J^T r (D: diag(J^T J), Marquardt's
scaling, floored), capped at MAX_STEP per parameter in z, for the few parameters of a
fit, with the residual vector and its
forward-mode Jacobian (jacfwd, one pass) at the trial point; the step is accepted when
the loss fell, and lambda follows Nielsen's update (shrink by max(1/3, 1 - (2 rho - 1)^3)
on acceptance, grow by nu = 2, 4, 8, ... on rejection). The Jacobian computed at an
accepted trial point serves the next step, so one iteration costs one forward-mode
evaluation.

All starts run vmapped in one compiled program; it advances every start by up to
`settings.chunk` iterations per call (a while loop that ends early once no start is
running), so progress is reported between calls. Stopping rules are applied per start
and per iteration: "converged" when |J^T r| < gtol, the loss is below `PERFECT`, an
accepted step reduced the loss by <= ftol (relative, both actual and predicted), or the
step is below XTOL relative to z; "failed: non-finite loss" when the loss at the start
is not finite (a non-finite trial point is only a rejected step); "max_iter" when
max_iter iterations were taken. Between calls a start is "abandoned" when it is far
above a converged start (loss more than max(ABANDON_GAP, ABANDON_REL x best) above
it; the loss is chi^2 / 2) and, at the pace of its last chunk, it could not draw level
with it within its remaining iterations (nor within 1 / ABANDON_RATE chunks): on the
synthetic crawl trace such starts sat at 400x the best loss for 100-200 iterations.
Stopped starts are frozen.

The compiled runner is cached per residual function, so repeated calls with the same
function and batch shape (the profile's steps) compile once.
"""

from __future__ import annotations

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

PERFECT = 1e-24  # a loss below this is an exact fit
XTOL = 1e-10  # step size, relative to |z| (+ XTOL), at which a start has converged
LAMBDA0 = 1e-3  # initial damping, relative to diag(J^T J)
LAMBDA_MAX = 1e16  # damping past this: no step reduces the loss, stop
MAX_STEP = 1.0  # largest step per parameter in z (a logistic z of +-1: 27-73 % of range)
ABANDON_GAP = 50.0  # loss (chi^2 / 2) above the best converged start ...
ABANDON_REL = 0.5  # ... or this fraction of it, whichever is larger, ...
ABANDON_RATE = 0.01  # ... closing less than this fraction of the gap per chunk (or less
# than the gap over its remaining chunks): abandon


def value_and_jacobian(fn, x):
    """(fn(x), jacfwd(fn)(x)) in one forward-mode pass; non-finite entries -> 0."""

    def both(y):
        r = fn(y)
        return r, r

    J, r = jax.jacfwd(both, has_aux=True)(x)
    return r, jnp.where(jnp.isfinite(J), J, 0.0)


def _init_state(z):
    # numpy: eager jnp calls would each compile a small program
    n, p = z.shape
    return {
        "z": z,
        "f": np.full((n,), np.inf, z.dtype),
        "g": np.zeros((n, p), z.dtype),
        "A": np.zeros((n, p, p), z.dtype),
        "lam": np.full((n,), LAMBDA0, z.dtype),
        "nu": np.full((n,), 2.0, z.dtype),
        "it": np.zeros((n,), np.int32),
        "evaluated": np.zeros((n,), bool),
        "done": np.zeros((n,), bool),
        "failed": np.zeros((n,), bool),
    }


def _active(s, max_iter):
    return ~s["done"] & ~s["failed"] & (~s["evaluated"] | (s["it"] < max_iter))


def _step(residual_fn, s, aux, max_iter, ftol, gtol):
    """One Levenberg–Marquardt iteration of one start (the first call only evaluates)."""
    z, f, g, A, lam, nu = s["z"], s["f"], s["g"], s["A"], s["lam"], s["nu"]
    evaluated = s["evaluated"]
    d = jnp.diagonal(A)
    D = jnp.maximum(d, 1e-12 * jnp.max(d))
    D = jnp.where(D > 0, D, 1.0)
    dz = jnp.linalg.solve(A + lam * jnp.diag(D), -g)
    dz = jnp.where(evaluated & jnp.all(jnp.isfinite(dz)), dz, 0.0)
    # a trust bound in z: one near-Gauss-Newton step along a weakly sensitive direction
    # would otherwise jump deep into a bound's saturated logistic (J ~ 0 there), where
    # the start stalls (fit/synthetic_lift_thermal.toml: M_max stuck at its bound)
    dz = dz * jnp.minimum(1.0, MAX_STEP / jnp.maximum(jnp.max(jnp.abs(dz)), 1e-300))
    zt = z + dz
    rt, Jt = value_and_jacobian(lambda x: residual_fn(x, aux), zt)
    ft = 0.5 * jnp.sum(rt * rt)
    finite = jnp.isfinite(ft) & jnp.all(jnp.isfinite(rt))
    gt, At = Jt.T @ rt, Jt.T @ Jt
    predicted = -jnp.dot(g, dz) - 0.5 * jnp.dot(dz, A @ dz)  # of the quadratic model
    actual = f - ft
    accept = evaluated & finite & (actual > 0) & (predicted > 0)
    rho = actual / jnp.where(predicted > 0, predicted, 1.0)
    take = accept | ~evaluated  # the first evaluation is always kept
    new_lam = jnp.where(accept, lam * jnp.maximum(1 / 3, 1 - (2 * rho - 1) ** 3), lam * nu)
    new = {
        "z": jnp.where(take, zt, z),
        "f": jnp.where(take, ft, f),
        "g": jnp.where(take, gt, g),
        "A": jnp.where(take, At, A),
        "lam": jnp.where(evaluated, new_lam, lam),
        "nu": jnp.where(accept | ~evaluated, 2.0, 2 * nu),
        "it": s["it"] + evaluated.astype(jnp.int32),
        "evaluated": jnp.ones_like(evaluated),
    }
    failed = ~evaluated & ~finite
    scale = jnp.maximum(f, 1e-300)
    converged = (
        (jnp.linalg.norm(new["g"]) < gtol)
        | (new["f"] < PERFECT)
        | (accept & (actual <= ftol * scale) & (predicted <= ftol * scale))
        | (evaluated & (jnp.linalg.norm(dz) <= XTOL * (jnp.linalg.norm(z) + XTOL)))
        | (new["lam"] > LAMBDA_MAX)
    )
    new["failed"] = s["failed"] | failed
    new["done"] = s["done"] | (converged & ~failed)
    active = _active(s, max_iter)
    return jax.tree.map(lambda a, b: jnp.where(active, a, b), new, s)


@functools.lru_cache(maxsize=32)
def runner(residual_fn, chunk: int):
    """Jitted (state, aux, max_iter, ftol, gtol) -> state after up to `chunk` iterations
    of every running start."""
    step = jax.vmap(functools.partial(_step, residual_fn), in_axes=(0, 0, None, None, None))

    def run(state, aux, max_iter, ftol, gtol):
        def cond(carry):
            k, s = carry
            return (k < chunk) & jnp.any(_active(s, max_iter))

        def body(carry):
            k, s = carry
            return k + 1, step(s, aux, max_iter, ftol, gtol)

        return jax.lax.while_loop(cond, body, (0, state))[1]

    return jax.jit(run)


def far_behind(loss, last, converged, running, chunks_left):
    """(S,) bool: running starts to abandon (module doc); loss and last (S,) are the
    losses after this chunk and the previous one (inf before the first); chunks_left
    (S,): calls each start has left before max_iter."""
    if not converged.any():
        return np.zeros_like(running)
    best = float(loss[converged].min())
    gap = loss - best
    horizon = np.minimum(np.maximum(chunks_left, 1), 1 / ABANDON_RATE)
    return (
        running
        & (gap > max(ABANDON_GAP, ABANDON_REL * abs(best)))
        & ((last - loss) * horizon < gap)
    )


def minimize(residual_fn, z_starts, settings, aux=None, label="fit", batch=None):
    """Levenberg–Marquardt from each row of z_starts (S, p); aux (S, k) per-start
    constants. `batch`: pad the starts to this many rows (copies of the first, stopped
    from the outset) so that calls with different S share one compiled program.
    Returns one engine `StartResult` per start."""
    from .engine import Iteration, StartResult

    z0 = np.asarray(z_starts, dtype=float)
    n = len(z0)
    aux = np.zeros((n, 0)) if aux is None else np.asarray(aux, dtype=float)
    rows = max(n, batch or 0)
    pad = rows - n
    z = np.concatenate([z0, np.repeat(z0[:1], pad, 0)])
    aux_all = jnp.asarray(np.concatenate([aux, np.repeat(aux[:1], pad, 0)]))
    state = _init_state(z)
    state["done"] = np.arange(rows) >= n
    run = runner(residual_fn, settings.chunk)
    t0 = time.perf_counter()
    max_iter = int(settings.max_iter)
    abandoned = np.zeros(n, bool)
    last = np.full(n, np.inf)
    for _ in range(max_iter + 2):  # each call takes >= 1 iteration of a running start
        state = run(state, aux_all, max_iter, settings.ftol, settings.gtol)
        s = {k: np.asarray(v)[:n] for k, v in state.items()}
        running = ~s["done"] & ~s["failed"] & (s["it"] < max_iter)
        left = (max_iter - s["it"]) / settings.chunk
        drop = far_behind(s["f"], last, s["done"] & ~abandoned, running, left)
        if drop.any():
            abandoned |= drop
            running &= ~drop
            state["done"] = np.asarray(state["done"]) | np.pad(drop, (0, pad))
        last = s["f"]
        if settings.progress:
            alive = s["f"][~s["failed"]]
            settings.progress(
                Iteration(
                    label,
                    int(s["it"].max()),
                    float(alive.min()) if alive.size else float("nan"),
                    int(running.sum()),
                    n,
                    time.perf_counter() - t0,
                )
            )
        if not running.any():
            break
    results = []
    for i in range(n):
        if s["failed"][i]:
            status = "failed: non-finite loss"
        elif abandoned[i]:
            status = "abandoned: far above the best"
        elif s["done"][i]:
            status = "converged"
        else:
            status = "max_iter"
        results.append(
            StartResult(
                z0[i],
                s["z"][i],
                float(s["f"][i]),
                float(np.linalg.norm(s["g"][i])),
                status,
                int(s["it"][i]),
            )
        )
    return results
