"""Multi-start Levenberg–Marquardt for least squares, 1/2 |r(z, aux)|^2 over
unconstrained z.

Each iteration solves (J^T J + lambda D) dz = -J^T r (D: diag(J^T J), Marquardt's
scaling, floored), capped at MAX_STEP per parameter in z, for the few parameters of a
fit, with the residual vector and its forward-mode Jacobian (one pass) at the trial
point; the step is accepted when the loss fell, and lambda follows Nielsen's update
(shrink by max(1/3, 1 - (2 rho - 1)^3) on acceptance, grow by nu = 2, 4, 8, ... on
rejection). The Jacobian computed at an accepted trial point serves the next step, so
one iteration costs one forward-mode evaluation.

The iterations run on the host (numpy: a p x p solve per start) around one compiled,
vmapped program that evaluates every start's residuals and Jacobian: `evaluator`, or the
caller's own (a fit's `Problem.fit_jacobian`, whose program the analysis reuses).
Measured (2026-12-17, fit/prototype_lift.toml, 2 cores, cold): the earlier while-loop
program with the step inside compiled in 3.65 s, the vmapped Jacobian alone in 2.16 s;
the host's step costs ~0.6 ms per iteration (8 starts, 602 residuals, 4 parameters).
Stopping rules are applied per start and per iteration: "converged" when |J^T r| < gtol,
the loss is below `PERFECT`, a step (taken or not) changed the loss by <= ftol
(relative, both actual and predicted: MINPACK's test), or the step is below XTOL
relative to z; "failed: non-finite loss" when the loss at the start is not finite (a
non-finite trial point is only a rejected step); "max_iter" when max_iter iterations
were taken. Progress is reported every `settings.chunk` iterations, and then a start is
"abandoned" when it is far above a converged start (loss more than max(ABANDON_GAP,
ABANDON_REL x best) above it; the loss is chi^2 / 2) and, at the pace of its last chunk,
it could not draw level with it within its remaining iterations (nor within 1 /
ABANDON_RATE chunks): on the synthetic crawl trace such starts sat at 400x the best loss
for 100-200 iterations. Stopped starts are frozen.

The compiled evaluator is cached per residual function, so repeated calls with the
same function and batch shape (the profile's steps) compile once.
"""

from __future__ import annotations

import contextlib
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
    n, p = z.shape
    return {
        "z": z,
        "f": np.full((n,), np.inf),
        "g": np.zeros((n, p)),
        "A": np.zeros((n, p, p)),
        "lam": np.full((n,), LAMBDA0),
        "nu": np.full((n,), 2.0),
        "it": np.zeros((n,), np.int64),
        "evaluated": np.zeros((n,), bool),
        "done": np.zeros((n,), bool),
        "failed": np.zeros((n,), bool),
    }


def _active(s, max_iter):
    return ~s["done"] & ~s["failed"] & (~s["evaluated"] | (s["it"] < max_iter))


