"""`solvers.march`: the nested loops visit every step once, in order, whatever the
split of the step count into loops; `split` avoids a remainder loop where it can."""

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


@pytest.mark.parametrize("n_saves", [1, 3, 7, 12])
@pytest.mark.parametrize("per_save", [1, 2, 5, 7, 10, 13])
def test_every_step_is_taken_once_in_order_and_saved_after_each_block(n_saves, per_save):
    y0 = (jnp.float64(0), jnp.float64(0), jnp.float64(-1))
    final, saved = march(_record, lambda ks: ks**2, y0, n_saves, per_save, jnp.float64)
    # the same recurrence in a plain Python loop
    n, h, last, expected = 0.0, 0.0, -1.0, []
    for k in range(n_saves * per_save):
        n, h, last = n + 1, h * 1.0001 + k + 1e-3 * k**2, k
        if (k + 1) % per_save == 0:
            expected.append((n, h, last))
    np.testing.assert_allclose(np.stack(saved, axis=1), np.array(expected), rtol=1e-14)
    np.testing.assert_allclose(np.array(final), expected[-1], rtol=1e-14)
