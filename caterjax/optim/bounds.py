"""Free parameters with bounds, and the transform to an unconstrained space.

Optimisers work on unconstrained z: a two-sided bound is a scaled logistic, a
one-sided bound a log (scaled by the start value), no bound a linear scale. Shared by
fitting (`inference`) and design optimisation (`design`).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from ..models.parameters import NONNEG, NONPOS, POSITIVE


def scale_of(init: float) -> float:
    """The magnitude by which a parameter's unconstrained value is scaled: its init's,
    at least 1e-12, or 1 for an init of 0 (a floor of 1e-12 there made an unbounded
    parameter's gradient in z 1e-12 of its own, and its fit stop at the start)."""
    return max(abs(init), 1e-12) if init != 0 else 1.0


@dataclasses.dataclass(frozen=True)
class FreeParameter:
    """A fitted parameter: its name, starting value and bounds (same units)."""

    name: str
    init: float
    lower: float = -math.inf
    upper: float = math.inf
    prior: tuple | None = None  # ("normal" | "lognormal", a, b), see inference.posterior

    def check(self, where: str = "free", field: str | None = None) -> None:
        """InputError unless init is finite and lies strictly between the bounds; the
        messages name the fields after `field`, its table as the recipe or spec writes
        it (default f"{where}.{name}": free.R_s; a trace's time offset, a free parameter
        named time_offset.EXPERIMENT, is written measurement[0].time_offset)."""
        p = field or f"{where}.{self.name}"
        for key in ("init", "lower", "upper"):  # from Python: a str failed in math
            value = getattr(self, key)
            try:
                number = None if isinstance(value, (str, bool)) else float(value)
            except (TypeError, ValueError):
                number = None
            if number is None or math.isnan(number):
                raise InputError(
                    f"{p}.{key} = {value!r} is not allowed: a number"
                    + (" (a bound may be -inf or inf)" if key != "init" else "")
                )
        lo, hi, x0 = float(self.lower), float(self.upper), float(self.init)
        if not math.isfinite(x0):
            raise InputError(f"{p}.init = {x0!r} is not allowed: finite only")
        if not lo < hi:
            raise InputError(
                f"{p}.lower = {lo!r} and {p}.upper = {hi!r} are reversed or equal;"
                " allowed: lower < upper"
            )
        if not lo < x0 < hi:
            raise InputError(
                f"{p}.init = {x0!r} is not allowed: it must lie strictly between"
                f" {p}.lower = {lo!r} and {p}.upper = {hi!r}"
            )
        # between two bounds a value moves in steps of about (upper - lower) eps: from
        # -1.7e308 to 0 they are 4e292, and init = -0.01 maps onto the bound itself
        z = Transform((self,)).to_unconstrained([x0])
        if not np.isfinite(z).all():
            step = 2 * half_span(lo, hi) * np.finfo(float).eps
            raise InputError(
                f"{p}.lower = {lo!r} and {p}.upper = {hi!r} are too far apart for"
                f" {p}.init = {x0!r}: between them a value moves in steps of"
                f" {step:.2g}, and init falls on a bound; allowed: bounds closer"
                " together, or one bound only"
            )


def default_bounds(params_type, name: str) -> tuple[float, float]:
    """Bounds implied by a parameter's allowed range: > 0 or >= 0 -> (0, inf), etc."""
    allowed = params_type.info(name)["allowed"]
    if allowed in (POSITIVE, NONNEG):
        return 0.0, math.inf
    if allowed == NONPOS:
        return -math.inf, 0.0
    return -math.inf, math.inf


def check_in_range(param: FreeParameter, params_type, where: str = "free") -> None:
    """InputError unless both bounds of `param` lie within its parameter's allowed
    range (`default_bounds`; a bound may be the range's end: the transform never
    reaches it). Messages name f"{where}.{name}.lower" as the recipe or spec writes it."""
    lo, hi = default_bounds(params_type, param.name)
    for key in ("lower", "upper"):
        value = getattr(param, key)
        if not lo <= value <= hi:
            raise InputError(
                f"{where}.{param.name}.{key} = {value!r} is not allowed: {param.name}"
                f" must be {params_type.allowed_text(param.name)}, so its bounds must"
                f" lie within [{lo:g}, {hi:g}]"
            )


def half_span(lo, hi):
    """(hi - lo) / 2, finite for any finite bounds: hi - lo itself overflows from
    -1.7e308 to 1.7e308. Halving is exact (for normal numbers), so each operation of
    a formula written with it rounds as that of the formula with hi - lo; inside a
    larger compiled program XLA may fuse them differently (measured 2026-12-22:
    fit/synthetic_crawl_instant.toml's values moved in the 14th digit, and one of its
    starts took 39 iterations instead of 59)."""
    return hi / 2 - lo / 2


def mapped(xp, z, sig, grow, lo, hi, scale, has_lo, has_hi):
    """The transform's one formula in array library xp (jax.numpy or numpy), given
    sig = sigmoid(z) and grow = scale e^z: lo + (hi - lo) sig with two bounds (written
    with `half_span`), lo + grow or hi - grow with one, scale z with none."""
    return xp.where(
        has_lo & has_hi,
        2 * (lo / 2 + half_span(lo, hi) * sig),
        xp.where(has_lo, lo + grow, xp.where(has_hi, hi - grow, scale * z)),
    )


@jax.jit
def physical(z, lo, hi, scale, has_lo, has_hi):
    """Physical values of unconstrained z (p,) (`mapped`). Jitted: one program where
    it is called outside a compiled run, not one per operation."""
    return mapped(
        jnp, z, jax.nn.sigmoid(z), scale * jnp.exp(z), lo, hi, scale, has_lo, has_hi
    )


class Transform:
    """Maps unconstrained z (p,) to physical values (p,) and back, per parameter."""

    def __init__(self, free: tuple[FreeParameter, ...]):
        self.free = free
        self.lower = np.array([f.lower for f in free])
        self.upper = np.array([f.upper for f in free])
        self.scale = np.array([scale_of(f.init) for f in free])
        self.has_lo = np.isfinite(self.lower)
        self.has_hi = np.isfinite(self.upper)

    def to_physical(self, z):
        lo = np.where(self.has_lo, self.lower, 0.0)
        hi = np.where(self.has_hi, self.upper, 0.0)
        return physical(z, lo, hi, self.scale, self.has_lo, self.has_hi)

    def physical_and_slope(self, z) -> tuple[np.ndarray, np.ndarray]:
        """(physical values, dp/dz) of unconstrained z (..., p), in numpy: for the
        optimiser's host-side chain rule (`inference.problem.Problem.fit_jacobian`).
        The logistic's slope is e^-|z| / (1 + e^-|z|)^2, free of cancellation."""
        z = np.asarray(z, dtype=float)
        e = np.exp(-np.abs(z))
        sig = np.where(z >= 0, 1 / (1 + e), e / (1 + e))
        with np.errstate(over="ignore", invalid="ignore"):
            grow = self.scale * np.exp(z)
        lo = np.where(self.has_lo, self.lower, 0.0)
        hi = np.where(self.has_hi, self.upper, 0.0)
        p = mapped(np, z, sig, grow, lo, hi, self.scale, self.has_lo, self.has_hi)
        both = self.has_lo & self.has_hi
        slope = np.where(
            both,
            half_span(lo, hi) * (2 * e / (1 + e) ** 2),
            np.where(self.has_lo, grow, np.where(self.has_hi, -grow, self.scale)),
        )
        return p, slope

    def to_unconstrained(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        lo = np.where(self.has_lo, self.lower, 0.0)
        hi = np.where(self.has_hi, self.upper, 1.0)
        # only the branch of each parameter's bounds is kept: the others may overflow
        # (an upper bound of 1.7e308 over a small scale) or divide by zero
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            u = (p / 2 - lo / 2) / half_span(lo, hi)
            both = np.log(u) - np.log1p(-u)
            above = np.log((p - lo) / self.scale)
            below = np.log((hi - p) / self.scale)
        free = p / self.scale
        return np.where(
            self.has_lo & self.has_hi,
            both,
            np.where(self.has_lo, above, np.where(self.has_hi, below, free)),
        )
