"""The state every model integrates: coordinates, their velocities, temperatures."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..errors import InputError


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


def check_dtype(dtype):
    """The run's float type: float32 or float64 (None: JAX's default float); float64
    only with jax_enable_x64 (InputError otherwise, not a silent float32 run)."""
    if dtype is None:
        return jnp.dtype(jnp.result_type(float))
    try:
        chosen = jnp.dtype(dtype)
    except TypeError:  # a name numpy does not know, e.g. "float99"
        chosen = None
    # `is None` first: a numpy dtype compares equal to None (np.dtype(None) is float64)
    if chosen is None or chosen not in (jnp.dtype("float32"), jnp.dtype("float64")):
        raise InputError(
            f"dtype = {dtype!r} is not allowed: float32 or float64 (or None: JAX's"
            " default float)"
        )
    if chosen.itemsize > jnp.dtype(jnp.result_type(float)).itemsize:
        # JAX would compute it in float32, warning deep inside the run
        raise InputError(
            f"dtype = {chosen.name!r} needs float64 enabled:"
            " jax.config.update('jax_enable_x64', True) before any JAX work (the"
            " command line does); allowed without it: float32 or None"
        )
    return chosen
