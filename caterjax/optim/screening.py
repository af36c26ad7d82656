"""Screening: starts for a rugged least-squares landscape, chosen by evaluating the loss.

Random starts drawn near the initial guess decide the result of a fit whose loss has
several basins (the paper's crawl numbers: 8 starts, and which basin is found depends on
them). Screening evaluates the loss at `screen` seeded random points spread over the
whole box of the bounds, in vmapped batches of forward runs (no derivatives), and
starts the optimiser from the best of them. The draws, per parameter:

- bounds 0 < lower < upper with upper / lower >= WIDE (a scale: a stiffness, a stroke):
  log-uniform between them, so that each decade is sampled alike;
- other two-sided bounds: uniform between them, EDGE of the range in from each end;
- one bound or none: as `engine.start_points` draws them (around init).

The initial guess is always kept as the first start; the remaining starts are the
best-screened points (lowest loss, non-finite losses last).
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from .bounds import Transform, half_span
from .engine import start_points

WIDE = 10.0  # upper / lower at or above which a positive range is sampled in log
EDGE = 1e-3  # fraction of a uniform range kept clear of each bound
BATCH = 128  # points per vmapped evaluation (one compiled program)


@dataclasses.dataclass(frozen=True)
class Screened:
    """Progress report after each batch of screened points."""

    done: int
    total: int
    best: float  # lowest loss so far
    seconds: float

    def __str__(self) -> str:
        return (
            f"  screen: {self.done}/{self.total} points, best loss {self.best:.6g}"
            f"  ({self.seconds:.1f} s, {self.done / max(self.seconds, 1e-9):.0f} points/s)"
        )


def draw(transform: Transform, settings) -> np.ndarray:
    """(settings.screen, p) physical points spread over the bounds (module doc), seeded
    by settings.seed."""
    n = int(settings.screen)
    rng = np.random.default_rng([settings.seed, 1])  # not start_points' stream
    around = start_points(transform, dataclasses.replace(settings, starts=n + 1))[1:]
    physical = np.asarray(jax.vmap(transform.to_physical)(jnp.asarray(around)))
    columns = []
    for j, f in enumerate(transform.free):
        lo, hi = f.lower, f.upper
        if not (math.isfinite(lo) and math.isfinite(hi)):
            columns.append(physical[:, j])
        elif lo > 0 and hi / lo >= WIDE:
            columns.append(np.exp(rng.uniform(math.log(lo), math.log(hi), n)))
        else:
            # uniform within the margins, written with half_span: numpy's uniform
            # computes high - low, which overflows from -1.7e308 to 1.7e308
            a, b = lo + 2 * EDGE * half_span(lo, hi), hi - 2 * EDGE * half_span(lo, hi)
            columns.append(2 * (a / 2 + half_span(a, b) * rng.uniform(0, 1, n)))
    return np.column_stack(columns)


def screen_starts(
    residual_fn, transform: Transform, settings, aux_width: int, progress=None
):
    """(settings.starts, p) unconstrained starts: init first, then the best of
    settings.screen screened points. residual_fn(z, aux) -> (M,), evaluated with aux = 0
    (aux_width columns); `progress`, if given, gets a `Screened` after each batch."""
    n = int(settings.screen)
    points = draw(transform, settings)
    z = np.stack([transform.to_unconstrained(p) for p in points])
    aux = jnp.zeros((BATCH, aux_width))

    @jax.jit
    def losses(block):
        r = jax.vmap(residual_fn)(block, aux)
        return 0.5 * jnp.sum(r * r, axis=1)

    t0 = time.perf_counter()
    values = []
    for start in range(0, n, BATCH):
        block = z[start : start + BATCH]
        padded = np.concatenate([block, np.repeat(block[-1:], BATCH - len(block), 0)])
        values.append(np.asarray(losses(jnp.asarray(padded)))[: len(block)])
        if progress:
            done = np.concatenate(values)
            best = float(np.min(np.where(np.isfinite(done), done, np.inf)))
            progress(Screened(len(done), n, best, time.perf_counter() - t0))
    loss = np.concatenate(values)
    order = np.argsort(np.where(np.isfinite(loss), loss, np.inf), kind="stable")
    init = transform.to_unconstrained([f.init for f in transform.free])
    return np.vstack([init[None], z[order[: settings.starts - 1]]])
