"""The state every model integrates: coordinates, their velocities, temperatures."""

from __future__ import annotations

from typing import NamedTuple

import jax


class State(NamedTuple):
    """Model state (a pytree of three arrays).

    q: (n_q,) coordinates: positions x_i in m (crawl) or the angle phi in rad (lift).
    v: (n_q,) their rates: m/s or rad/s.
    T: (n_T,) element temperatures in degC; shape (0,) with instant activation.
    """

    q: jax.Array
    v: jax.Array
    T: jax.Array
