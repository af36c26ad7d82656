"""The integrator entry points: `simulate` and `simulate_batch`.

Both run a fixed-step scheme (a static argument: `ARS222()`, the default, or
`IMEXEuler()`; another scheme is one module with `step` and `order`) as one `lax.scan`
over the model's state arrays, saving every `save_every` steps and hitting t_end
exactly. The measured accuracy and why the default steps are what they are:
docs/model.md "Numerics".

Size limits, checked before anything is traced (InputError naming t_end and dt): at
most MAX_STEPS steps per run, and at most MAX_SAVED_BYTES for the saved trajectory
(states and observed signals, all designs of a batch) in memory.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp

from ..errors import InputError, require_finite
from ..models.state import State
from ..models.trajectory import Trajectory, bounded_states
from .ars222 import ARS222
from .imex_euler import IMEXEuler

# schemes by name, for recipes and specs; the default
SCHEMES = {"ars222": ARS222(), "imex_euler": IMEXEuler()}
DEFAULT_SCHEME = SCHEMES["ars222"]

MAX_STEPS = 10**8  # steps per run (a million-step run takes seconds to minutes)
MAX_SAVED_BYTES = 4 * 10**9  # the saved trajectory in memory, bytes (4 GB)


@functools.partial(
    jax.jit, static_argnames=("model", "n_saves", "save_every", "batched", "scheme")
)
def _integrate(
    model,
    params,
    y0: State,
    h,
    t_end,
    n_saves: int,
    save_every: int,
    batched: bool = False,
    scheme=DEFAULT_SCHEME,
):
    def one(y, k):
        return scheme.step(model, params, k * h, y, h), None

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
        finite = bounded_states(*states)
        traj = Trajectory(t, states.q, states.v, states.T, signals, finite, {}, h)
        return _checked(model, params, traj, finite)
    # (N+1, k, B) -> (B, N+1, k): the layout jax.vmap(simulate) returns
    n_designs = states.q.shape[-1]

    def designs_first(a):
        a = jnp.broadcast_to(a, a.shape[:2] + (n_designs,))
        return jnp.moveaxis(a, -1, 0)

    q, v, T = (designs_first(a) for a in states)
    finite = bounded_states(q, v, T, axis=(1, 2))
    traj = Trajectory(
        t=jnp.broadcast_to(t, (n_designs, t.size)),
        q=q,
        v=v,
        T=T,
        signals={k: designs_first(s) for k, s in signals.items()},
        ok=finite,
        checks={},
        h=jnp.broadcast_to(h, (n_designs,)),
    )
    axes = jax.tree.map(lambda x: 0 if jnp.ndim(x) else None, params)
    return jax.vmap(lambda p, tr, f: _checked(model, p, tr, f), in_axes=(axes, 0, 0))(
        params, traj, finite
    )


def _checked(model, params, traj: Trajectory, finite) -> Trajectory:
    """traj with its checks ("finite" and the model's envelope) and ok = all passed."""
    checks = {"finite": finite, **model.envelope(params, traj)}
    ok = functools.reduce(jnp.logical_and, checks.values())
    return dataclasses.replace(traj, ok=ok, checks=checks)


def saved_samples(t_end: float, dt: float, save_every: int) -> int:
    """Saved samples after the initial state: the smallest N with t_end / (N save_every)
    <= dt (checked sizes only: see check_run)."""
    return math.ceil(t_end / (dt * save_every) * (1 - 1e-12))


def _gb(n_bytes: float) -> str:
    return f"{n_bytes / 1e9:.3g} GB"


def check_run(t_end, dt, save_every, bytes_per_sample: int = 0) -> tuple[float, float, int]:
    """Check a run's horizon, step and save interval; return them as (float, float, int).

    Refuses a run of more than MAX_STEPS steps and, given the bytes of one saved sample
    (`bytes_per_sample`, all designs), one whose saved trajectory exceeds MAX_SAVED_BYTES.
    """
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
    save_every = int(save_every)
    steps = t_end / dt  # a float: never an overflow, inf at worst
    if not steps <= MAX_STEPS:
        shown = f"{steps:.3g}" if math.isfinite(steps) else "more than 1e+308"
        raise InputError(
            f"t_end = {t_end!r} s with dt = {dt!r} s would need {shown} steps;"
            f" allowed: at most {MAX_STEPS:.0e} steps per run (a larger dt or a shorter"
            " t_end)"
        )
    need = (saved_samples(t_end, dt, save_every) + 1) * bytes_per_sample
    if need > MAX_SAVED_BYTES:
        raise InputError(
            f"t_end = {t_end!r} s with dt = {dt!r} s (saving every {save_every} steps)"
            f" would need {_gb(need)} for the saved trajectory; allowed: at most"
            f" {_gb(MAX_SAVED_BYTES)} (a larger dt or save interval, a shorter t_end,"
            " fewer designs)"
        )
    return t_end, dt, save_every


def sample_bytes(model, params, initial: State | None = None, dtype=None, n_designs=1):
    """Bytes of one saved sample of a run: the states and observed signals, for
    `n_designs` designs (shapes only: nothing is computed; works inside jit)."""
    dtype = jnp.dtype(dtype or jnp.result_type(float))
    if initial is None:
        initial = jax.eval_shape(lambda p: model.initial_state(p, dtype), params)
    signals = jax.eval_shape(lambda s, p: model.observe(0.0, s, p), initial, params)
    rows = [a.shape[0] if a.ndim else 1 for a in jax.tree.leaves((initial, signals))]
    return sum(rows) * n_designs * dtype.itemsize


def _check_call(model, params, t_end, dt, save_every):
    """Checks shared by simulate and simulate_batch; returns (t_end, dt, save_every)."""
    dt = model.default_dt if dt is None else dt
    t_end, dt, save_every = check_run(t_end, dt, save_every)
    if not isinstance(params, model.params_type):
        raise InputError(
            f"params is a {type(params).__name__}; allowed: {model.params_type.__name__}"
            f" for the {model.name} model"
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
    scheme=None,
) -> Trajectory:
    """Integrate `model` (any registered model) with `params` from 0 to t_end (s).

    dt is the largest step allowed (s), default `model.default_dt`; the step used is
    t_end / N with N the smallest multiple of save_every giving a step <= dt, so t_end
    is hit exactly. States are
    saved every `save_every` steps. `initial` overrides the rest state. `dtype`
    (float32 or float64) sets the precision; default: JAX's default float.
    Differentiable in `params` and `initial` in forward and reverse mode; vmap over them.
    t_end, dt and save_every are static (they fix the number of steps); so is
    `scheme` (default `ARS222()`).
    """
    t_end, dt, save_every = _check_call(model, params, t_end, dt, save_every)
    params.check(model.n_segments)
    dtype = jnp.dtype(dtype or jnp.result_type(float))
    params = jax.tree.map(lambda x: jnp.asarray(x, dtype), params)
    if initial is None:
        initial = model.initial_state(params, dtype)
    else:
        initial = State(*(jnp.asarray(a, dtype) for a in initial))
    return _run(model, params, initial, t_end, dt, save_every, dtype, scheme, False)


def simulate_batch(
    model,
    params,
    t_end: float,
    dt: float | None = None,
    *,
    save_every: int = 1,
    dtype=None,
    scheme=None,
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
    return _run(model, params, initial, t_end, dt, save_every, dtype, scheme, True)


def _run(model, params, initial, t_end, dt, save_every, dtype, scheme, batched):
    """N = the smallest multiple of save_every giving a step <= dt; integrate."""
    n_designs = initial.q.shape[-1] if batched else 1
    size = sample_bytes(model, params, initial, dtype, n_designs)
    check_run(t_end, dt, save_every, size)  # the saved trajectory fits in memory
    n = saved_samples(t_end, dt, save_every)
    h = jnp.asarray(t_end / (n * save_every), dtype)
    return _integrate(
        model,
        params,
        initial,
        h,
        jnp.asarray(t_end, dtype),
        n,
        save_every,
        batched=batched,
        scheme=scheme or DEFAULT_SCHEME,
    )
