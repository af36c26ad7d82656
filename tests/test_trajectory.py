"""`models.trajectory`: `integral`, the trapezoidal rule on the saved samples, written as
weights contracted with the samples, against numpy's own trapezoid (independent code);
the angle metrics' refusal of runs that are not a lift's."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from caterjax.models.trajectory import integral


@pytest.mark.parametrize("shape", [(), (3,), (2, 5)])
def test_integral_is_the_trapezoidal_rule_on_uneven_samples(shape):
    rng = np.random.default_rng(len(shape))
    t = np.sort(rng.uniform(0.0, 6.0, 41))  # s, uneven spacing
    y = rng.normal(size=(41, *shape))
    got = np.asarray(integral(jnp.asarray(y), jnp.asarray(t)))
    # float64: the two sum the same 80 products in different orders
    np.testing.assert_allclose(got, np.trapezoid(y, t, axis=0), rtol=0, atol=1e-13)
    assert got.shape == shape


def test_integral_of_one_sample_is_zero_and_of_a_line_exact():
    assert np.asarray(integral(jnp.ones((1, 2)), jnp.zeros(1))).tolist() == [0.0, 0.0]
    t = jnp.linspace(0.0, 2.0, 7)
    # the trapezoidal rule is exact for a linear integrand: int_0^2 (3 t + 1) dt = 8
    assert float(integral(3.0 * t + 1.0, t)) == pytest.approx(8.0, abs=1e-14)


def test_integral_under_vmap_over_designs_matches_one_at_a_time():
    # the sweep's layout: samples (N+1, designs), integrated per design under vmap
    rng = np.random.default_rng(7)
    t = jnp.asarray(np.sort(rng.uniform(0.0, 1.0, 11)))
    y = jnp.asarray(rng.normal(size=(11, 4)))
    batched = jax.vmap(lambda col: integral(col, t), in_axes=1)(y)
    single = [float(integral(y[:, j], t)) for j in range(4)]
    np.testing.assert_allclose(np.asarray(batched), single, rtol=0, atol=1e-14)


def test_time_to_angle_of_a_batch_is_per_design():
    """A simulate_batch Trajectory gives one time per design (found 2026-12-24: it gave
    401 infs and found False), the same as each design's own run."""
    import caterjax as cj

    jax.config.update("jax_enable_x64", True)
    lift, masses = cj.LiftModel(), [1.9, 2.5]
    batch = cj.simulate_batch(lift, cj.LiftParams(M_max=jnp.array(masses)), 1.5)
    times, found = cj.time_to_angle(batch)
    assert times.shape == (2,) and bool(jnp.all(found))
    for i, m in enumerate(masses):
        alone = cj.time_to_angle(cj.simulate(lift, cj.LiftParams(M_max=m), 1.5))[0]
        np.testing.assert_allclose(times[i], alone, rtol=1e-12)


def test_the_angle_metrics_refuse_a_run_that_is_not_a_lift():
    """Found 2026-12-24 (an API pass): peak_angle of a planar run returned the front
    segment's x (0.158 m) as an angle in rad, and time_to_angle a crossing of x1; both
    read the first coordinate, which only a lift's run has as an angle."""
    import caterjax as cj

    planar = cj.simulate(cj.PlanarModel(), cj.PlanarParams(), 0.05)
    crawl = cj.simulate(cj.CrawlModel(), cj.CrawlParams(), 0.05)
    for traj, count in ((planar, 6), (crawl, 2)):
        with pytest.raises(cj.InputError, match=f"this one has {count} "):
            cj.peak_angle(traj)
        with pytest.raises(cj.InputError, match="time_to_angle reads a lift's angle"):
            cj.time_to_angle(traj)
    lift = cj.simulate(cj.LiftModel(), cj.LiftParams(), 1.2)
    assert float(cj.peak_angle(lift)) > math.pi / 2
    assert bool(cj.time_to_angle(lift)[1])
