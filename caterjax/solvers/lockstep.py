"""A run and its run at twice the step in lockstep, compared after every step of the
latter: the step-doubling error estimate of models whose error is made between the
saved samples (`Model.estimate_every_step`, the planar body).

The plain estimate (`integrate`) compares the two runs at the saved samples only. At a
short impact (the planar body's rolled segment landing, over within about 10 ms) the run
at twice the step can be out of its asymptotic range: its error there is no longer
2^p times the finer run's, and at the samples after the impact the two runs can err
alike, so the estimate missed the true error on 2 of 78 random thermal designs (by
1.11x and 1.46x; docs/planar.md section 8). Compared at every step of the coarse run,
the difference of the two runs during the impact enters the estimate wherever the
samples fall; measured on those 78 designs and 40 instant ones, docs/planar.md
section 8.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .march import (
    compensated,
    deviation,
    drive_inputs,
    lost_parts,
    march,
    monitored,
    tied_to,
)


def march_with_estimate(
    model,
    params,
    scheme,
    y0,
    h,
    inputs,
    unpack,
    n_saves,
    save_every,
    repeats=None,
    monitor=None,
):
    """(final state, saved states, max |q_h - q_2h|, `monitor`'s final acc or None:
    `march.monitored`, over the run at h) of the run at step h (s) from
    state y0, saved after each of n_saves blocks of save_every steps (each block
    `repeats` times, a run-time value, when given; `march`), run in lockstep with the
    same model at 2h: after every second step of the finer run (step indices k = 1, 3,
    ...) the coarser takes one and the two are compared. The difference is the max
    over the coordinates and every such step (per design in the (channels, designs)
    layout: shape q.shape[1:]). inputs and unpack: `drive_inputs` of the run at h; the
    run at 2h computes its drive inside each of its steps. No comparison is made for a
    run of one step (the difference is then NaN); with an odd step count the last
    step has no partner and is not compared."""
    dtype = h.dtype
    big = 2 * h
    at_big = drive_inputs(model, params, scheme, big, None, False)[1]

    def fine_step(y, k, x):
        return scheme.step(model, params, unpack(x), y, h)

    def coarse_step(y, k, x):
        return scheme.step(model, params, at_big(k), y, big)

    fine, coarse = compensated(fine_step), compensated(coarse_step)

    def step(carry, k, x):
        f, c, diff = carry
        f = fine(f, k, x)

        def compare(c_diff):
            c, diff = c_diff
            c = coarse(c, (k - 1) / 2, None)
            return c, jnp.maximum(diff, jnp.max(deviation(f[0].q, c[0].q), axis=0))

        c, diff = jax.lax.cond(
            jnp.mod(k, 2) == 1, compare, lambda c_diff: c_diff, (c, diff)
        )
        return f, c, diff

    lost = lost_parts(y0)
    run, start, state_of = monitored(
        step,
        ((y0, lost), (y0, lost), jnp.zeros(y0.q.shape[1:], dtype)),
        lambda c: c[0][0],
        monitor,
    )
    end, saved = march(
        run, inputs, tied_to(start, params), n_saves, save_every, dtype, state_of, repeats
    )
    diff = (end if monitor is None else end[0])[2]
    steps = n_saves * save_every * (1 if repeats is None else repeats)
    return (
        state_of(end),
        saved,
        jnp.where(steps >= 2, diff, jnp.nan),
        None if monitor is None else end[1],
    )
