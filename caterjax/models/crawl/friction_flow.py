"""The crawl's friction flow under a frozen load (docs/model.md 8.6).

Per segment, with the load a (m/s^2: the link forces over the mass) held constant over a
step of h s, the velocity follows v' = a - mu g tanh(v / v_s). In u = v / v_s, the time
tau = kappa t (kappa = mu g / v_s) and alpha = a / (mu g) this is

    u' = alpha - tanh u,

which backward Euler gets wrong by up to mu g h in velocity whenever the friction's sign
switches inside a step (docs/model.md 8.4.1). Its travel time has a closed form. Flip
the sign (s = sign(alpha - tanh u0), w = s u, A = s alpha) so that w increases; with
a = A - 1, b = A + 1, E = e^{2w}:

    tau(w) = (w - w0) / b + [ln(a E + b) - ln(a E0 + b)] / (a b).

In x = 2 w - c, c = ln(b / |a|) (x = 0 is the sticking equilibrium w = atanh A), and
beta = |a| / 2, finding w(tau) is one scalar equation:

    sliding (A >= 1):   beta x + ln(1 + e^x) = R = beta x0 + ln(1 + e^{x0}) + |a| b tau
    sticking (A < 1):  -beta x + ln(1 - e^x) = R = -beta x0 + ln(1 - e^{x0}) - |a| b tau
                       (x < 0).

Each side is linear in x plus a logarithm L(x). Where |L'| < beta (far from the
equilibrium, or sliding fast) the equation is solved as it stands; where |L'| > beta, as
x = L^-1(R -+ beta x), which is then nearly linear. Two Halley steps in the dominant form
from the asymptotic start, then one Newton step (`flow_root`, whose derivative is
defined as the implicit function's at the root, as `friction_root`'s is).
Measured on the 1.2 million (u0, alpha, tau) of 200 random 6 s crawls at 2e-3 s
(against bisection of the travel time): float32 99.99 % within 9.0e-7 of u, the worst
2.0e-4 relative; with one Halley step the worst was 1.8e-2.

In float64 the start and the Halley steps run in float32 and one float64 Halley step
follows (since 2026-12-18, tenth session): 1.24x faster per exact_flow step, and more
accurate, since from float32's root one step converges where two from the asymptotic
start did not always: on 600 random flows worst 2.8e-13 relative to scipy's DOP853
(rtol 1e-13), where the all-float64 iteration used until then was within 3.3e-15 on
99.99 % of the 1.2 million above but up to 4.2e-6 off on the rest (docs/model.md 8.6).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..parameters import G_GRAVITY

# |A - 1| and A + 1 are kept at least CLAMP eps, and a sticking segment CLAMP eps / 2
# below its equilibrium in u. The clamp moves the equilibrium of a load within it of
# the friction limit (c = ln(b / |a|) grows without bound as A -> 1), so it must be
# small: with sqrt(eps) (3.5e-4 in float32) the equilibrium of a load at 1 - 1e-5 of
# the limit is u = ln(2 / 3.5e-4) / 2 = 4.3 instead of atanh(1 - 1e-5) = 6.1, and one of
# 100 random 6 s crawls was 1.2e-4 m off in float32 at every step from 1e-3 to
# 6.25e-5 s (`tests/test_exact_flow.py`). Measured (2026-12-18)
# on the 1.2 million flows of 200 random crawls (module docstring; float64 with the
# all-float64 iteration of then): with 4 eps 99.99 % are within 3.3e-15 (float64) and
# 9.0e-7 (float32) of u, against 7.5e-9 and 1.7e-4 with sqrt(eps); the worst, 4.2e-6
# and 2.0e-4, are not the clamp's (the same with 1 and 64 eps).
CLAMP = 4.0

# Halley steps before the final Newton step. On 200 random 6 s crawls one already gave
# the exact flow's errors to the digits shown (docs/model.md 8.6); two make every flow
# converge (see above), which its implicit-function derivative assumes.
HALLEY_STEPS = 2


def _logs(y, slide, inverted, tiny):
    """The one expm1 and one log that L(y) (inverted False) or L^-1(y) (True) needs,
    without overflow or cancellation: (em = e^{-|y|} - 1, m = 1 - e^{-|y|} floored at
    tiny, L's argument 1 + e^{-|y|} or 1 - e^y, the log of L's or L^-1's argument)."""
    em = jnp.expm1(-jnp.abs(y))
    m = jnp.maximum(-em, tiny)
    inner = jnp.where(slide, 2.0 + em, -em)
    return em, m, inner, jnp.log(jnp.where(inverted, m, inner))


def _slope(y, slide, em, inner):
    """L'(y) from `_logs`' pieces."""
    return jnp.where(y > 0, 1.0, 1.0 + em) / jnp.where(slide, inner, em)


def _inverse_slope(z, m):
    """P = dL^-1/dz from `_logs`' pieces."""
    return jnp.where(z > 0, 1.0, m - 1.0) / m


def _log_part(x, slide, tiny):
    """L(x) = ln(1 + e^x) (sliding) or ln(1 - e^x) (sticking, x < 0), and L'(x)."""
    em, _, inner, lg = _logs(x, slide, False, tiny)
    return jnp.where(x > 0, x, 0.0) + lg, _slope(x, slide, em, inner)


def _log_inverse(z, tiny):
    """L^-1(z) = ln(e^z - 1) (sliding, z > 0) or ln(1 - e^z) (sticking, z < 0)."""
    return jnp.maximum(z, 0.0) + _logs(z, False, True, tiny)[3]


def _cap(slide, dtype):
    """The largest x allowed: none sliding; sticking CLAMP eps below the equilibrium
    x = 0 (CLAMP eps / 2 in u), which keeps ln(1 - e^x) finite."""
    return jnp.where(slide, jnp.inf, -CLAMP * jnp.finfo(dtype).eps).astype(dtype)


def _halley(f, fp, fpp):
    """Halley's correction, Newton's where Halley's denominator is not the larger."""
    den = 2 * fp * fp - f * fpp
    return jnp.where(den > fp * fp, 2 * f * fp / den, f / fp)


def _halley_step(x, R, sb, slide, cap, log_form, tiny):
    """One safeguarded Halley step in the form `log_form` chooses: one expm1 and one log,
    at x for the form as it stands, at z = R - sb x for the inverted one."""
    x = jnp.minimum(x, cap)
    z = R - sb * x
    y = jnp.where(log_form, z, x)
    em, m, inner, lg = _logs(y, slide, log_form, tiny)
    # as it stands: f = sb x + L(x) - R
    dL = _slope(y, slide, em, inner)
    f, fp = sb * x + jnp.where(y > 0, x, 0.0) + lg - R, sb + dL
    x_as = x - _halley(f, fp, dL * (1 - dL))
    # inverted: H = x - L^-1(z), dL^-1/dz = P
    P = _inverse_slope(y, m)
    H = x - (jnp.maximum(z, 0.0) + lg)
    x_inv = x - _halley(H, 1 + sb * P, -sb * sb * (P - P * P))
    return jnp.where(log_form, x_inv, x_as)


def _linear_start(R, sb, slide):
    """The linear part's root R / sb, an upper bound of x (sliding also the root with
    L replaced by its tangent at 0, ln 2 + x / 2, which lies below it)."""
    return jnp.where(slide, jnp.minimum(R / sb, (R - jnp.log(2.0)) / (sb + 0.5)), R / sb)


def _root(R, sb, slide, cap):
    """x below cap with sb x + L(x) = R, in R's float: the start and HALLEY_STEPS Halley
    steps (no derivatives). Returns x and the form used (log_form)."""
    tiny = jnp.finfo(R.dtype).tiny
    sign = jnp.where(slide, 1.0, -1.0).astype(R.dtype)
    # the crossover x_c where |L'(x_c)| = beta: e^{x_c} = beta / (1 - sb). Sliding with
    # beta >= 1/2 the form as it stands is used throughout: its slope beta + L'(x),
    # 0 < L' < 1, varies by at most a factor 3
    has_c = sb < 0.5
    omb = jnp.where(has_c, 1 - sb, 1.0)
    xc = jnp.log(sign * sb / omb)
    r_c = sb * xc - jnp.log(omb)  # R at x_c
    log_form = has_c & (jnp.where(slide, R - r_c, r_c - R) > 0)

    # start: the linear part alone (an upper bound of the root), or near the crossover
    # the log part inverted with the linear part frozen at x_c, whichever is smaller
    # (sliding, the tangent of beta x + ln(1 + e^x) at 0 lies below it: another bound)
    x_lin = _linear_start(R, sb, slide)
    zc = R - sb * xc
    x_log = jnp.where(sign * zc > 0, _log_inverse(zc, tiny), jnp.inf)
    near = log_form | (has_c & (jnp.abs(x_lin - xc) < 3))
    x = jnp.where(near, jnp.minimum(x_log, x_lin), x_lin)
    for _ in range(HALLEY_STEPS):
        x = _halley_step(x, R, sb, slide, cap, log_form, tiny)
    return jnp.minimum(x, cap), log_form


@jax.custom_jvp
def flow_root(R, sb, slide):
    """x with sb x + L(x) = R below the cap (`_cap`), and L'(x) there: the start, the
    Halley steps and a last Newton step, in R's float (float64: mostly float32, see
    below). Shapes broadcast; slide is boolean. The derivative is defined as the
    implicit function's at the root, dx = (dR - x dsb) / (sb + L'(x)) (0 at the cap),
    and L''(x) dx = L'(1 - L') dx for L'(x); made of this function's own outputs, it
    can be differentiated again. Until 2026-12-24 the last Newton step held the iterate
    and its slope constant instead: right to first order only (jax.hessian of a
    crawl's travel came out 5e4 times too large)."""
    dtype = R.dtype
    tiny = jnp.finfo(dtype).tiny
    cap = _cap(slide, dtype)
    if dtype == jnp.float64:
        # the root in float32 (its transcendentals are 2-5x cheaper than float64's on
        # the CPU), then one float64 Halley step from it: cubic convergence from float32's
        # 1e-7 gives float64's precision (docs/model.md 8.6). Where float32 would
        # overflow (|R| near its range: |u| of 1e37 and more, a run far past any physical
        # speed) the float64 linear start is used, whose Halley step there is exact
        # (L is linear far from the equilibrium)
        low = jnp.float32
        inside = jnp.abs(R) < jnp.finfo(low).max / 16
        x, log_form = _root(
            jnp.where(inside, R, 0.0).astype(low), sb.astype(low), slide, cap.astype(low)
        )
        x = x.astype(dtype)
        inside = inside & jnp.isfinite(x)
        x = jnp.where(inside, x, _linear_start(R, sb, slide))
        x = _halley_step(x, R, sb, slide, cap, log_form & inside, tiny)
    else:
        x, log_form = _root(R, sb, slide, cap)
    x = jnp.minimum(x, cap)
    L, dL = _log_part(x, slide, tiny)
    return jnp.minimum(x - (sb * x + L - R) / (sb + dL), cap), dL


@flow_root.defjvp
def _flow_root_jvp(primals, tangents):
    R, sb, slide = primals
    dR, dsb, _ = tangents
    x, dL = flow_root(R, sb, slide)
    free = x < _cap(slide, R.dtype)
    dx = jnp.where(free, (dR - x * dsb) / (sb + dL), 0.0)
    return (x, dL), (dx, dL * (1 - dL) * dx)


def flow_u(u0, alpha, tau):
    """u(tau) of u' = alpha - tanh u from u0 (dimensionless; shapes broadcast; tau >= 0)."""
    dtype = jnp.result_type(u0, alpha, tau)
    tiny = jnp.finfo(dtype).tiny
    eps = CLAMP * jnp.finfo(dtype).eps  # keeps |A - 1|, A + 1 > 0 (c finite)
    s = jnp.where(alpha >= jnp.tanh(u0), 1.0, -1.0).astype(dtype)
    w0, A = s * u0, s * alpha
    slide = A >= 1
    sign = jnp.where(slide, 1.0, -1.0).astype(dtype)
    aa = jnp.maximum(jnp.abs(A - 1), eps)
    # A + 1 > 0 since A > tanh w0 >= -1, but it is 0 when tanh w0 rounds to -1 and the
    # load equals the friction: a segment sliding against a load that balances it
    b = jnp.maximum(A + 1, eps)
    sb = sign * 0.5 * aa  # +-beta
    c = jnp.log(b / aa)
    x0 = jnp.minimum(2 * w0 - c, _cap(slide, dtype))
    R = sb * x0 + _log_part(x0, slide, tiny)[0] + 2 * sb * b * tau
    x, _ = flow_root(R, sb, slide)
    return s * 0.5 * (x + c)


def friction_flow(v0, a, h, mu, v_s):
    """v(h) (m/s) of v' = a - mu g tanh(v / v_s) from v0 with the load a (m/s^2) held
    constant: per segment, exact to the iterations' accuracy. Shapes broadcast; h in s.
    Without friction (mu = 0) it is v0 + a h."""
    scale = mu * G_GRAVITY
    free = scale <= 0
    scale = jnp.where(free, 1.0, scale)  # (no division by zero, in value or derivative)
    return jnp.where(free, v0 + a * h, v_s * flow_u(v0 / v_s, a / scale, h * scale / v_s))
