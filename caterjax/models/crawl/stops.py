"""The links' stroke limits: two smooth hard stops per link (docs/model.md 3.3).

A link cannot stretch or compress without bound: the springs reach their maximum
deformation and the segments touch. The stops have the form of the lift's floor: a
softplus spring of stiffness k_s and smoothing length s_s beyond e_min and e_max, with
damping c_s while engaged. They are explicit (omega = sqrt(2 k_s / m) = 100 rad/s at
the defaults, well resolved by the default step) and, at the defaults, a safety net:
they change the 6 s default crawl by less than 1e-9 m.
"""

from __future__ import annotations

import jax.numpy as jnp

from ..smoothing import sigmoid, softplus_sigmoid


def stop_contact(e, params):
    """Engagement of the two stroke stops of links with extension e (m): each term is
    ~1 beyond its stop, ~0 inside (width s_s). Returns (compression side, extension)."""
    return (
        sigmoid((params.e_min - e) / params.s_s),
        sigmoid((e - params.e_max) / params.s_s),
    )


def stop_force(e, de, params):
    """Force (N) of the smooth stroke stops on links with extension e (m) and rate de
    (m/s), pushing the segments apart (positive) at e_min and together at e_max:

        k_s s_s [sp((e_min - e)/s_s) - sp((e - e_max)/s_s)] - c_s de [contact terms]

    Each stop's softplus and sigmoid come from one exponential (`softplus_sigmoid`),
    and both stops of every link are evaluated as one array: this runs twice per step,
    and on XLA's CPU backend every separately evaluated term was a kernel of its own.
    Measured (2026-12-14, 2 cores, three alternating pairs of processes): one 6 s crawl
    in float64, the fastest of 40 calls, 13.9-14.2 -> 11.2-12.2 ms; 4,000 designs in
    the batched layout, float32, 106-110 -> 85-89 ns per design-step.
    """
    s = params.s_s
    sp, sg = softplus_sigmoid(jnp.stack([(params.e_min - e) / s, (e - params.e_max) / s]))
    return params.k_s * s * (sp[0] - sp[1]) - params.c_s * de * (sg[0] + sg[1])
