"""`models.trajectory`: `integral`, the trapezoidal rule on the saved samples, written as
weights contracted with the samples, against numpy's own trapezoid (independent code);
the angle metrics' refusal of runs that are not a lift's."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from caterjax.models.trajectory import integral, sample_at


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


def test_time_to_angle_refuses_an_angle_in_degrees():
    """Found 2026-12-25 (an API pass): time_to_angle(traj, 90), 90 deg meant, returned
    (inf, False) as if the lift never got there; a traced theta is not checked."""
    import caterjax as cj

    lift = cj.simulate(cj.LiftModel(), cj.LiftParams(), 1.2)
    with pytest.raises(
        cj.InputError,
        match=r"^theta = 90.0 rad is more than a full turn .*math.radians\(90\)",
    ):
        cj.time_to_angle(lift, 90)
    at = jax.jit(lambda theta: cj.time_to_angle(lift, theta)[0])
    assert float(at(math.pi / 2)) == float(cj.time_to_angle(lift)[0])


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


@pytest.mark.parametrize("theta", ["1.5", None, [1.0, 1.5], math.nan])
def test_time_to_angle_refuses_a_theta_that_is_no_finite_number(theta):
    """Found 2026-12-25 (an API pass): theta="1.5" and None failed with a TypeError
    inside the jitted crossing, a list with one about broadcasting, and NaN returned
    (inf, False) as if the lift never got there."""
    import caterjax as cj

    lift = cj.simulate(cj.LiftModel(), cj.LiftParams(), 0.1)
    with pytest.raises(cj.InputError, match=r"^theta = .* is not allowed: a finite num"):
        cj.time_to_angle(lift, theta)
    assert not bool(cj.time_to_angle(lift, np.float32(1.5))[1])  # numpy numbers: fine


@pytest.mark.parametrize("metric", ["displacement", "mean_speed", "peak_angle"])
def test_a_metric_of_what_is_no_trajectory_is_refused(metric):
    """Found 2026-12-25 (an API pass): displacement(np.zeros(3)) or of a tuple of runs
    was an AttributeError ('numpy.ndarray' object has no attribute 'q')."""
    import caterjax as cj

    with pytest.raises(cj.InputError, match=f"^{metric} reads a Trajectory; traj is a"):
        getattr(cj, metric)(np.zeros(3))


def _smooth(t):
    return np.sin(3.0 * t) + 0.5 * t**2, 3.0 * np.cos(3.0 * t) + t


@pytest.mark.parametrize("with_slopes", [True, False], ids=["dy", "samples"])
def test_sample_at_converges_at_its_order_and_holds_the_ends(with_slopes):
    """Cubic Hermite of (y, dy): error O(h^4); from the samples' own slopes (central
    differences) O(h^3) inside, O(h^2) in the end intervals (one-sided slopes; the query
    keeps 0.1 s away from them here). Outside the samples: the end values."""
    query = np.linspace(0.113, 1.887, 157)
    errors = []
    for n in (20, 40, 80):
        t = np.linspace(0.0, 2.0, n + 1)
        y, dy = _smooth(t)
        got = sample_at(query, jnp.asarray(t), jnp.asarray(y), dy if with_slopes else None)
        errors.append(np.max(np.abs(np.asarray(got) - _smooth(query)[0])))
    order = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(order > (3.7 if with_slopes else 2.7)), (errors, order)
    t = jnp.linspace(0.0, 2.0, 21)
    y, dy = _smooth(np.asarray(t))
    ends = sample_at(jnp.array([-1.0, 0.0, 2.0, 5.0]), t, jnp.asarray(y), dy)
    np.testing.assert_allclose(ends, [y[0], y[0], y[-1], y[-1]], rtol=0, atol=1e-15)


def test_sample_at_is_continuously_differentiable_in_the_times():
    """Its derivative in the query time is continuous across a sample (linear
    interpolation's jumps from one secant to the next: a fitted time offset's loss had
    a kink at every step) and close to the signal's own."""
    t = jnp.linspace(0.0, 2.0, 21)  # samples every 0.1 s
    y, dy = (jnp.asarray(a) for a in _smooth(np.asarray(t)))
    slope = jax.vmap(jax.grad(lambda s: sample_at(s, t, y, dy)))
    node = 1.0  # a sample
    both = slope(jnp.array([node - 1e-9, node + 1e-9]))
    assert abs(float(both[1] - both[0])) < 1e-6
    linear = jax.vmap(jax.grad(lambda s: jnp.interp(s, t, y)))
    jump = linear(jnp.array([node - 1e-9, node + 1e-9]))
    assert abs(float(jump[1] - jump[0])) > 0.02  # what it replaced: h y'' = 0.026
    query = jnp.linspace(0.05, 1.95, 39)
    np.testing.assert_allclose(slope(query), _smooth(np.asarray(query))[1], atol=2e-3)
