"""Screening for starts (caterjax/optim/screening.py): where the draws fall, and that
screening finds a basin that starts drawn around the initial guess miss."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from caterjax.optim.bounds import FreeParameter, Transform
from caterjax.optim.engine import Settings, minimize, start_points
from caterjax.optim.screening import draw, screen_starts

jax.config.update("jax_enable_x64", True)

WIDE = FreeParameter("k", init=100.0, lower=1e-3, upper=1e3)  # six decades
NARROW = FreeParameter("d", init=0.1, lower=-0.5, upper=0.5)


def test_draws_are_log_uniform_over_a_wide_range_and_uniform_over_a_narrow_one():
    transform = Transform((WIDE, NARROW))
    points = draw(transform, Settings(screen=4000, seed=3))
    k, d = points[:, 0], points[:, 1]
    assert np.all((k > WIDE.lower) & (k < WIDE.upper))
    assert np.all((d > NARROW.lower) & (d < NARROW.upper))
    # log-uniform: each of the six decades holds 1/6 of the draws (binomial sd 0.6 %)
    decades = np.histogram(np.log10(k), bins=np.arange(-3, 4))[0] / len(k)
    np.testing.assert_allclose(decades, 1 / 6, atol=0.025)
    # uniform: each tenth of the range holds 1/10 (sd 0.5 %)
    tenths = np.histogram(d, bins=np.linspace(-0.5, 0.5, 11))[0] / len(d)
    np.testing.assert_allclose(tenths, 0.1, atol=0.02)
    again = draw(transform, Settings(screen=4000, seed=3))
    np.testing.assert_array_equal(points, again)  # seeded


def test_draws_over_the_whole_float_range_are_finite_and_inside():
    """Bounds -1.7e308..1.7e308, where upper - lower overflows (numpy's uniform then
    drew inf and nan until 2026-12-22)."""
    free = FreeParameter("a", init=1.0, lower=-1.7e308, upper=1.7e308)
    points = draw(Transform((free,)), Settings(screen=200, seed=1))[:, 0]
    assert np.isfinite(points).all() and (np.abs(points) < 1.7e308).all()
    assert points.min() < -1e307 and points.max() > 1e307  # spread over the range


def _two_basins(z, aux):
    # x = log10 k: loss ((x + 2)(x - 2))^2 + 0.1 (x + 2)^2 is 0 at x = -2 (k = 0.01) and
    # has a local minimum of about 1.6 near x = 2 (k = 100, the initial guess)
    k = Transform((WIDE,)).to_physical(z)[0]
    x = jnp.log10(k)
    return jnp.stack([(x + 2) * (x - 2), math.sqrt(0.1) * (x + 2)])


def test_screening_finds_the_basin_that_starts_around_init_miss():
    transform = Transform((WIDE,))
    settings = Settings(starts=4, seed=0, screen=64, max_iter=100)
    plain = start_points(transform, settings)
    screened = screen_starts(_two_basins, transform, settings, aux_width=0)
    assert screened.shape == plain.shape == (4, 1)
    np.testing.assert_array_equal(screened[0], plain[0])  # init kept first

    def best(starts):
        results = minimize(_two_basins, starts, settings, np.zeros((4, 0)))
        return min(results, key=lambda r: r.loss)

    missed, found = best(plain), best(screened)
    k_found = float(transform.to_physical(jnp.asarray(found.z))[0])
    assert missed.loss > 0.5  # the local basin at k ~ 100
    assert found.loss < 1e-12 and abs(k_found - 0.01) < 1e-8


def test_screening_reports_progress_per_batch():
    events = []
    settings = dataclasses.replace(Settings(starts=2), screen=300)
    screen_starts(_two_basins, Transform((WIDE,)), settings, 0, events.append)
    assert [e.done for e in events] == [128, 256, 300]
    assert events[-1].best <= events[0].best
    assert "300/300 points" in str(events[-1])
