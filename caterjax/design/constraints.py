"""Constraints on a design's metrics: what sweeps mark and design optimisation enforces.

A spec's `[constraint.METRIC]` table gives `lower` and/or `upper` (the metric's unit),
e.g. `[constraint.slip_1] upper = 0.01` keeps the front segment's slip while anchored
below 1 cm. A sweep marks each row `feasible` (1 when every constraint holds) and picks
its best design among the ok, feasible rows.

Design optimisation enforces them by an augmented Lagrangian (Rockafellar's form for
inequalities; Nocedal & Wright, "Numerical Optimization", chapter 17). Each side of a
constraint is an inequality g <= 0 with g the signed distance past its bound divided by
the bound's magnitude (1 for a bound at 0), so g = 0.1 is 10 % past it. The scaled
objective gets

    sum_sides (max(0, lam + RHO g)^2 - lam^2) / (2 RHO)

with one multiplier lam >= 0 per side, updated between searches as
lam <- max(0, lam + RHO g). With lam = 0 this is the quadratic penalty
WEIGHT * sum max(0, g)^2 (RHO = 2 WEIGHT), so a design 10 % past a bound costs
WEIGHT * 0.01 = 1, as much as doubling the objective. A penalty alone ends past an
active bound by about (the objective's slope) / RHO; the multiplier takes that slope
over, so the search ends on the bound (within a tolerance, `ctol`).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

WEIGHT = 100.0  # the quadratic penalty's weight, the scaled loss of a 100 % excess
RHO = 2 * WEIGHT  # the augmented Lagrangian's penalty parameter
KEYS = ("lower", "upper")
VIOLATED_NOTE = "violates a constraint"  # a sweep row's status note when not feasible


@dataclasses.dataclass(frozen=True)
class Constraint:
    """metric in [lower, upper] (either may be infinite), in the metric's unit."""

    metric: str
    lower: float = -math.inf
    upper: float = math.inf

    def magnitude(self, bound: float) -> float:
        """|bound|, or 1 for a bound at 0 or infinite: what a side's excess is
        measured in."""
        return abs(bound) if bound != 0 and math.isfinite(bound) else 1.0

    def excess(self, value):
        """(lower side, upper side) signed distances past the bounds, each divided by
        its bound's magnitude: <= 0 where the side holds, -inf for an infinite bound
        (traceable; value a scalar or an array, the sides stacked last)."""
        low = (self.lower - value) / self.magnitude(self.lower)
        high = (value - self.upper) / self.magnitude(self.upper)
        return jnp.stack([low, high], axis=-1)

    def holds(self, value, rtol: float = 0.0):
        """Whether value lies within [lower, upper], widened on each side by rtol times
        the bound's magnitude (NaN: does not hold)."""
        low = self.lower - rtol * self.magnitude(self.lower)
        high = self.upper + rtol * self.magnitude(self.upper)
        return (value >= low) & (value <= high)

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
            r.fail(
                f"constraint.{name}.lower = {c.lower!r} > constraint.{name}.upper ="
                f" {c.upper!r}"
            )
        out.append(c)
    return tuple(out)


def excesses(constraints, metrics: dict):
    """The constraints' scaled excesses (`Constraint.excess`), (..., 2 C): lower and
    upper side of each constraint in turn."""
    if not constraints:
        return jnp.zeros((*jnp.shape(metrics[next(iter(metrics))]), 0))
    return jnp.concatenate([c.excess(metrics[c.metric]) for c in constraints], axis=-1)


def penalty(constraints, metrics: dict, multipliers=None):
    """The augmented Lagrangian's term at these metrics (traceable), multipliers
    (2 C,) one per side (`excesses`' order; default 0: the quadratic penalty)."""
    if not constraints:
        return 0.0
    g = excesses(constraints, metrics)
    lam = jnp.zeros_like(g) if multipliers is None else multipliers
    return jnp.sum(jnp.maximum(lam + RHO * g, 0.0) ** 2 - lam**2) / (2 * RHO)


def updated_multipliers(excess, multipliers):
    """lam <- max(0, lam + RHO g) (numpy, any shape; excess g from `excesses`)."""
    return np.maximum(np.asarray(multipliers) + RHO * np.asarray(excess), 0.0)


def bound_sensitivities(constraints, metrics: dict, multipliers, scale: float, sign):
    """d(optimum)/d(bound) for each constraint's lower and upper bound (objective units
    per metric unit; None for an infinite bound), from the multipliers of the search that
    ended at these metrics. That search's minimiser is stationary for the objective plus
    lam_hat g with lam_hat = max(0, lam + RHO g) (`updated_multipliers`), so lam_hat is
    the multiplier there: relaxing a side by d (its g <= d / |bound|) moves the scaled
    loss sign * objective / scale by -lam_hat d / |bound|. Exact as far as the search
    converged; 0 for a side that is not active."""
    lam = updated_multipliers(np.asarray(excesses(constraints, metrics)), multipliers)
    out = []
    for c, (low, high) in zip(constraints, lam.reshape(-1, 2), strict=True):
        per = {}
        for side, bound, lam_hat, way in (
            ("lower", c.lower, low, 1),
            ("upper", c.upper, high, -1),
        ):
            per[side] = (
                float(way * sign * lam_hat * scale / c.magnitude(bound))
                if math.isfinite(bound) and np.isfinite(lam_hat)
                else None
            )
        out.append(per)
    return out


def feasible(constraints, metrics: dict, rtol: float = 0.0):
    """Whether every constraint holds (elementwise over designs), each bound widened
    by rtol times its magnitude (`Constraint.holds`)."""
    ok = True
    for c in constraints:
        ok = ok & c.holds(metrics[c.metric], rtol)
    return ok
