"""ARS(2,2,2): the IMEX Runge-Kutta method of Ascher, Ruuth & Spiteri (1997).

A second-order pair whose implicit half is L-stable and stiffly accurate. The stiff,
velocity-only part of each model (crawl: the regularised friction, slope mu_on g / v_s
~ 1e4 1/s; lift: rolling and floor damping) is implicit, through the model's
`implicit_solve`; springs, moments, coordinates and temperatures are explicit.
L-stability makes an anchored segment settle on the correct quasi-static slip however
large the step, which operator splitting does not (docs/model.md "Numerics").

One step from (t, y) with h, gamma = 1 - 1/sqrt(2), delta = 1 - 1/(2 gamma):
  stage 2 at t + gamma h:  q2 = q + gamma h v,      v2 = v + gamma h (a_E(y) + a_I(Y2))
  stage 3 at t + h:        q3 = q + h (delta v + (1-delta) v2)
                           v3 = v + h (delta a_E(y) + (1-delta) a_E(Y2))
                                  + h ((1-gamma) a_I(Y2) + gamma a_I(Y3))
  y_{n+1} = Y3, temperatures with the explicit weights (delta, 1-delta).
"""

from __future__ import annotations

import dataclasses
import math

import jax

from ..models.state import State

GAMMA = 1.0 - 1.0 / math.sqrt(2.0)
DELTA = 1.0 - 1.0 / (2.0 * GAMMA)


@dataclasses.dataclass(frozen=True)
class ARS222:
    """The default scheme: second order, L-stable implicit half."""

    name = "ars222"
    order = 2

    def unsupported(self, model) -> str | None:
        """Why `model` cannot run with this scheme: never (every model has the
        protocol's implicit_solve)."""
        return None

    def stage_times(self, t, h):
        """The times (s) at which a step from t reads the model's drive."""
        return t, t + GAMMA * h, t + h

    def step(
        self, model, params, drives, y: State, h
    ) -> tuple[State, tuple[jax.Array, jax.Array]]:
        """One step of size h (s) from state y; drives: the model's drive at each of
        `stage_times`. Returns the new state and the increments (dq, dT) of the
        coordinates and temperatures over the step (the integrator sums them with
        compensation, `march.compensated`)."""
        d1, d2, d3 = drives
        a1, r1 = model.explicit_rates(d1, y, params)
        q2 = y.q + GAMMA * h * y.v
        v2 = model.implicit_solve(d2, q2, y.v + GAMMA * h * a1, GAMMA * h, params)
        y2 = State(q2, v2, y.T + GAMMA * h * r1)
        # evaluated, not taken from the solve as (v2 - v_hat2) / (gamma h): that
        # difference loses digits in float32 at small steps (measured on 50 random
        # 6 s crawls at dt 2.5e-4 s: max |float32 - float64| 4.1e-5 -> 5.5e-5 m)
        g2 = model.implicit_accel(d2, q2, v2, params)
        a2, r2 = model.explicit_rates(d2, y2, params)
        dq = h * (DELTA * y.v + (1 - DELTA) * v2)
        q3 = y.q + dq
        v_hat = y.v + h * (DELTA * a1 + (1 - DELTA) * a2 + (1 - GAMMA) * g2)
        v3 = model.implicit_solve(d3, q3, v_hat, GAMMA * h, params)
        dT = h * (DELTA * r1 + (1 - DELTA) * r2)
        return State(q3, v3, y.T + dT), (dq, dT)
