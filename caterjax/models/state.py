"""The state every model integrates: coordinates, their velocities, temperatures."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


def like(x, ref):
    """x with trailing unit axes appended to match ref's rank: per-channel values
    (k,) shared by every design broadcast against batched states (k, B)."""
    return jnp.reshape(x, jnp.shape(x) + (1,) * (jnp.ndim(ref) - jnp.ndim(x)))


class State(NamedTuple):
    """Model state (a pytree of three arrays).

    q: (n_q,) coordinates: positions x_i in m (crawl) or the angle phi in rad (lift).
    v: (n_q,) their rates: m/s or rad/s.
    T: (n_T,) element temperatures in degC; shape (0,) with instant activation.
    In a batched run (`simulate_batch`) each has a trailing design axis: (n_q, B).
    """

    q: jax.Array
    v: jax.Array
    T: jax.Array
