"""IMEX Euler: semi-implicit (symplectic) Euler with the stiff part implicit.

    v_{n+1} = v_n + h (a_E(t_n, y_n) + a_I(t_{n+1}, q_n, v_{n+1}))
    q_{n+1} = q_n + h v_{n+1},   T_{n+1} = T_n + h dT/dt(t_n, y_n)

First order and stable at any step in the stiff friction (the model's implicit solve),
cheaper per step than ARS(2,2,2) but far less accurate: a reference scheme for the
convergence-order tests and for quick, rough runs.
"""

from __future__ import annotations

import dataclasses

import jax

from ..models.state import State


@dataclasses.dataclass(frozen=True)
class IMEXEuler:
    """First-order IMEX scheme (one implicit solve per step)."""

    name = "imex_euler"
    order = 1

    def unsupported(self, model) -> str | None:
        """Why `model` cannot run with this scheme: never (every model has the
        protocol's implicit_solve)."""
        return None

    def stage_times(self, t, h):
        """The times (s) at which a step from t reads the model's drive."""
        return t, t + h

    def step(
        self, model, params, drives, y: State, h
    ) -> tuple[State, tuple[jax.Array, jax.Array]]:
        """One step of size h (s) from state y; drives: the model's drive at each of
        `stage_times`. Returns the new state and the increments (dq, dT) of the
        coordinates and temperatures."""
        d1, d2 = drives
        a, r = model.explicit_rates(d1, y, params)
        v = model.implicit_solve(d2, y.q, y.v + h * a, h, params)
        return State(y.q + h * v, v, y.T + h * r), (h * v, h * r)
