"""Smooth switching functions (docs/model.md).

All are differentiable in every argument, so switching times and widths can be fitted.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

# jax.nn's sigmoid is the numerically safe form: no overflow for large |z|.
sigmoid = jax.nn.sigmoid


def _log_one_plus(u):
    """log(1 + u) for u in [0, 1], as log(1 + u), not log1p: XLA's CPU backend runs
    log1p as a kernel of its own, outside the fused kernels of a step (measured,
    2026-12-14). The absolute error stays below one rounding of 1 + u (1.1e-16 in
    float64, 6e-8 in float32); only where softplus is itself below that does the
    relative error grow, and a contact force there is negligible."""
    return jnp.log(1 + u)


@jax.custom_jvp
def softplus(z):
    """log(1 + e^z), written max(z, 0) + log(1 + e^-|z|): no overflow for large |z|,
    and (measured, 2026-12-13, XLA CPU) 1.9x faster per crawl step than
    jax.nn.softplus, whose logaddexp form handles infinities the states never reach.
    Derivative: sigmoid(z), exactly."""
    return jnp.maximum(z, 0) + _log_one_plus(jnp.exp(-jnp.abs(z)))


softplus.defjvp(
    lambda primals, tangents: (softplus(*primals), sigmoid(*primals) * tangents[0])
)


@jax.custom_jvp
def softplus_sigmoid(z):
    """(softplus(z), sigmoid(z)) from one exponential u = e^-|z|: max(z, 0) +
    log(1 + u) and (1 or u) / (1 + u). For a smooth contact whose force and engagement
    are both needed (the stroke stops): half the transcendental functions of the two
    separately. Derivatives (sigmoid, sigmoid (1 - sigmoid)) exact everywhere, z = 0
    included, where the kink of e^-|z| would otherwise leak into them."""
    u = jnp.exp(-jnp.abs(z))
    return jnp.maximum(z, 0) + _log_one_plus(u), jnp.where(z >= 0, 1.0, u) / (1 + u)


@softplus_sigmoid.defjvp
def _softplus_sigmoid_jvp(primals, tangents):
    sp, sg = softplus_sigmoid(*primals)
    dz = tangents[0]
    return (sp, sg), (sg * dz, sg * (1 - sg) * dz)


def box(t, t_on, t_off, period, w):
    """Smoothed on/off window, on for t_on <= (t mod period) < t_off.

    box = sum_{k in -1,0,1} [sigmoid((tau + k P - t_on)/w) - sigmoid((tau + k P - t_off)/w)]
    with tau = t mod P. The three images make the window periodic and smooth across the
    wrap at tau = 0. As w -> 0 it tends to the paper's hard 1/0 magnet signal (Fig. 9.A).
    All arguments in seconds; broadcasts.
    """
    tau = jnp.mod(t, period)
    total = 0.0
    for k in (-1.0, 0.0, 1.0):
        shifted = tau + k * period
        total = total + sigmoid((shifted - t_on) / w) - sigmoid((shifted - t_off) / w)
    return total


def phase_windows(t, edges, w, phases=slice(None)):
    """The windows (n, *b) of the n phases of a periodic table at time(s) t (s): phase j
    on from edges[j] to edges[j + 1] (edges (n + 1, *b) in s, edges[0] = 0, edges[n] the
    period P), each its `box` divided by the boxes' sum, so that they add up to 1 (a
    channel on in every phase is on, 1, whatever P and w). `phases` (an index or a
    slice of the n) computes those windows only.

    The boxes telescope to S = sig((tau + P)/w) - sig((tau - 2P)/w), their images at
    k = -1, 0, 1 leaving out the others'. S falls short of 1 where the period is a few
    widths or less: 0.89 at P = 2w, 0.04 at P = w/20 (a lift heated in every phase of
    a 1 ms period never lifted; until 2026-12-25). Computed so, S is 1 in floating point
    once P > 38 w in float64 (17 w in float32; 0.76 s at the default w = 20 ms), where
    the windows stay bitwise box's.
    """
    period = edges[-1]
    tau = jnp.mod(t, period)
    total = sigmoid((tau + period) / w) - sigmoid((tau - 2 * period) / w)
    return box(t, edges[:-1][phases], edges[1:][phases], period, w) / total


def smooth_sign(v, v_s):
    """Smoothed Coulomb sign tanh(v / v_s); v and v_s in m/s."""
    return jnp.tanh(v / v_s)