def _solve(M, b):
    """(S, p) solutions of the (S, p, p) systems M x = b; a singular or non-finite row
    gives NaN (its step is then not taken)."""
    try:
        return np.linalg.solve(M, b[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.full_like(b, np.nan)
        for i in range(len(b)):
            with contextlib.suppress(np.linalg.LinAlgError):
                out[i] = np.linalg.solve(M[i], b[i])
        return out


def _step(evaluate, s, max_iter, ftol, gtol):
    """One Levenberg–Marquardt iteration of every start (S rows, numpy); a start's
    first call only evaluates. evaluate(z (S, p)) -> (r (S, M), J (S, M, p))."""
    z, f, g, A, lam, nu = s["z"], s["f"], s["g"], s["A"], s["lam"], s["nu"]
    evaluated = s["evaluated"]
    d = np.diagonal(A, axis1=1, axis2=2)
    D = np.maximum(d, 1e-12 * np.max(d, axis=1, keepdims=True))
    D = np.where(D > 0, D, 1.0)
    with np.errstate(all="ignore"):
        dz = _solve(A + (lam[:, None] * D)[:, :, None] * np.eye(len(D[0])), -g)
        ok = evaluated & np.all(np.isfinite(dz), axis=1)
        dz = np.where(ok[:, None], dz, 0.0)
        # a trust bound in z: one near-Gauss-Newton step along a weakly sensitive
        # direction would otherwise jump deep into a bound's saturated logistic (J ~ 0
        # there), where the start stalls (fit/synthetic_lift_thermal.toml: M_max stuck
        # at its bound)
        big = np.maximum(np.max(np.abs(dz), axis=1, keepdims=True), 1e-300)
        dz = dz * np.minimum(1.0, MAX_STEP / big)
        zt = z + dz
        rt, Jt = (np.asarray(a, dtype=float) for a in evaluate(zt))
        ft = 0.5 * np.sum(rt * rt, axis=1)
        finite = np.isfinite(ft) & np.all(np.isfinite(rt), axis=1)
        # einsum, not BLAS's matmul: for 2e6 residuals (a 1e6-sample trace, 6 rows)
        # matmul took 0.2 s against 0.6-1.3 s, but its other summation order moved a
        # far start's path (abandoned after 89 iterations instead of 49) and the fit
        # took longer (2026-12-25)
        gt = np.einsum("smp,sm->sp", Jt, rt)
        At = np.einsum("smp,smq->spq", Jt, Jt)
        # of the quadratic model
        predicted = -np.sum(g * dz, axis=1) - 0.5 * np.einsum("sp,spq,sq->s", dz, A, dz)
        actual = f - ft
        accept = evaluated & finite & (actual > 0) & (predicted > 0)
        rho = actual / np.where(predicted > 0, predicted, 1.0)
        take = accept | ~evaluated  # the first evaluation is always kept
        shrink = np.maximum(1 / 3, 1 - (2 * rho - 1) ** 3)
        new_lam = np.where(accept, lam * shrink, lam * nu)
    new = {
        "z": np.where(take[:, None], zt, z),
        "f": np.where(take, ft, f),
        "g": np.where(take[:, None], gt, g),
        "A": np.where(take[:, None, None], At, A),
        "lam": np.where(evaluated, new_lam, lam),
        "nu": np.where(accept | ~evaluated, 2.0, 2 * nu),
        "it": s["it"] + evaluated,
        "evaluated": np.ones_like(evaluated),
    }
    failed = ~evaluated & ~finite
    scale = np.maximum(f, 1e-300)
    with np.errstate(all="ignore"):
        converged = (
            (np.linalg.norm(new["g"], axis=1) < gtol)
            | (new["f"] < PERFECT)
            # MINPACK's test, taken or not: at the rounding floor a step's change is
            # noise, and requiring it accepted left starts raising lambda to XTOL
            | (
                evaluated
                & finite
                & (abs(actual) <= ftol * scale)
                & (predicted <= ftol * scale)
            )
            | (
                evaluated
                & (np.linalg.norm(dz, axis=1) <= XTOL * (np.linalg.norm(z, axis=1) + XTOL))
            )
            | (new["lam"] > LAMBDA_MAX)
        )
    new["failed"] = s["failed"] | failed
    new["done"] = s["done"] | (converged & ~failed)
    active = _active(s, max_iter)
    return {
        k: np.where(active.reshape(-1, *[1] * (v.ndim - 1)), v, s[k])
        for k, v in new.items()
    }


@functools.lru_cache(maxsize=32)
def evaluator(residual_fn):
    """Jitted (z (S, p), aux (S, k)) -> (r (S, M), J (S, M, p)): every start's residuals
    and their forward-mode Jacobian, vmapped: the one compiled program of a fit."""
    return jax.jit(
        jax.vmap(lambda z, aux: value_and_jacobian(lambda x: residual_fn(x, aux), z))
    )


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


def minimize(
    residual_fn, z_starts, settings, aux=None, label="fit", batch=None, evaluate=None
):
    """Levenberg–Marquardt from each row of z_starts (S, p); aux (S, k) per-start
    constants. `batch`: pad the starts to this many rows (copies of the first, stopped
    from the outset) so that calls with different S share one compiled program.
    `evaluate(z (rows, p), aux (rows, k)) -> (r (rows, M), J (rows, M, p))`: the
    residuals and their z-Jacobian, if the caller has its own program for them
    (default: `evaluator(residual_fn)`). Returns one engine `StartResult` per start."""
    from .engine import Iteration, StartResult

    z0 = np.asarray(z_starts, dtype=float)
    n = len(z0)
    aux = np.zeros((n, 0)) if aux is None else np.asarray(aux, dtype=float)
    rows = max(n, batch or 0)
    pad = rows - n
    z = np.concatenate([z0, np.repeat(z0[:1], pad, 0)])
    aux_all = np.concatenate([aux, np.repeat(aux[:1], pad, 0)])
    state = _init_state(z)
    state["done"] = np.arange(rows) >= n
    evaluate = evaluate or evaluator(residual_fn)

    t0 = time.perf_counter()
    max_iter = int(settings.max_iter)
    abandoned = np.zeros(n, bool)
    last = np.full(n, np.inf)
    for _ in range(max_iter + 2):  # each chunk takes >= 1 iteration of a running start
        for _ in range(settings.chunk):
            if not _active(state, max_iter).any():
                break
            state = _step(
                lambda zt: evaluate(zt, aux_all),
                state,
                max_iter,
                settings.ftol,
                settings.gtol,
            )
        s = {k: v[:n] for k, v in state.items()}
        running = ~s["done"] & ~s["failed"] & (s["it"] < max_iter)
        left = (max_iter - s["it"]) / settings.chunk
        drop = far_behind(s["f"], last, s["done"] & ~abandoned, running, left)
        if drop.any():
            abandoned |= drop
            running &= ~drop
            state["done"] = state["done"] | np.pad(drop, (0, pad))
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
