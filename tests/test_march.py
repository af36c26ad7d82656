"""`solvers.march`: the nested loops visit every step once, in order, whatever the
split of the step count into loops (and with a run-time count of blocks per sample);
`split` avoids a remainder loop where it can."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from caterjax.solvers.march import INNER, LENGTHS, march, split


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
