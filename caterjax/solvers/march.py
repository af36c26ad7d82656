"""The loops a run is made of: `march` (nested scans of at most INNER steps, saving
after every block), Kahan-compensated coordinates (`compensated`), the drive's inputs
per step (`drive_inputs`) and the carry tied to the parameters (`tied_to`)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from ..models.state import State

# Steps run in loops of at most INNER iterations, nested. Measured (2026-12-13, jax
# 0.10.2, CPU, one 6 s crawl, 6,000 steps, float64): a loop of a few steps inside
# another runs 3.2x faster than one flat loop of 6,000 steps (22 against 72 ms), or than
# an inner loop of >= 100 steps (75 ms). The fast range shrinks as the loop body grows:
# with the states emitted it ends below 50 steps, and for the forward-mode Jacobian in
# 4 parameters (a trace fit's residuals) an inner loop of 10 took 85 ms, of 2-6 steps
# 30-32 ms. So 4. (jax.lax.scan's `unroll` made it slower.)
INNER = 4
# A loop of n steps is q loops of m steps and r more; each of the two loops compiles the
# step again, so m is a divisor of n from the fast range where one exists (r = 0), the
# closest to INNER first. Measured (2026-12-23, float64, the default 6 s crawl saved
# every 10 steps, compilation alone, one process each): m = 4 (r = 2) 1.16 s, its
# gradient 2.84 s; m = 5 (r = 0) 0.98 and 1.95 s. The values are bitwise the same.
LENGTHS = (INNER, 5, 3, 6, 2)

# The largest drive table computed before a run's loops, numbers (16 MB in float64)
TABLE_ELEMENTS = 2**21


def deviation(a, b):
    """|a - b|, +inf where it is NaN: a run that overflowed (inf, then inf - inf) differs
    without bound from one that did not, so a step-doubling estimate made from it is
    beyond every limit instead of a NaN that passes comparisons (NaN > x is false)."""
    d = jnp.abs(a - b)
    return jnp.where(jnp.isnan(d), jnp.inf, d)


def compensated(step):
    """A step on (state, c) from step(y, k, x) -> (state, (dq, dT)): the coordinates
    and the temperatures are summed with Kahan's compensation c = (c_q, c_T) (the
    low-order parts lost by the last additions, subtracted from the next increments),
    so their rounding does not grow with the number of steps.

    A creeping segment gains a few ulp of its position per step, and in float32 the
    rounding of those additions grew as the step shrank. Measured (2026-12-17, the 6 s
    crawl on 200 random designs against a float64 run at 2.5e-5 s): at 6.25e-5 s the
    worst and median errors were 3.4e-4 and 5.8e-5 m, and 169 error estimates were
    above 1e-4 m; with the compensation 9.0e-5 and 1.4e-5 m, 38 estimates. At
    2.5e-4 s the median fell from 1.1e-5 to 3.3e-6 m. A temperature of ~100 degC
    (ulp 7.6e-6 K in float32) gains a few hundredths of a kelvin per step, and through
    the activation it moved the thermal crawl's positions likewise: on 40 random
    6 s thermal crawls (3 segments, tests/test_error_estimate.py's box, seed 22),
    float32 against float64, temperatures 0.010, 0.024 and 0.065 K and positions
    6.7e-6, 1.5e-5 and 5.6e-5 m apart at 1e-3, 5e-4 and 2.5e-4 s before the
    temperatures were compensated (2026-12-24).
    """

    def run(carry, k, x):
        y, (c_q, c_T) = carry
        new, (dq, dT) = step(y, k, x)
        dq, dT = dq - c_q, dT - c_T
        q, T = y.q + dq, y.T + dT
        return State(q, new.v, T), ((q - y.q) - dq, (T - y.T) - dT)

    return run


def lost_parts(y0: State):
    """The compensation's initial (c_q, c_T) for a run from state y0: zeros."""
    return jnp.zeros_like(y0.q), jnp.zeros_like(y0.T)


def march_compensated(
    step, inputs, y0, params, n_saves, per_save, dtype, keep, repeats=None, monitor=None
):
    """`march` of a scheme's step(y, k, x) -> (state, (dq, dT)) from state y0,
    `compensated`, `monitored` by `monitor` (None or (acc, update)) and with its carry
    `tied_to` params; returns (final state, keep(state) after each block, stacked, the
    monitor's final acc or None)."""
    run, start, state_of = monitored(
        compensated(step), (y0, lost_parts(y0)), lambda c: c[0], monitor
    )
    end, saved = march(
        run,
        inputs,
        tied_to(start, params),
        n_saves,
        per_save,
        dtype,
        lambda c: keep(state_of(c)),
        repeats,
    )
    return state_of(end), saved, None if monitor is None else end[1]


def monitored(step, start, state_of, monitor):
    """(step, start, state_of) of a loop whose carry also folds `monitor` = (acc,
    update) over its states: update(acc, state) -> acc after every step, acc that of
    the initial state; the carry is then (carry, acc). state_of(carry) is the state in
    a carry. With monitor None, the loop as given."""
    if monitor is None:
        return step, start, state_of
    acc, update = monitor

    def run(carry, k, x):
        inner = step(carry[0], k, x)
        return inner, update(carry[1], state_of(inner))

    return run, (start, acc), lambda c: state_of(c[0])


def split(n: int) -> tuple[int, int, int]:
    """(m, q, r) with n = q m + r: loops of m steps (see LENGTHS), r = 0 where one of
    LENGTHS divides n."""
    m = next((m for m in LENGTHS if n % m == 0), INNER)
    return m, n // m, n % m


def march(
    step, inputs, y0, n_saves: int, per_save: int, dtype, keep=lambda y: y, repeats=None
):
    """(final carry, keep(carry) after each of n_saves blocks of per_save steps,
    stacked on a leading axis) for step(y, k, x) -> y, k the step index (a float of
    `dtype`) and x its time-only inputs: inputs(ks) gives them for the step indices ks
    (m,), a pytree with a leading axis m, once for each loop of a few steps
    (see `drive_inputs`). The loops are nested so that none but the outer ones runs
    more than a few iterations (see INNER and `split`).

    repeats: None, or an integer array (a run-time value, traced: one compiled program
    for every value): each sample is then `repeats` blocks of per_save steps, in a
    loop whose length is not static, so the run is differentiable in forward mode only
    (JAX cannot reverse a loop of run-time length)."""

    def carry_and_save(y):
        return y, keep(y)

    def scan_steps(body, y, ks):
        return jax.lax.scan(lambda y, kx: body(step(y, *kx)), y, (ks, inputs(ks)))

    def steps(y, k0, n):
        m, q, r = split(n)

        def inner(y, ks):
            return scan_steps(lambda y: (y, None), y, ks)[0]

        if q:
            base = jnp.arange(m, dtype=dtype)
            y = jax.lax.scan(
                lambda y, j: (inner(y, k0 + j * m + base), None),
                y,
                jnp.arange(q, dtype=dtype),
            )[0]
        if r:
            y = inner(y, k0 + q * m + jnp.arange(r, dtype=dtype))
        return y

    if repeats is not None:
        r = jnp.asarray(repeats).astype(dtype)

        def sample(y, j):
            def block(i, y):
                return steps(y, (j * r + i.astype(dtype)) * per_save, per_save)

            return carry_and_save(jax.lax.fori_loop(0, repeats, block, y))

        return jax.lax.scan(sample, y0, jnp.arange(n_saves, dtype=dtype))

    if per_save > 1:
        return jax.lax.scan(
            lambda y, j: carry_and_save(steps(y, j * per_save, per_save)),
            y0,
            jnp.arange(n_saves, dtype=dtype),
        )

    # one step per sample: group the samples, m to a group
    def emit(y, ks):
        return scan_steps(carry_and_save, y, ks)

    m, q, r = split(n_saves)
    parts = []
    y = y0
    if q:
        base = jnp.arange(m, dtype=dtype)
        y, ys = jax.lax.scan(
            lambda y, j: emit(y, j * m + base), y, jnp.arange(q, dtype=dtype)
        )
        parts.append(jax.tree.map(lambda a: a.reshape((q * m, *a.shape[2:])), ys))
    if r:
        y, ys = emit(y, q * m + jnp.arange(r, dtype=dtype))
        parts.append(ys)
    return y, jax.tree.map(lambda *a: jnp.concatenate(a), *parts)


def drive_inputs(model, params, scheme, h, n_steps: int | None, batched: bool):
    """(inputs, unpack) for `march`: inputs(ks) gives the step's time-only inputs for
    the step indices ks (t = k h), and unpack(x) the tuple over `scheme.stage_times`
    of the model's drive that `scheme.step` takes.

    A run in any layout but (channels, designs) (one design, or vmapped designs,
    chains or starts) reads the drive from a table of the whole run's stage times, one
    raveled row per step, computed before the loops: that takes the drive's kernels out
    of the chain of dependent steps. A run in the (channels, designs) layout, one whose
    step count is not static (n_steps None) or one whose table would exceed
    TABLE_ELEMENTS numbers (per run; a vmapped run multiplies it by its batch), computes
    the drive inside each step from k. Measured (2026-12-13,
    2 cores, float64, alternating the trees 5 times): one 6 s crawl 37-42 -> 27-32 ms;
    the posterior's 2-chain log-density gradient no measurable change; 2,000 designs
    in the (channels, designs) layout 3.7x slower with the table (its row is sliced
    inside every design-wide kernel), so that layout keeps the drive per step."""

    def at(k):
        return tuple(model.drive(t, params) for t in scheme.stage_times(k * h, h))

    shapes = jax.eval_shape(at, jnp.zeros((), h.dtype))
    width = sum(a.size for a in jax.tree.leaves(shapes))
    if batched or n_steps is None or n_steps * width > TABLE_ELEMENTS:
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
