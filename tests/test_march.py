"""`solvers.march`: the nested loops visit every step once, in order, whatever the
split of the step count into loops (and with a run-time count of blocks per sample);
`split` avoids a remainder loop where it can; a monitor folds every step's state, not
only the saved ones; the coordinates and temperatures are summed with compensation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import caterjax
from caterjax import CrawlModel, CrawlParams
from caterjax.solvers.march import INNER, LENGTHS, march, monitored, split


@pytest.mark.parametrize("n", range(1, 40))
def test_split_covers_n_and_avoids_a_remainder_where_it_can(n):
    m, q, r = split(n)
    assert q * m + r == n and 0 <= r < m
    divisors = [d for d in LENGTHS if n % d == 0]
    if divisors:
        assert r == 0 and m == divisors[0]
    else:
        assert m == INNER


def _record(y, k, x):
    # the carry is (steps taken, a running hash of the order the indices came in, the
    # last index seen); x is the time-only input of index k
    n, h, _ = y
    return (n + 1, h * 1.0001 + k + 1e-3 * x, k)


def _expected(n_saves, per_save):
    """The recurrence of _record in a plain Python loop: the carries after each block
    of per_save steps."""
    n, h, last, expected = 0.0, 0.0, -1.0, []
    for k in range(n_saves * per_save):
        n, h, last = n + 1, h * 1.0001 + k + 1e-3 * k**2, k
        if (k + 1) % per_save == 0:
            expected.append((n, h, last))
    return np.array(expected)


Y0 = (jnp.float64(0), jnp.float64(0), jnp.float64(-1))


@pytest.mark.parametrize("n_saves", [1, 3, 7, 12])
@pytest.mark.parametrize("per_save", [1, 2, 5, 7, 10, 13])
def test_every_step_is_taken_once_in_order_and_saved_after_each_block(n_saves, per_save):
    final, saved = march(_record, lambda ks: ks**2, Y0, n_saves, per_save, jnp.float64)
    expected = _expected(n_saves, per_save)
    np.testing.assert_allclose(np.stack(saved, axis=1), expected, rtol=1e-14)
    np.testing.assert_allclose(np.array(final), expected[-1], rtol=1e-14)


@pytest.mark.parametrize("per_save", [1, 5, 7])
def test_a_run_time_count_of_blocks_takes_every_step_once_in_order(per_save):
    """repeats r (traced): each sample is r blocks of per_save steps, the steps of the
    static march with per_save * r; one compiled program for every r."""

    @jax.jit
    def run(r):
        return march(_record, lambda ks: ks**2, Y0, 3, per_save, jnp.float64, repeats=r)

    for r in (1, 2, 3, 8):
        final, saved = run(r)
        expected = _expected(3, per_save * r)
        np.testing.assert_allclose(np.stack(saved, axis=1), expected, rtol=1e-14)
        np.testing.assert_allclose(np.array(final), expected[-1], rtol=1e-14)
    assert run._cache_size() == 1


@pytest.mark.parametrize("per_save", [1, 5, 7])
def test_a_monitor_folds_the_state_after_every_step_not_only_the_saved_ones(per_save):
    """The fold (sum and max of the step counter's hash) over every step's state equals
    the plain loop's over all n_saves * per_save states, whatever the save interval;
    the saved states are those without a monitor."""

    def update(acc, y):
        return acc[0] + y[1], jnp.maximum(acc[1], jnp.sin(y[1]))

    step, start, state_of = monitored(_record, Y0, lambda y: y, ((0.0, -2.0), update))
    final, saved = march(
        step, lambda ks: ks**2, start, 4, per_save, jnp.float64, keep=state_of
    )
    expected = _expected(4 * per_save, 1)[:, 1]  # the hash after every step
    np.testing.assert_allclose(
        np.array(final[1]), [expected.sum(), np.sin(expected).max()], rtol=1e-13
    )
    plain = march(_record, lambda ks: ks**2, Y0, 4, per_save, jnp.float64)[1]
    np.testing.assert_array_equal(np.stack(saved, axis=1), np.stack(plain, axis=1))


def test_temperatures_are_summed_with_compensation_in_float32():
    """A thermal crawl (the worst of 40 random designs of tests/test_error_estimate.py's
    thermal box, seed 22) at 2.5e-4 s for 3 s: float32 within 1e-6 m and 1e-3 K of
    float64 (measured 2026-12-24: 6.1e-8 m and 5.9e-5 K with the temperatures
    compensated, `march.compensated`; 4.4e-5 m and 1.8e-2 K without: a temperature of
    ~90 degC has an ulp of 7.6e-6 K in float32, a few hundredths of a kelvin over
    12,000 steps, which the activation carries into the positions)."""
    model = CrawlModel(n_segments=3, activation="thermal")
    params = CrawlParams(
        V=8.398590758750165, R_s=0.5395668349270597, mu_off=0.09468172717693123,
        t_phase=1.0940791137004626, E_d=0.0009186298041695632,
        delta_E=0.026143336158340753, delta_C=-0.04816906666229078,
    )  # fmt: skip
    runs = [
        caterjax.simulate(model, params, 3.0, 2.5e-4, save_every=80, dtype=dtype)
        for dtype in (jnp.float32, jnp.float64)
    ]
    low, high = ((np.asarray(r.q, float), np.asarray(r.T, float)) for r in runs)
    assert high[1].max() > 85.0  # the contractors are hot (90.5 degC)
    np.testing.assert_allclose(low[0], high[0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(low[1], high[1], rtol=0, atol=1e-3)
