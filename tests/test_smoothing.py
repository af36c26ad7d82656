"""Smooth switching functions (docs/model.md): box window and smoothed sign."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from caterjax.models.smoothing import box, phase_windows, sigmoid, smooth_sign, softplus

# (t_on, t_off, period): windows inside, at the start and at the end of the period.
WINDOWS = [(0.0, 1.0, 3.0), (1.0, 2.0, 2.0), (0.25, 0.75, 1.0), (2.0, 5.5, 6.0)]


def hard_box(t, t_on, t_off, period):
    tau = np.mod(t, period)
    return ((tau >= t_on) & (tau < t_off)).astype(float)


def edge_distance(t, t_on, t_off, period):
    """Distance from t to the nearest window edge, edges repeated with the period."""
    tau = np.mod(t, period)
    edges = np.array([e + k * period for e in (t_on, t_off) for k in (-1, 0, 1)])
    return np.min(np.abs(tau[:, None] - edges[None, :]), axis=1)


@pytest.mark.parametrize("window", WINDOWS)
@pytest.mark.parametrize("w", [0.1, 0.02, 3e-3, 1e-3])
def test_box_tends_to_hard_indicator_with_explicit_bound(window, w):
    t_on, t_off, period = window
    t = np.linspace(-2 * period, 3 * period, 4001)
    smooth = np.asarray(box(jnp.asarray(t), t_on, t_off, period, w))
    error = np.abs(smooth - hard_box(t, t_on, t_off, period))
    d = edge_distance(t, t_on, t_off, period)
    # Each of the 6 sigmoids differs from its step by <= exp(-|z|) and the three images
    # pair up so that at most 4 of them contribute, each with |z| >= d / w:
    # |box - indicator| <= 4 exp(-d / w). 1e-14 covers float64 rounding of the sum.
    bound = 4 * np.exp(-d / w) + 1e-14
    assert np.all(error <= bound), float(np.max(error - bound))
    # Away from the edges (d >= 5 % of the period) the window is the hard 0/1 signal
    # to within the bound, which tends to 0 as w -> 0.
    far = d >= 0.05 * period
    assert np.max(error[far]) <= 4 * np.exp(-0.05 * period / w) + 1e-14


@pytest.mark.parametrize("window", WINDOWS)
def test_box_hard_limit_is_reached_as_w_shrinks(window):
    t_on, t_off, period = window
    t = np.linspace(0, period, 1001)
    far = edge_distance(t, t_on, t_off, period) >= 0.05 * period
    errors = [
        float(
            np.max(
                np.abs(np.asarray(box(t, t_on, t_off, period, w)) - hard_box(t, *window))[
                    far
                ]
            )
        )
        for w in (0.1, 0.03, 0.01, 0.003)
    ]
    # Decreasing to essentially 0 (4 exp(-0.05 P / 0.003) <= 2.4e-7 for P >= 1).
    assert all(a >= b for a, b in itertools.pairwise(errors)), errors
    assert errors[-1] <= 2.4e-7


@pytest.mark.parametrize("window", WINDOWS)
@pytest.mark.parametrize("shift", [-2, 1, 3, 10])
def test_box_is_periodic(window, shift):
    t_on, t_off, period = window
    w = 0.02
    t = np.linspace(0, period, 997)
    a = np.asarray(box(jnp.asarray(t), t_on, t_off, period, w))
    b = np.asarray(box(jnp.asarray(t + shift * period), t_on, t_off, period, w))
    # t mod P is exact to ~|t| eps <= 1e-14 s here, times the slope <= 1/(2w) = 25 1/s.
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)


@pytest.mark.parametrize("window", [(0.0, 1.0, 2.0), (1.0, 2.0, 2.0)])
def test_box_is_continuous_across_the_period_wrap(window):
    # A window touching tau = 0 or tau = P: without the k = +-1 images the value would
    # jump by ~1/2 at the wrap. With them it is continuous: the change over 2 eps is at
    # most 2 eps times the largest slope (6 sigmoids, each <= 1/(4w)).
    t_on, t_off, period = window
    w, eps = 0.02, 1e-9
    for k in (0, 1, 2):
        before = float(box(k * period - eps, t_on, t_off, period, w))
        after = float(box(k * period + eps, t_on, t_off, period, w))
        assert abs(before - after) <= 2 * eps * 6 / (4 * w)
        assert abs(before - 0.5) < 1e-6  # on an edge the window is half on


def test_box_is_smooth_in_its_switching_times():
    # Differentiable in t_on, t_off and w with finite, correctly signed derivatives.
    grads = jax.grad(lambda a: box(0.5, a[0], a[1], 2.0, a[2]), argnums=0)(
        jnp.array([0.48, 1.0, 0.02])
    )
    assert np.all(np.isfinite(np.asarray(grads)))
    assert grads[0] < 0  # moving the start later turns the window off at t = 0.5


@pytest.mark.parametrize("v_s", [1e-1, 1e-2, 1e-3, 1e-4])
def test_smooth_sign_tends_to_sign(v_s):
    v = np.concatenate([-np.logspace(-5, 1, 200), np.logspace(-5, 1, 200)])
    s = np.asarray(smooth_sign(jnp.asarray(v), v_s))
    # 1 - tanh|x| = 2 / (exp(2|x|) + 1) <= 2 exp(-2|x|), x = v / v_s; 1e-15 rounding.
    assert np.all(np.abs(s - np.sign(v)) <= 2 * np.exp(-2 * np.abs(v) / v_s) + 1e-15)
    assert np.all(np.abs(s) <= 1.0)
    np.testing.assert_array_equal(np.asarray(smooth_sign(-jnp.asarray(v), v_s)), -s)
    assert float(smooth_sign(0.0, v_s)) == 0.0


def test_smooth_sign_error_shrinks_monotonically_as_v_s_goes_to_zero():
    v = 1e-2
    errors = [1 - float(smooth_sign(v, v_s)) for v_s in (1e-1, 3e-2, 1e-2, 3e-3)]
    assert all(a > b for a, b in itertools.pairwise(errors))
    assert errors[-1] <= 2 * np.exp(-2 * v / 3e-3)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_logistic_and_softplus_are_numerically_safe(dtype):
    z = jnp.asarray([-1e4, -800.0, -50.0, 0.0, 50.0, 800.0, 1e4], dtype)
    s, sp = np.asarray(sigmoid(z)), np.asarray(softplus(z))
    assert np.all(np.isfinite(s)) and np.all(np.isfinite(sp))
    assert s[0] == 0.0 and s[-1] == 1.0 and s[3] == 0.5
    np.testing.assert_allclose(sp[-1], 1e4, rtol=1e-7)
    assert 0.0 <= sp[0] < 1e-30
    assert np.all(np.isfinite(np.asarray(jax.vmap(jax.grad(softplus))(z))))
    assert np.all(np.isfinite(np.asarray(jax.vmap(jax.grad(sigmoid))(z))))


@pytest.mark.parametrize("period_widths", [0.05, 0.5, 2.0, 5.0, 20.0])
def test_phase_windows_add_up_to_one_whatever_the_period(period_widths):
    """Found 2026-12-25: the boxes of a periodic table added up to
    sig((tau + P)/w) - sig((tau - 2P)/w), 0.89 at P = 2w and 0.04 at P = w/20, so a
    channel on in every phase was not on. The windows now add up to 1 (float64
    rounding), and each is its box's share of that sum."""
    w = 0.02
    period = period_widths * w
    edges = jnp.array([0.0, 0.3 * period, 0.5 * period, period])[:, None]
    t = jnp.linspace(0.0, 4 * period, 2001)
    windows = phase_windows(t, edges, w)
    boxes = box(t, edges[:-1], edges[1:], period, w)
    np.testing.assert_allclose(jnp.sum(windows, axis=0), 1.0, rtol=0, atol=1e-14)
    shares = boxes / jnp.sum(boxes, axis=0)
    np.testing.assert_allclose(windows, shares, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("dtype, widths", [("float64", 39.0), ("float32", 18.0)])
def test_phase_windows_are_box_bitwise_for_periods_of_many_widths(dtype, widths):
    """Beyond 38 widths (float64; 17 in float32) the sum is 1 in floating point: the
    gaits and programmes of such periods run exactly as before the normalisation."""
    w = jnp.asarray(0.02, dtype)
    period = widths * 0.02
    edges = jnp.asarray([0.0, 0.5 * period, period], dtype)[:, None]
    t = jnp.linspace(0.0, 3 * period, 3001, dtype=dtype)
    windows = phase_windows(t, edges, w)
    assert windows.dtype == jnp.dtype(dtype)
    assert bool(jnp.all(windows == box(t, edges[:-1], edges[1:], edges[-1], w)))
