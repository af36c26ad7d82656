"""Priors of the free parameters in the unconstrained z of `optim.bounds.Transform`
(the posterior module's doc states what each means in physical units): the log
Jacobian |dp/dz|, the log prior density and its one-line description."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ..optim.bounds import Transform, half_span

PRIOR_KINDS = ("normal", "lognormal")


def log_jacobian(transform: Transform, z):
    """log |dp/dz| per parameter (p,)."""
    lo = np.where(transform.has_lo, transform.lower, 0.0)
    hi = np.where(transform.has_hi, transform.upper, 1.0)
    both = (
        math.log(2)
        + jnp.log(half_span(lo, hi))
        + jax.nn.log_sigmoid(z)
        + jax.nn.log_sigmoid(-z)
    )
    one = jnp.log(transform.scale) + z
    free = jnp.log(transform.scale) + 0.0 * z
    return jnp.where(
        transform.has_lo & transform.has_hi,
        both,
        jnp.where(transform.has_lo | transform.has_hi, one, free),
    )


def log_prior(free, transform: Transform):
    """log prior density in z (up to a constant): z (p,) -> scalar."""
    kinds = [f.prior[0] if f.prior else "bounds" for f in free]
    mu = np.array([f.prior[1] if f.prior else 0.0 for f in free])
    sd = np.array([f.prior[2] if f.prior else 1.0 for f in free])
    is_normal = np.array([k == "normal" for k in kinds])
    is_lognormal = np.array([k == "lognormal" for k in kinds])
    explicit = is_normal | is_lognormal
    log_mu = np.log(np.where(is_lognormal, mu, 1.0))

    def fn(z):
        p = transform.to_physical(z)
        normal = -0.5 * ((p - mu) / sd) ** 2
        safe = jnp.where(is_lognormal, p, 1.0)
        lognormal = -0.5 * ((jnp.log(safe) - log_mu) / sd) ** 2 - jnp.log(safe)
        density = jnp.where(is_normal, normal, jnp.where(is_lognormal, lognormal, 0.0))
        jac = jnp.where(explicit, log_jacobian(transform, z), 0.0)
        return jnp.sum(density + jac)

    return fn


# below this share of its mass within the bounds a prior is refused: the posterior
# would be the truncated tail, piled on a bound (a unit slip: a mean in mm for a
# parameter in m); a normal centred 4.75 sd beyond a bound has 1e-6
LEAST_MASS = 1e-6


def prior_mass(kind: str, a: float, b: float, lower: float, upper: float) -> float:
    """The share of a prior's mass within [lower, upper] (bounds may be infinite):
    "normal" of mean a and sd b, or "lognormal" of median a > 0 and sd of ln b (then
    lower >= 0). Upper tails by erfc, so that a far one is not rounded to 0 - 0."""

    def below(x: float) -> float:  # P(X < x) of the standard normal
        return 0.5 * math.erfc(-x / math.sqrt(2))

    if kind == "lognormal":
        a = math.log(a)
        lower = math.log(lower) if lower > 0 else -math.inf
        upper = math.log(upper) if upper > 0 else -math.inf
    lo, hi = (lower - a) / b, (upper - a) / b
    if lo > 0:  # both in the upper tail: difference of the small tails
        return below(-lo) - below(-hi)
    return below(hi) - below(lo)


def prior_text(f) -> str:
    if f.prior is None:
        lo, hi = f.lower, f.upper
        if math.isfinite(lo) and math.isfinite(hi):
            return f"flat in logit((p - {lo:g})/({hi:g} - {lo:g})): ~ 1/((p-lo)(hi-p))"
        if math.isfinite(lo) or math.isfinite(hi):
            b = lo if math.isfinite(lo) else hi
            return f"flat in ln|p - {b:g}|: ~ 1/|p - {b:g}|"
        return "flat in p"
    kind, a, b = f.prior
    if kind == "normal":
        return f"normal(mean {a:g}, sd {b:g}) within the bounds"
    return f"lognormal(median {a:g}, sd of ln {b:g}) within the bounds"
