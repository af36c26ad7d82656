"""Constraints on a design's metrics: what sweeps mark and design optimisation enforces.

A spec's `[constraint.METRIC]` table gives `lower` and/or `upper` (the metric's unit),
e.g. `[constraint.slip_1] upper = 0.01` keeps the front segment's slip while anchored
below 1 cm. A sweep marks each row `feasible` (1 when every constraint holds) and picks
its best design among the ok, feasible rows. Design optimisation adds a quadratic
exterior penalty to its scaled objective,

    loss = -+objective / |objective(start)| + WEIGHT * sum_c (violation_c / scale_c)^2,

with violation_c the distance outside [lower, upper] and scale_c the bound's magnitude
(or 1 for a bound at 0), so a design that violates a constraint by 10 % of its bound
costs WEIGHT * 0.01 = 1, as much as doubling the objective. The report says at the
best design which constraints hold.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

WEIGHT = 100.0
KEYS = ("lower", "upper")


@dataclasses.dataclass(frozen=True)
class Constraint:
    """metric in [lower, upper] (either may be infinite), in the metric's unit."""

    metric: str
    lower: float = -math.inf
    upper: float = math.inf

    def _scale(self, bound: float) -> float:
        return abs(bound) if bound != 0 and math.isfinite(bound) else 1.0

    def penalty(self, value):
        """(violation / scale)^2 summed over both sides; traceable."""
        low = jnp.maximum(self.lower - value, 0.0) / self._scale(self.lower)
        high = jnp.maximum(value - self.upper, 0.0) / self._scale(self.upper)
        return low**2 + high**2

    def holds(self, value):
        """Whether value lies within [lower, upper] (NaN: does not hold)."""
        return (value >= self.lower) & (value <= self.upper)

    def text(self) -> str:
        parts = []
        if math.isfinite(self.lower):
            parts.append(f"{self.metric} >= {self.lower:g}")
        if math.isfinite(self.upper):
            parts.append(f"{self.metric} <= {self.upper:g}")
        return " and ".join(parts)


def read_constraints(reader_type, source, tables: dict, allowed: tuple[str, ...]):
    """`[constraint.NAME]` tables -> Constraints; errors name the spec and field."""
    out = []
    for name, table in tables.items():
        r = reader_type(source, f"constraint.{name}", table, KEYS)
        if name not in allowed:
            r.fail(
                f"constraint.{name}: {name!r} is not a metric of this run; allowed:"
                f" {', '.join(allowed)}"
            )
        if not table:
            r.fail(f"constraint.{name} needs lower and/or upper")
        c = Constraint(
            name, r.get("lower", float, -math.inf), r.get("upper", float, math.inf)
        )
        if not c.lower <= c.upper:
            r.fail(f"constraint.{name}: lower = {c.lower!r} > upper = {c.upper!r}")
        out.append(c)
    return tuple(out)


def penalty(constraints, metrics: dict):
    """WEIGHT * sum of the constraints' penalties at these metrics (traceable)."""
    total = 0.0
    for c in constraints:
        total = total + c.penalty(metrics[c.metric])
    return WEIGHT * total


def feasible(constraints, metrics: dict):
    """Whether every constraint holds (elementwise over designs)."""
    ok = True
    for c in constraints:
        ok = ok & c.holds(metrics[c.metric])
    return ok
