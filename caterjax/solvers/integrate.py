"""The integrator entry points: `simulate` and `simulate_batch`.

Both run a fixed-step scheme (a static argument: `ARS222()`, the default,
`ExactFlow()` or `IMEXEuler()`; another scheme is one module with `step`, `order` and
`unsupported`; by name in SCHEMES) as one `lax.scan`
over the model's state arrays, saving every `save_every` steps and hitting t_end
exactly. The measured accuracy and why the default steps are what they are:
docs/model.md "Numerics".

Size limits, checked before anything is traced (InputError naming t_end and dt):
`run_limits`. The loops a run is made of: `march`. This module adds the step-doubling
error estimate (`Trajectory.err_est`) and the batched layout's per-design outputs.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from ..models.state import State, check_dtype
from ..models.trajectory import DIVERGED_LIMIT, Trajectory, bounded_states
from .lockstep import march_with_estimate
from .march import deviation, drive_inputs, march_compensated
from .run_limits import (
    check_call,
    check_initial,
    check_run,
    check_steps,
    sample_bytes,
    saved_samples,
)
from .schemes import DEFAULT_SCHEME, check_scheme

SAFETY = 10.0  # the factor on the Richardson estimate (docs/model.md "Numerics")


def _coarse_error(
    model, params, scheme, y0, q_saved, y_end, t_end, save_every, batched, h, substeps
):
    """Step-doubling error estimate of a run of n_saves x save_every steps h whose saved
    coordinates (after the initial state) are q_saved (n_saves, n_q, ...).

    The same run at H = 2h is compared with it at the saved samples both runs have
    (every sample when save_every is even, every second one when it is odd), and the
    estimate is SAFETY |q_h - q_H| / (2^p - 1), the max over those samples and the
    coordinates (per design when batched). When the step count is odd, H = t_end /
    ceil(n/2) and only the final state is compared (with (H/h)^p - 1). NaN for a
    one-step run. With `substeps` (each sample save_every x substeps steps, a run-time
    value) the run at 2h has substeps / 2 per block and every sample is compared; NaN
    unless substeps is even."""
    n_saves = q_saved.shape[0]
    axes = (0, 1) if batched else None
    if substeps is not None:  # every sample, substeps / 2 blocks of save_every steps
        big, n_c, blocks, per_block, fine = 2 * h, None, n_saves, save_every, q_saved
        ratio, repeats = 2.0, substeps // 2
    else:
        n_steps = n_saves * save_every
        if n_steps < 2:
            shape = y_end.q.shape[-1:] if batched else ()
            return jnp.full(shape, jnp.nan, y_end.q.dtype)
        if n_steps % 2:
            n_c, per_block = -(-n_steps // 2), -(-n_steps // 2)
            fine = y_end.q[None]
        elif save_every % 2 == 0:
            n_c, per_block, fine = n_steps // 2, save_every // 2, q_saved
        else:
            n_c, per_block, fine = n_steps // 2, save_every, q_saved[1::2]
        big, blocks, ratio, repeats = t_end / n_c, n_c // per_block, n_steps / n_c, None

    inputs, unpack = drive_inputs(model, params, scheme, big, n_c, batched)

    def one(y, k, x):
        return scheme.step(model, params, unpack(x), y, big)

    _, coarse, _ = march_compensated(
        one, inputs, y0, params, blocks, per_block, big.dtype, lambda y: y.q, repeats
    )
    err = _estimate(fine, coarse, ratio, scheme.order, axes)
    return err if substeps is None else jnp.where(substeps % 2 == 0, err, jnp.nan)


def _estimate(fine, coarse, ratio, order: int, axes):
    """SAFETY |fine - coarse| / (ratio^order - 1), the max over samples and coordinates
    (axes), for saved coordinates of runs at steps h and ratio h."""
    return _scaled(jnp.max(deviation(fine, coarse), axis=axes), ratio, order)


def _scaled(diff, ratio, order: int):
    """The estimate SAFETY diff / (ratio^order - 1) from the largest difference diff of
    runs at steps h and ratio h."""
    return SAFETY * diff / (ratio**order - 1.0)


@functools.partial(
    jax.jit,
    static_argnames=(
        "model",
        "n_saves",
        "save_every",
        "batched",
        "scheme",
        "estimate",
        "reduce",
    ),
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
    estimate: bool = False,
    reduce=None,
    coarse=None,
    substeps=None,
):
    # with a run-time step count (substeps) the drive is computed inside each step
    n_steps = None if substeps is not None else n_saves * save_every
    inputs, unpack = drive_inputs(model, params, scheme, h, n_steps, batched)

    def one(y, k, x):
        return scheme.step(model, params, unpack(x), y, h)

    err = jnp.asarray(jnp.nan, h.dtype)
    estimated = coarse is not None or estimate
    # a model compared at every step runs its run at 2h in lockstep (and is given no
    # coarse run: `_checked_coarse`)
    lockstep = estimate and model.estimate_every_step
    # the model's fold over every state, between the samples too (None: none)
    acc = model.monitor_start(params, y0)
    monitor = None if acc is None else (acc, functools.partial(model.monitor_step, params))
    if lockstep:
        y_end, ys, diff, monitored = march_with_estimate(
            model, params, scheme, y0, h, inputs, unpack, n_saves, save_every,
            repeats=substeps, monitor=monitor,
        )  # fmt: skip
        err = _scaled(diff, 2.0, scheme.order)
    else:
        y_end, ys, monitored = march_compensated(
            one,
            inputs,
            y0,
            params,
            n_saves,
            save_every,
            h.dtype,
            lambda y: y,
            substeps,
            monitor,
        )
    if coarse is not None:  # the run at 2h is given (simulate_batch's `coarse`)
        err = _estimate(ys.q, jnp.moveaxis(coarse, 0, -1)[1:], 2.0, scheme.order, (0, 1))
    elif estimate and not lockstep:
        err = _coarse_error(
            model, params, scheme, y0, ys.q, y_end, t_end, save_every, batched, h, substeps
        )
    states = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), y0, ys)
    # fractions of t_end, so the last sample is t_end (to rounding); `run_limits.
    # save_times` is the same grid on the host, bitwise (keep the two together)
    t = (jnp.arange(n_saves + 1) / n_saves).astype(h.dtype) * t_end
    signals = jax.vmap(lambda ti, yi: model.observe(ti, yi, params))(t, states)
    if not batched:
        finite = bounded_states(*states)
        traj = Trajectory(
            t, states.q, states.v, states.T, signals, finite, {}, h, err, monitored
        )
        return _checked(model, params, traj, finite, estimated)
    # Each design's trajectory is read where it lies, (N+1, k, B), and vmap lays the
    # outputs out designs first: a `reduce` (the sweep's metrics) then never copies the
    # saved samples into that layout. Measured (2026-12-18, 20,000 designs of the 6 s
    # crawl, exact_flow at 2.5e-3 s, float32, 2 devices, median of 3): the sweep's
    # metrics with the estimate (`evaluate_batch`) 5.66 -> 4.36 s, the run alone with
    # its samples saved 2.74 s.
    n_designs = states.q.shape[-1]

    def wide(a):
        return jnp.broadcast_to(a, a.shape[:2] + (n_designs,))

    def per_design(p, q, v, T, sig, finite, err, monitored):
        traj = Trajectory(t, q, v, T, sig, finite, {}, h, err, monitored)
        traj = _checked(model, p, traj, finite, estimated)
        return traj if reduce is None else reduce(model, p, traj)

    q, v, T = (wide(a) for a in states)
    axes = jax.tree.map(lambda x: 0 if jnp.ndim(x) else None, params)
    return jax.vmap(per_design, in_axes=(axes, -1, -1, -1, -1, 0, 0, -1))(
        params,
        q,
        v,
        T,
        {k: wide(s) for k, s in signals.items()},
        bounded_states(q, v, T, axis=(0, 1)),
        jnp.broadcast_to(err, (n_designs,)),
        monitored,
    )


def _checked(model, params, traj: Trajectory, finite, estimated: bool) -> Trajectory:
    """traj with its checks ("finite", "params", with an error estimate "estimate",
    and the model's envelope) and ok = all passed. "estimate" fails when err_est is beyond
    DIVERGED_LIMIT: the run at twice the step diverged, so this step is near its
    stability limit and its error cannot be stated (measured 2026-12-24: a planar run
    at 4e-3 s moved 6.5 mm less than at its default step, with err_est 1.9e62 m and
    every other check passed); a run at twice the step that overflowed gives +inf
    (`march.deviation`; until 2026-12-24 NaN, which passed). A NaN estimate (none
    possible: a one-step run, an odd traced substeps) passes."""
    # "params": a value `check` could not see before tracing (inside jit) is in range
    checks = {"finite": finite, "params": params.in_range()}
    if estimated:
        checks["estimate"] = jnp.logical_not(traj.err_est > DIVERGED_LIMIT)
    checks.update(model.envelope(params, traj))
    ok = functools.reduce(jnp.logical_and, checks.values())
    return dataclasses.replace(traj, ok=ok, checks=checks)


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
    estimate_error: bool = False,
) -> Trajectory:
    """Integrate `model` (any registered model) with `params` from 0 to t_end (s).

    dt is the largest step allowed (s), default `model.default_dt` (t_end / 2 for a run
    shorter than that: `run_limits.default_step`); the step used is
    t_end / N with N the smallest multiple of save_every giving a step <= dt, so t_end
    is hit exactly. States are
    saved every `save_every` steps. `initial` overrides the rest state. `dtype`
    (float32, or float64 with jax_enable_x64) sets the precision; default: JAX's
    default float.
    Differentiable in `params` and `initial` in forward and reverse mode; vmap over them.
    t_end, dt and save_every are static (they fix the number of steps); so is
    `scheme` (default `ARS222()`). `estimate_error` (static) also fills
    `Trajectory.err_est` by step doubling: one more run at about twice the step (half
    the steps, no saved samples), about 1.5x the cost (docs/model.md "Numerics").
    """
    t_end, dt, save_every = check_call(model, params, t_end, dt, save_every)
    check_flag("estimate_error", estimate_error)
    params.check(model.n_segments)
    for name, leaf in params.as_dict().items():
        if jnp.ndim(leaf) and not params.info(name)["per_segment"]:
            raise InputError(
                f"{name} has shape {jnp.shape(leaf)}; allowed in one run: a scalar (many"
                " designs: simulate_batch or jax.vmap; one value per segment only for"
                f" {', '.join(n for n in params.names() if params.info(n)['per_segment'])})"
            )
    dtype = check_dtype(dtype)
    params = jax.tree.map(lambda x: jnp.asarray(x, dtype), params)
    if initial is None:
        initial = model.initial_state(params, dtype)
    else:
        initial = check_initial(model, params, initial, dtype)
    return _run(
        model, params, initial, t_end, dt, save_every, dtype, scheme, False, estimate_error
    )


def check_flag(name: str, value) -> None:
    """InputError unless `value` is True or False: a static switch of the run, where a
    string such as "no" was taken as true (until 2026-12-25, estimate_error="no")."""
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} = {value!r} is not allowed: True or False")


def design_count(params) -> int:
    """The number of designs of a batched run's params: each leaf a scalar (shared) or a
    non-empty 1-D array with one value per design, the same count for all (InputError
    naming the parameter otherwise)."""
    sizes: dict[int, list[str]] = {}  # count -> the parameters with it
    for name, leaf in params.as_dict().items():
        shape = jnp.shape(leaf)
        if len(shape) > 1 or (len(shape) == 1 and shape[0] == 0):
            raise InputError(
                f"{name} has shape {shape}; allowed in a batched run: a scalar or one"
                " value per design (a non-empty 1-D array)"
            )
        if shape:
            sizes.setdefault(shape[0], []).append(name)
    if len(sizes) > 1:  # which ones: until 2026-12-25 only the counts "[2, 3]"
        counts = "; ".join(f"{', '.join(n)}: {k}" for k, n in sorted(sizes.items()))
        raise InputError(
            f"parameters have {len(sizes)} different design counts ({counts});"
            " allowed: one value per design for all varied parameters, the same count"
            " (a per-segment value such as m is not supported here: use jax.vmap)"
        )
    return next(iter(sizes)) if sizes else 1


def simulate_batch(
    model,
    params,
    t_end: float,
    dt: float | None = None,
    *,
    save_every: int = 1,
    dtype=None,
    scheme=None,
    estimate_error: bool = False,
    reduce=None,
    coarse=None,
    substeps=None,
):
    """Many designs in one run, laid out for speed.

    Each leaf of `params` is a scalar (shared by all designs) or a 1-D array with one
    value per design (B of them). Returns the same Trajectory as
    `jax.vmap(simulate)` over those designs (a leading design axis on every field,
    `ok` per design), but integrates the state as (channels, designs) arrays, so the
    arithmetic runs contiguously over designs: on a CPU 3.1x vmap's rate in float32
    and 1.6x in float64 (4,000 crawls; benchmarks/batch_layout.py, README "Speed").
    Work that depends only on shared parameters (the gait signals when t_phase and w
    are shared) is done once per step, not once per design.
    Differentiable and jit-able like `simulate`; per-segment masses are not supported
    here (use vmap). `estimate_error`: as in `simulate`, per design. To meet a
    tolerance on every design: `simulate_batch_to_tol`.

    reduce: None, or a function (model, params, traj) -> pytree of one design's values
    (params and traj that design's, traj with its checks); the run then returns those
    values with a leading design axis instead of the Trajectory. It runs where the
    batch's saved samples lie, so they are never copied designs first (the sweep's
    metrics: `design.metrics.evaluate_batch`). A static argument: pass a module-level
    function, not a new lambda per call (each new one compiles again).

    coarse: None, or the saved coordinates (B, n_saves + 1, n_q) of these designs' run
    at twice this run's step with the same sample times (its Trajectory's q: the run
    this one refines, e.g. at dt * 2 with save_every / 2). The error estimate then
    compares this run's samples with them instead of running that run again, so a
    refinement costs 2/3 as much (`simulate_batch_to_tol`); needs estimate_error and an
    even save_every.

    substeps: None, or an integer >= 1: each step that dt and save_every give is split
    into `substeps` steps (the run at about dt / substeps, saving at the same times as
    without), with substeps a run-time value, so every value runs the same compiled
    program (a tolerance's refinements, `simulate_batch_to_tol`, compile once, not
    once per halving). Its loop then has no static length, so the run is
    differentiable in forward mode only. With estimate_error and no `coarse` the run at
    twice the step is the one with substeps / 2: substeps must be even (a traced odd
    value gives err_est NaN); with `coarse` that run's samples are the given ones, at
    the same times.
    """
    t_end, dt, save_every = check_call(model, params, t_end, dt, save_every)
    if reduce is not None and not callable(reduce):
        # else a TypeError ('int' object is not callable) from inside the traced run
        raise InputError(
            f"reduce = {reduce!r} is not allowed: None or a function (model, params,"
            " traj) -> one design's values"
        )
    check_flag("estimate_error", estimate_error)
    n_designs = design_count(params)
    params.check()
    dtype = check_dtype(dtype)
    params = jax.tree.map(lambda x: jnp.asarray(x, dtype), params)
    initial = model.initial_state(params, dtype, (n_designs,))
    if coarse is not None:
        # with substeps the run at twice the step saves at the same samples
        even = substeps is not None or save_every % 2 == 0
        coarse = _checked_coarse(
            model, coarse, estimate_error, even, save_every, t_end, dt, initial
        )
        coarse = jnp.asarray(coarse, dtype)
    _check_substeps(substeps, estimate_error and coarse is None, t_end, dt)
    return _run(
        model,
        params,
        initial,
        t_end,
        dt,
        save_every,
        dtype,
        scheme,
        True,
        estimate_error,
        reduce,
        coarse,
        substeps,
    )


def _check_substeps(substeps, needs_half: bool, t_end: float, dt: float) -> None:
    """simulate_batch's `substeps` (InputError naming it); a traced value is not
    looked at here (the run flags an odd one where it needs half of it)."""
    if substeps is None or isinstance(substeps, jax.core.Tracer):
        return
    if (
        isinstance(substeps, bool)
        or not float(substeps).is_integer()
        or substeps < 1
        or (needs_half and substeps % 2)
    ):
        allowed = "an even integer >= 2" if needs_half else "an integer >= 1"
        why = " (with estimate_error and no coarse)" if needs_half else ""
        raise InputError(
            f"substeps = {substeps!r} is not allowed: it must be {allowed}{why}"
        )
    check_steps(
        t_end / dt * substeps,
        f"substeps = {substeps!r} with t_end = {t_end!r} s and dt = {dt!r} s",
        "fewer substeps, a larger dt or a shorter t_end",
    )


def _checked_coarse(model, coarse, estimate_error, even, save_every, t_end, dt, initial):
    """simulate_batch's `coarse`, checked against the run (InputError naming it)."""
    if model.estimate_every_step:
        raise InputError(
            f"coarse is given for the {model.name!r} model; allowed: coarse = None, as"
            " its estimate compares the runs at every step, not at the saved samples"
            " (Model.estimate_every_step)"
        )
    if not estimate_error or not even:
        raise InputError(
            f"coarse is given with estimate_error = {estimate_error!r} and save_every ="
            f" {save_every}; allowed: coarse only with estimate_error = True and an even"
            " save_every (the coarse run's samples are every save_every / 2 of its steps)"
        )
    n_q, n_designs = initial.q.shape
    want = (n_designs, saved_samples(t_end, dt, save_every) + 1, n_q)
    shape = jnp.shape(coarse)
    if shape != want:
        raise InputError(
            f"coarse has shape {shape}; allowed: {want}, (designs, saved samples + 1,"
            " coordinates), the q of these designs' run at twice the step"
        )
    return coarse


def _run(
    model,
    params,
    initial,
    t_end,
    dt,
    save_every,
    dtype,
    scheme,
    batched,
    estimate,
    reduce=None,
    coarse=None,
    substeps=None,
):
    """N = the smallest multiple of save_every giving a step <= dt; integrate (each
    step split into `substeps`, a run-time value, when given)."""
    scheme = check_scheme(model, scheme)
    n_designs = initial.q.shape[-1] if batched else 1
    size = sample_bytes(model, params, initial, dtype, n_designs)
    check_run(t_end, dt, save_every, size)  # the saved trajectory fits in memory
    n = saved_samples(t_end, dt, save_every)
    h = jnp.asarray(t_end / (n * save_every), dtype)
    if substeps is not None:
        substeps = jnp.asarray(substeps, jnp.int32)
        h = h / substeps.astype(dtype)  # exact for a power of two
    return _integrate(
        model,
        params,
        initial,
        h,
        jnp.asarray(t_end, dtype),
        n,
        save_every,
        batched=batched,
        scheme=scheme,
        estimate=estimate,
        reduce=reduce,
        coarse=coarse,
        substeps=substeps,
    )
