"""Frozen-load midpoint with the stiff part's exact flow (docs/model.md 8.6).

ARS(2,2,2) evaluates the crawl's friction at its stage times, so a step in which a
segment's friction changes sign is wrong by up to mu g h in velocity, and that error is
carried while the segment slides (docs/model.md 8.4.1). This scheme holds the explicit
acceleration (springs, link damping, moments) frozen over the step at a midpoint value
and follows the stiff part exactly under it, through the model's `implicit_flow`:

    a1 = a_E(t, y)
    v_m = implicit_solve(t, q, v + h/2 a1, h/2)        (backward Euler to the midpoint)
    y_m = (q + h/4 (v + v_m), v_m, T + h/2 dT/dt(t, y))
    a_m = a_E(t + h/2, y_m)
    v1 = implicit_flow(t + h/2, q_m, v, a_m, h)         (exact under the frozen load a_m)
    q1 = q + h/2 (v + v1),  T1 = T + h dT/dt(t + h/2, y_m)

Second order in the explicit part (the midpoint rule), exact in the stiff part for a
frozen load. The midpoint's velocity enters only through the link damping and q_m, so
backward Euler suffices there (measured: on 200 random 6 s crawls the worst and median
errors at 4e-3, 2e-3 and 1e-3 s were those of the exact flow at the midpoint too, to the
three digits shown).

Models without an exact flow (`Model.has_implicit_flow` False) cannot use it.
"""

from __future__ import annotations

import dataclasses

import jax

from ..models.state import State


@dataclasses.dataclass(frozen=True)
class ExactFlow:
    """Second order; the stiff part exact under the step's frozen explicit load."""

    name = "exact_flow"
    order = 2

    def unsupported(self, model) -> str | None:
        """Why `model` cannot run with this scheme, or None."""
        if model.has_implicit_flow:
            return None
        return f"model {model.name!r} has no exact stiff flow (Model.implicit_flow)"

    def stage_times(self, t, h):
        """The times (s) at which a step from t reads the model's drive."""
        return t, t + 0.5 * h

    def step(
        self, model, params, drives, y: State, h
    ) -> tuple[State, tuple[jax.Array, jax.Array]]:
        """One step of size h (s) from state y; drives: the model's drive at each of
        `stage_times`. Returns the new state and the increments (dq, dT) of the
        coordinates and temperatures."""
        d1, d2 = drives
        a1, r1 = model.explicit_rates(d1, y, params)
        v_mid = model.implicit_solve(d1, y.q, y.v + 0.5 * h * a1, 0.5 * h, params)
        mid = State(y.q + 0.25 * h * (y.v + v_mid), v_mid, y.T + 0.5 * h * r1)
        a2, r2 = model.explicit_rates(d2, mid, params)
        v1 = model.implicit_flow(d2, mid.q, y.v, a2, h, params)
        dq = 0.5 * h * (y.v + v1)
        dT = h * r2
        return State(y.q + dq, v1, y.T + dT), (dq, dT)
