"""The one integrator entry point: `simulate`.

Scheme: the IMEX Runge-Kutta method ARS(2,2,2) of Ascher, Ruuth & Spiteri (1997), a
second-order pair whose implicit half is L-stable and stiffly accurate. The stiff,
velocity-only part of each model (crawl: the regularised friction, slope mu_on g / v_s
~ 1e4 1/s; lift: rolling and floor damping) is implicit and solved per coordinate
(a scalar monotone Newton, or closed form); springs, moments, coordinates and
temperatures are explicit. L-stability makes an anchored segment settle on the correct
quasi-static slip however large the step, which operator splitting does not; see
README "Numerics" for the measured accuracy and why the default step is what it is.

One step from (t, y) with h, gamma = 1 - 1/sqrt(2), delta = 1 - 1/(2 gamma):
  stage 2 at t + gamma h:  q2 = q + gamma h v,      v2 = v + gamma h (a_E(y) + a_I(Y2))
  stage 3 at t + h:        q3 = q + h (delta v + (1-delta) v2)
                           v3 = v + h (delta a_E(y) + (1-delta) a_E(Y2))
                                  + h ((1-gamma) a_I(Y2) + gamma a_I(Y3))
  y_{n+1} = Y3, temperatures with the explicit weights (delta, 1-delta).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp

from ..errors import InputError, require_finite
from ..models.state import State
from .trajectory import Trajectory

GAMMA = 1.0 - 1.0 / math.sqrt(2.0)
DELTA = 1.0 - 1.0 / (2.0 * GAMMA)


def step(model, params, t, y: State, h) -> State:
    """One ARS(2,2,2) step of size h (s) from state y at time t (s)."""
    a1, r1 = model.explicit_rates(t, y, params)
    t2 = t + GAMMA * h
    q2 = y.q + GAMMA * h * y.v
    v2 = model.implicit_solve(t2, q2, y.v + GAMMA * h * a1, GAMMA * h, params)
    y2 = State(q2, v2, y.T + GAMMA * h * r1)
    g2 = model.implicit_accel(t2, q2, v2, params)
    a2, r2 = model.explicit_rates(t2, y2, params)
    t3 = t + h
    q3 = y.q + h * (DELTA * y.v + (1 - DELTA) * v2)
    v_hat = y.v + h * (DELTA * a1 + (1 - DELTA) * a2 + (1 - GAMMA) * g2)
    v3 = model.implicit_solve(t3, q3, v_hat, GAMMA * h, params)
    return State(q3, v3, y.T + h * (DELTA * r1 + (1 - DELTA) * r2))


@functools.partial(jax.jit, static_argnames=("model", "n_saves", "save_every", "batched"))
def _integrate(
    model, params, y0: State, h, t_end, n_saves: int, save_every: int, batched: bool = False
):
    def one(y, k):
        return step(model, params, k * h, y, h), None

    def block(y, j):
        ks = (j * save_every + jnp.arange(save_every)).astype(h.dtype)
        y, _ = jax.lax.scan(one, y, ks)
        return y, y

    _, ys = jax.lax.scan(block, y0, jnp.arange(n_saves))
    states = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), y0, ys)
    # fractions of t_end, so the last sample is t_end exactly
    t = (jnp.arange(n_saves + 1) / n_saves).astype(h.dtype) * t_end
    signals = jax.vmap(lambda ti, yi: model.observe(ti, yi, params))(t, states)
    if not batched:
        ok = jnp.all(jnp.array([jnp.all(jnp.isfinite(a)) for a in states]))
        return Trajectory(t=t, q=states.q, v=states.v, T=states.T, signals=signals, ok=ok)
    # (N+1, k, B) -> (B, N+1, k): the layout jax.vmap(simulate) returns
    n_designs = states.q.shape[-1]

    def designs_first(a):
        a = jnp.broadcast_to(a, a.shape[:2] + (n_designs,))
        return jnp.moveaxis(a, -1, 0)

    q, v, T = (designs_first(a) for a in states)
    ok = jnp.all(jnp.isfinite(q), axis=(1, 2)) & jnp.all(jnp.isfinite(v), axis=(1, 2))
    ok = ok & jnp.all(jnp.isfinite(T), axis=(1, 2))
    return Trajectory(
        t=jnp.broadcast_to(t, (n_designs, t.size)),
        q=q,
        v=v,
        T=T,
        signals={k: designs_first(s) for k, s in signals.items()},
        ok=ok,
    )


def _check_run(t_end, dt, save_every) -> tuple[float, float, int]:
    t_end = require_finite("t_end", t_end)
    dt = require_finite("dt", dt)
    if t_end <= 0:
        raise InputError(f"t_end = {t_end!r} s is not allowed: it must be > 0")
    if dt <= 0:
        raise InputError(f"dt = {dt!r} s is not allowed: it must be > 0")
    if dt > t_end:
        raise InputError(f"dt = {dt!r} s is not allowed: it must be <= t_end = {t_end} s")
    if isinstance(save_every, bool) or int(save_every) != save_every or save_every < 1:
        raise InputError(
            f"save_every = {save_every!r} is not allowed: it must be an integer >= 1"
        )
    return t_end, dt, int(save_every)


def _check_call(model, params, t_end, dt, save_every):
    """Checks shared by simulate and simulate_batch; returns (t_end, dt, save_every)."""
    dt = model.default_dt if dt is None else dt
    t_end, dt, save_every = _check_run(t_end, dt, save_every)
    if not isinstance(params, model.params_type):
        raise InputError(
            f"params is a {type(params).__name__}; allowed: {model.params_type.__name__}"
            f" for the {model.kind} model"
        )
    return t_end, dt, save_every


def simulate(
    model,
    params,
    t_end: float,
    dt: float | None = None,
    *,
    save_every: int = 1,
    initial: State | None = None,
    dtype=None,
) -> Trajectory:
    """Integrate `model` (CrawlModel or LiftModel) with `params` from 0 to t_end (s).

    dt is the largest step allowed (s), default `model.default_dt`; the step used is
    t_end / N with N the smallest multiple of save_every giving a step <= dt, so t_end
    is hit exactly. States are
    saved every `save_every` steps. `initial` overrides the rest state. `dtype`
    (float32 or float64) sets the precision; default: JAX's default float.
    Differentiable in `params` and `initial` in forward and reverse mode; vmap over them.
    t_end, dt and save_every are static (they fix the number of steps).
    """
    t_end, dt, save_every = _check_call(model, params, t_end, dt, save_every)
    params.check(model.n_segments)
    dtype = jnp.dtype(dtype or jnp.result_type(float))
    params = jax.tree.map(lambda x: jnp.asarray(x, dtype), params)
    if initial is None:
        initial = model.initial_state(params, dtype)
    else:
        initial = State(*(jnp.asarray(a, dtype) for a in initial))
    n_saves = math.ceil(t_end / (dt * save_every) * (1 - 1e-12))
    h = jnp.asarray(t_end / (n_saves * save_every), dtype)
    return _integrate(
        model, params, initial, h, jnp.asarray(t_end, dtype), n_saves, save_every
    )


def simulate_batch(
    model, params, t_end: float, dt: float | None = None, *, save_every: int = 1, dtype=None
) -> Trajectory:
    """Many designs in one run, laid out for speed.

    Each leaf of `params` is a scalar (shared by all designs) or a 1-D array with one
    value per design (B of them). Returns the same Trajectory as
    `jax.vmap(simulate)` over those designs (a leading design axis on every field,
    `ok` per design), but integrates the state as (channels, designs) arrays, so the
    arithmetic runs contiguously over designs: about twice as fast as vmap on a CPU
    (README "Speed"). Work that depends only on shared parameters (the gait signals
    when t_phase and w are shared) is done once per step, not once per design.
    Differentiable and jit-able like `simulate`; per-segment masses are not supported
    here (use vmap).
    """
    t_end, dt, save_every = _check_call(model, params, t_end, dt, save_every)
    sizes = set()
    for name, leaf in params.as_dict().items():
        shape = jnp.shape(leaf)
        if len(shape) > 1 or (len(shape) == 1 and shape[0] == 0):
            raise InputError(
                f"{name} has shape {shape}; allowed in a batched run: a scalar or one"
                " value per design (a non-empty 1-D array)"
            )
        sizes.update(shape)
    if len(sizes) > 1:
        raise InputError(
            f"parameters have {len(sizes)} different design counts {sorted(sizes)};"
            " allowed: one value per design for all varied parameters, the same count"
        )
    params.check()
    n_designs = sizes.pop() if sizes else 1
    dtype = jnp.dtype(dtype or jnp.result_type(float))
    params = jax.tree.map(lambda x: jnp.asarray(x, dtype), params)
    initial = model.initial_state(params, dtype, (n_designs,))
    n_saves = math.ceil(t_end / (dt * save_every) * (1 - 1e-12))
    h = jnp.asarray(t_end / (n_saves * save_every), dtype)
    return _integrate(
        model,
        params,
        initial,
        h,
        jnp.asarray(t_end, dtype),
        n_saves,
        save_every,
        batched=True,
    )


def accelerations(model, params, traj: Trajectory):
    """Accelerations (N+1, n_q) at the saved samples (m/s^2 or rad/s^2), from the model.

    The sum of the explicit and implicit parts of the right-hand side, evaluated at each
    saved state: exact for the model, unlike differencing the saved velocities.
    """

    def one(t, q, v, T):
        a_expl, _ = model.explicit_rates(t, State(q, v, T), params)
        return a_expl + model.implicit_accel(t, q, v, params)

    return jax.vmap(one)(traj.t, traj.q, traj.v, traj.T)
