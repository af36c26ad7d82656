"""The integrator entry points: `simulate` and `simulate_batch`.

Both run a fixed-step scheme (a static argument: `ARS222()`, the default,
`ExactFlow()` or `IMEXEuler()`; another scheme is one module with `step`, `order` and
`unsupported`; by name in SCHEMES) as one `lax.scan`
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
from jax.flatten_util import ravel_pytree

from ..errors import InputError, closest, require_finite
from ..models.state import State
from ..models.trajectory import Trajectory, bounded_states
from .ars222 import ARS222
from .exact_flow import ExactFlow
from .imex_euler import IMEXEuler

# schemes by name, for recipes and specs; the default
SCHEMES = {"ars222": ARS222(), "imex_euler": IMEXEuler(), "exact_flow": ExactFlow()}
DEFAULT_SCHEME = SCHEMES["ars222"]

MAX_STEPS = 10**8  # steps per run (a million-step run takes seconds to minutes)
MAX_SAVED_BYTES = 4 * 10**9  # the saved trajectory in memory, bytes (4 GB)


# Steps run in loops of at most INNER iterations, nested. Measured (2026-12-13, jax
# 0.10.2, CPU, one 6 s crawl, 6,000 steps, float64): a loop of a few steps inside
# another runs 3.2x faster than one flat loop of 6,000 steps (22 against 72 ms), or than
# an inner loop of >= 100 steps (75 ms). The fast range shrinks as the loop body grows:
# with the states emitted it ends below 50 steps, and for the forward-mode Jacobian in
# 4 parameters (a trace fit's residuals) an inner loop of 10 took 85 ms, of 2-6 steps
# 30-32 ms. So 4. (jax.lax.scan's `unroll` made it slower.)
INNER = 4

# The largest drive table computed before a run's loops, numbers (16 MB in float64)
TABLE_ELEMENTS = 2**21

SAFETY = 10.0  # the factor on the Richardson estimate (docs/model.md "Numerics")


def compensated(step):
    """A step on (state, c) from step(y, k, x) -> (state, dq): the coordinates are
    summed with Kahan's compensation c (the low-order part lost by the last addition,
    subtracted from the next increment), so their rounding does not grow with the
    number of steps.

    A creeping segment gains a few ulp of its position per step, and in float32 the
    rounding of those additions grew as the step shrank. Measured (2026-12-17, the 6 s
    crawl on 200 random designs against a float64 run at 2.5e-5 s): at 6.25e-5 s the
    worst and median errors were 3.4e-4 and 5.8e-5 m, and 169 error estimates were
    above 1e-4 m; with the compensation 9.0e-5 and 1.4e-5 m, 38 estimates. At
    2.5e-4 s the median fell from 1.1e-5 to 3.3e-6 m.
    """

    def run(carry, k, x):
        y, c = carry
        new, dq = step(y, k, x)
        dq = dq - c
        q = y.q + dq
        return State(q, new.v, new.T), (q - y.q) - dq

    return run


def march_compensated(step, inputs, y0, params, n_saves, per_save, dtype, keep):
    """`march` of a scheme's step(y, k, x) -> (state, dq) from state y0, `compensated`
    and with its carry `tied_to` params; returns (final state, keep(state) after each
    block, stacked)."""
    start = tied_to((y0, jnp.zeros_like(y0.q)), params)
    (y_end, _), saved = march(
        compensated(step), inputs, start, n_saves, per_save, dtype, lambda c: keep(c[0])
    )
    return y_end, saved


def march(step, inputs, y0, n_saves: int, per_save: int, dtype, keep=lambda y: y):
    """(final carry, keep(carry) after each of n_saves blocks of per_save steps,
    stacked on a leading axis) for step(y, k, x) -> y, k the step index (a float of
    `dtype`) and x its time-only inputs: inputs(ks) gives them for the step indices ks
    (m,), a pytree with a leading axis m, once for each loop of at most INNER steps
    (see `drive_inputs`). The loops are nested so that none but the outer ones runs
    more than INNER iterations (see INNER)."""

    def carry_and_save(y):
        return y, keep(y)

    def scan_steps(body, y, ks):
        return jax.lax.scan(lambda y, kx: body(step(y, *kx)), y, (ks, inputs(ks)))

    def steps(y, k0, n):
        q, r = divmod(n, INNER)

        def inner(y, ks):
            return scan_steps(lambda y: (y, None), y, ks)[0]

        if q:
            base = jnp.arange(INNER, dtype=dtype)
            y = jax.lax.scan(
                lambda y, j: (inner(y, k0 + j * INNER + base), None),
                y,
                jnp.arange(q, dtype=dtype),
            )[0]
        if r:
            y = inner(y, k0 + q * INNER + jnp.arange(r, dtype=dtype))
        return y

    if per_save > 1:
        return jax.lax.scan(
            lambda y, j: carry_and_save(steps(y, j * per_save, per_save)),
            y0,
            jnp.arange(n_saves, dtype=dtype),
        )

    # one step per sample: group the samples, INNER to a group
    def emit(y, ks):
        return scan_steps(carry_and_save, y, ks)

    q, r = divmod(n_saves, INNER)
    parts = []
    y = y0
    if q:
        base = jnp.arange(INNER, dtype=dtype)
        y, ys = jax.lax.scan(
            lambda y, j: emit(y, j * INNER + base), y, jnp.arange(q, dtype=dtype)
        )
        parts.append(jax.tree.map(lambda a: a.reshape((q * INNER, *a.shape[2:])), ys))
    if r:
        y, ys = emit(y, q * INNER + jnp.arange(r, dtype=dtype))
        parts.append(ys)
    return y, jax.tree.map(lambda *a: jnp.concatenate(a), *parts)


def drive_inputs(model, params, scheme, h, n_steps: int, batched: bool):
    """(inputs, unpack) for `march`: inputs(ks) gives the step's time-only inputs for
    the step indices ks (t = k h), and unpack(x) the tuple over `scheme.stage_times`
    of the model's drive that `scheme.step` takes.

    A run in any layout but (channels, designs) (one design, or vmapped designs,
    chains or starts) reads the drive from a table of the whole run's stage times, one
    raveled row per step, computed before the loops: that takes the drive's kernels out
    of the chain of dependent steps. A run in the (channels, designs) layout, or one
    whose table would exceed TABLE_ELEMENTS numbers (per run; a vmapped run multiplies
    it by its batch), computes the drive inside each step from k. Measured (2026-12-13,
    2 cores, float64, alternating the trees 5 times): one 6 s crawl 37-42 -> 27-32 ms;
    the posterior's 2-chain log-density gradient no measurable change; 2,000 designs
    in the (channels, designs) layout 3.7x slower with the table (its row is sliced
    inside every design-wide kernel), so that layout keeps the drive per step."""

    def at(k):
        return tuple(model.drive(t, params) for t in scheme.stage_times(k * h, h))

    shapes = jax.eval_shape(at, jnp.zeros((), h.dtype))
    width = sum(a.size for a in jax.tree.leaves(shapes))
    if batched or n_steps * width > TABLE_ELEMENTS:
        return (lambda ks: ks), at
    _, unpack = ravel_pytree(jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), shapes))
    table = jax.vmap(lambda k: ravel_pytree(at(k))[0])(jnp.arange(n_steps, dtype=h.dtype))
    return (lambda ks: table[ks.astype(jnp.int32)]), unpack


def tied_to(y0, params):
    """y0 (a loop's initial carry, a pytree of arrays), made to depend on every
    parameter (a select on a constant-true predicate, which XLA removes: same values,
    no run cost).

    jax.lax.scan finds which carries have a tangent (jvp) or a batch axis (vmap) by a
    fixpoint, tracing its body again whenever a carry gains one after a step. The rest
    state does not depend on the parameters, so under a fit's vmap over starts of a
    forward-mode Jacobian every loop of `march` was traced at least twice at each
    level of nesting. With the carry (state and compensation) tied to the parameters
    from the start the first trace is the last. Measured (2026-12-17, 2 cores, calm,
    three alternating pairs of processes): tracing the Levenberg-Marquardt residuals of
    fit/prototype_lift.toml (vmap over 4 starts of jacfwd) 0.92-1.22 -> 0.53-0.85 s.
    """
    anchor = sum(jnp.sum(leaf) for leaf in jax.tree.leaves(params))
    return jax.tree.map(lambda a: jnp.where(True, a, anchor.astype(a.dtype)), y0)


def _coarse_error(model, params, scheme, y0, q_saved, y_end, t_end, save_every, batched):
    """Step-doubling error estimate of a run of n_saves x save_every steps h whose saved
    coordinates (after the initial state) are q_saved (n_saves, n_q, ...).

    The same run at H = 2h is compared with it at the saved samples both runs have
    (every sample when save_every is even, every second one when it is odd), and the
    estimate is SAFETY |q_h - q_H| / (2^p - 1), the max over those samples and the
    coordinates (per design when batched). When the step count is odd, H = t_end /
    ceil(n/2) and only the final state is compared (with (H/h)^p - 1). NaN for a
    one-step run."""
    n_saves = q_saved.shape[0]
    n_steps = n_saves * save_every
    axes = (0, 1) if batched else None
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
    big = t_end / n_c

    inputs, unpack = drive_inputs(model, params, scheme, big, n_c, batched)

    def one(y, k, x):
        return scheme.step(model, params, unpack(x), y, big)

    _, coarse = march_compensated(
        one, inputs, y0, params, n_c // per_block, per_block, big.dtype, lambda y: y.q
    )
    ratio = n_steps / n_c
    diff = jnp.max(jnp.abs(fine - coarse), axis=axes)
    return SAFETY * diff / (ratio**scheme.order - 1.0)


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
):
    inputs, unpack = drive_inputs(model, params, scheme, h, n_saves * save_every, batched)

    def one(y, k, x):
        return scheme.step(model, params, unpack(x), y, h)

    y_end, ys = march_compensated(
        one, inputs, y0, params, n_saves, save_every, h.dtype, lambda y: y
    )
    err = jnp.asarray(jnp.nan, h.dtype)
    if estimate:
        err = _coarse_error(
            model, params, scheme, y0, ys.q, y_end, t_end, save_every, batched
        )
    states = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), y0, ys)
    # fractions of t_end, so the last sample is t_end exactly
    t = (jnp.arange(n_saves + 1) / n_saves).astype(h.dtype) * t_end
    signals = jax.vmap(lambda ti, yi: model.observe(ti, yi, params))(t, states)
    if not batched:
        finite = bounded_states(*states)
        traj = Trajectory(t, states.q, states.v, states.T, signals, finite, {}, h, err)
        return _checked(model, params, traj, finite)
    # Each design's trajectory is read where it lies, (N+1, k, B), and vmap lays the
    # outputs out designs first: a `reduce` (the sweep's metrics) then never copies the
    # saved samples into that layout. Measured (2026-12-18, 20,000 designs of the 6 s
    # crawl, exact_flow at 2.5e-3 s, float32, 2 devices, median of 3): the sweep's
    # metrics with the estimate (`evaluate_batch`) 5.66 -> 4.36 s, the run alone with
    # its samples saved 2.74 s.
    n_designs = states.q.shape[-1]

    def wide(a):
        return jnp.broadcast_to(a, a.shape[:2] + (n_designs,))

    def per_design(p, q, v, T, sig, finite, err):
        traj = _checked(model, p, Trajectory(t, q, v, T, sig, finite, {}, h, err), finite)
        return traj if reduce is None else reduce(model, p, traj)

    q, v, T = (wide(a) for a in states)
    axes = jax.tree.map(lambda x: 0 if jnp.ndim(x) else None, params)
    return jax.vmap(per_design, in_axes=(axes, -1, -1, -1, -1, 0, 0))(
        params,
        q,
        v,
        T,
        {k: wide(s) for k, s in signals.items()},
        bounded_states(q, v, T, axis=(0, 1)),
        jnp.broadcast_to(err, (n_designs,)),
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


def check_call(model, params, t_end, dt, save_every):
    """Checks shared by simulate, simulate_batch and simulate_batch_to_tol; returns
    (t_end, dt, save_every)."""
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
    estimate_error: bool = False,
) -> Trajectory:
    """Integrate `model` (any registered model) with `params` from 0 to t_end (s).

    dt is the largest step allowed (s), default `model.default_dt`; the step used is
    t_end / N with N the smallest multiple of save_every giving a step <= dt, so t_end
    is hit exactly. States are
    saved every `save_every` steps. `initial` overrides the rest state. `dtype`
    (float32 or float64) sets the precision; default: JAX's default float.
    Differentiable in `params` and `initial` in forward and reverse mode; vmap over them.
    t_end, dt and save_every are static (they fix the number of steps); so is
    `scheme` (default `ARS222()`). `estimate_error` (static) also fills
    `Trajectory.err_est` by step doubling: one more run at about twice the step (half
    the steps, no saved samples), about 1.5x the cost (docs/model.md "Numerics").
    """
    t_end, dt, save_every = check_call(model, params, t_end, dt, save_every)
    params.check(model.n_segments)
    dtype = jnp.dtype(dtype or jnp.result_type(float))
    params = jax.tree.map(lambda x: jnp.asarray(x, dtype), params)
    if initial is None:
        initial = model.initial_state(params, dtype)
    else:
        initial = State(*(jnp.asarray(a, dtype) for a in initial))
    return _run(
        model, params, initial, t_end, dt, save_every, dtype, scheme, False, estimate_error
    )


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
):
    """Many designs in one run, laid out for speed.

    Each leaf of `params` is a scalar (shared by all designs) or a 1-D array with one
    value per design (B of them). Returns the same Trajectory as
    `jax.vmap(simulate)` over those designs (a leading design axis on every field,
    `ok` per design), but integrates the state as (channels, designs) arrays, so the
    arithmetic runs contiguously over designs: about twice as fast as vmap on a CPU
    (README "Speed"). Work that depends only on shared parameters (the gait signals
    when t_phase and w are shared) is done once per step, not once per design.
    Differentiable and jit-able like `simulate`; per-segment masses are not supported
    here (use vmap). `estimate_error`: as in `simulate`, per design. To meet a
    tolerance on every design: `simulate_batch_to_tol`.

    reduce: None, or a function (model, params, traj) -> pytree of one design's values
    (params and traj that design's, traj with its checks); the run then returns those
    values with a leading design axis instead of the Trajectory. It runs where the
    batch's saved samples lie, so they are never copied designs first (the sweep's
    metrics: `design.metrics.evaluate_batch`). A static argument: pass a module-level
    function, not a new lambda per call (each new one compiles again).
    """
    t_end, dt, save_every = check_call(model, params, t_end, dt, save_every)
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
    )


def scheme_named(field: str, name: str, model=None):
    """SCHEMES[name], or InputError naming `field` unless name is a scheme (that can run
    `model`, when given)."""
    scheme = SCHEMES.get(name)
    if scheme is None:
        raise InputError(
            f"{field} = {name!r} is not allowed: choose one of {', '.join(SCHEMES)}"
            f"{closest(str(name), SCHEMES)}"
        )
    if model is not None:
        try:
            check_scheme(model, scheme)
        except InputError as err:
            raise InputError(str(err).replace("scheme = ", f"{field} = ", 1)) from None
    return scheme


def check_scheme(model, scheme):
    """scheme (None: the default), or InputError if it cannot run `model`."""
    scheme = scheme or DEFAULT_SCHEME
    why = scheme.unsupported(model)
    if why is not None:
        allowed = [n for n, s in SCHEMES.items() if s.unsupported(model) is None]
        raise InputError(
            f"scheme = {scheme.name!r} is not allowed for this model: {why}; choose one"
            f" of {', '.join(allowed)}"
        )
    return scheme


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
):
    """N = the smallest multiple of save_every giving a step <= dt; integrate."""
    scheme = check_scheme(model, scheme)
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
        scheme=scheme,
        estimate=estimate,
        reduce=reduce,
    )
