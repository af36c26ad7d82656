"""Measurements: the save interval a fit's runs use (only the samples the measurements
read) and that it leaves the residuals unchanged."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

import caterjax as cj
from caterjax.inference.measurements import (
    EventTime,
    Experiment,
    PointValue,
    TraceMeasurement,
    event_time,
    save_interval,
)
from caterjax.inference.problem import Problem
from caterjax.optim.bounds import FreeParameter

# a 1 s crawl at dt = 1 ms: 1000 steps
EXP = Experiment("c", cj.CrawlModel(), cj.CrawlParams(), 1.0, 1e-3)


def _trace(times, offset=None):
    times = np.asarray(times, dtype=float)
    ones = np.ones_like(times)
    return TraceMeasurement("c", "x1", times, 0 * ones, 1e-3 * ones, "x1", offset)


GRID = np.arange(21) * 0.05  # 0, 0.05, ..., 1.0 s: every 50 steps


@pytest.mark.parametrize(
    ("measurements", "expected"),
    [
        ([_trace(GRID)], 50),
        ([_trace(GRID), PointValue("c", "v1", 0.3, 0.0, 1.0)], 50),  # 300 steps
        ([_trace(GRID), PointValue("c", "v1", 0.125, 0.0, 1.0)], 25),  # 125 steps
        ([_trace(GRID), PointValue("c", "v1", 0.123, 0.0, 1.0)], 1),  # gcd 1
        ([_trace(GRID + 1e-4 * np.sin(np.arange(21)))], 1),  # jittered times
        ([_trace(GRID, offset="t0")], 1),  # a fitted offset moves the times
        ([_trace(GRID), EventTime("c", "x1", 0.01, 0.5, 0.01)], 1),  # located anywhere
        ([PointValue("c", "x1", 1.0, 0.0, 1.0)], 1000),  # the last sample only
        ([], 1000),
    ],
)
def test_the_save_interval_reads_every_measurement_off_a_saved_sample(
    measurements, expected
):
    assert save_interval(EXP, measurements) == expected


def test_the_save_interval_divides_the_step_count():
    # 0.7 s at dt 1 ms = 700 steps; samples every 0.04 s = 40 steps, which does not
    # divide 700: the largest interval that divides both is 20 steps
    exp = Experiment("c", cj.CrawlModel(), cj.CrawlParams(), 0.7, 1e-3)
    assert save_interval(exp, [_trace(np.arange(18) * 0.04)]) == 20


def test_residuals_with_the_save_interval_equal_those_saving_every_step():
    """The fit's residuals (runs saving one step in 50) against the analysis' (every
    step): the same steps, read off the same samples, so equal to rounding (1e-9 of a
    sigma)."""
    truth = cj.CrawlParams(k_E_hot=9.0)
    traj = cj.simulate(cj.CrawlModel(), truth, 1.0, 1e-3, save_every=50)
    times = np.asarray(traj.t)
    data = np.asarray(traj.q[:, 0]) + 1e-3 * np.sin(7 * times)
    meas = (TraceMeasurement("c", "x1", times, data, np.full(times.size, 1e-3), "x1"),)
    free = (FreeParameter("k_E_hot", 8.0, 1.0, 50.0),)
    problem = Problem((EXP,), meas, free)
    assert problem.save_intervals == {"c": 50}
    p = jnp.asarray([8.5])
    fit = np.asarray(problem.residuals(p))
    trajs = problem.trajectories_every_step(p)
    assert trajs["c"].t.shape == (1001,)
    every = np.asarray(meas[0].residuals(EXP, trajs["c"], {"k_E_hot": 8.5}))
    assert np.max(np.abs(fit)) > 1.0  # a real misfit at k_E_hot = 8.5
    np.testing.assert_allclose(fit, every, rtol=0, atol=1e-9)
    # the fit's program (Jacobian and all) reads the same samples
    np.testing.assert_allclose(problem.evaluate(p)[0], fit, rtol=0, atol=1e-9)


def test_a_huge_sigma_is_checked_without_a_warning():
    """Z_MAX * sigma overflows to inf for sigma ~ 1e300: that is no error (the residual
    cannot overflow), and numpy's 'overflow encountered' warning went to stderr."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        PointValue("c", "v1", 0.3, 0.0, 1e300).validate(EXP)


@pytest.mark.parametrize("value", [1.5, -0.1])
def test_an_event_time_outside_the_run_is_refused(value):
    """An event measured after t_end cannot be reached in the run: its model value is
    the never-reached surrogate, and a fit matched that to the data as a real time."""
    with pytest.raises(cj.InputError, match="outside the experiment's run"):
        EventTime("c", "x1", 0.05, value, 0.05, "front at 5 cm").validate(EXP)
    EventTime("c", "x1", 0.05, 1.0, 0.05, "front at 5 cm").validate(EXP)  # at t_end


def test_an_event_level_at_or_below_the_start_is_refused():
    """Found 2026-12-25: an event whose level the coordinate starts above (x1 rising
    to -5 mm; x1 starts at 0) is never crossed upwards; it was fitted, and the report
    showed it "not reached" at a model time of -0.279 s. Refused before any run, the
    start read off the model's rest state at the experiment's values (the planar
    body's x2 starts at -(length + gap) = -0.4 m)."""
    with pytest.raises(
        cj.InputError,
        match=r"^back at -5 mm: level = -0.005 m is not allowed: x1 starts at 0 m \(at"
        r" rest, at the experiment's values\), at or above the level, .* allowed: a level"
        r" above 0 m",
    ):
        EventTime("c", "x1", -0.005, 0.5, 0.05, "back at -5 mm").validate(EXP)
    with pytest.raises(cj.InputError, match="x1 starts at 0 m"):
        EventTime("c", "x1", 0.0, 0.5, 0.05, "at 0").validate(EXP)
    EventTime("c", "x1", 1e-4, 0.5, 0.05, "front at 0.1 mm").validate(EXP)
    planar = Experiment("p", cj.PlanarModel(), cj.PlanarParams(), 1.0)
    with pytest.raises(cj.InputError, match="x2 starts at -0.4 m"):
        EventTime("p", "x2", -0.45, 0.5, 0.05, "x2").validate(planar)
    EventTime("p", "x2", -0.35, 0.5, 0.05, "x2").validate(planar)


def test_a_never_reached_events_surrogate_is_past_the_run():
    """The model value of an event never reached is a surrogate past t_end (the report
    marks it "not reached"). A run that starts above its level (a planar x2 whose free
    gap moves its start past the level during a fit: refused at the recipe's values,
    not at every value a fit tries) never crosses it upwards either, and the surrogate
    t_end (1 + (level - max y) / |level|) was then below t_end, -4 s here (until
    2026-12-25); below the level it is unchanged, and falls as the peak nears it."""
    t = jnp.linspace(0.0, 1.0, 11)
    rising = jnp.linspace(0.0, 0.02, 11)
    slope = jnp.full(11, 0.02)
    time, found = event_time(t, rising, slope, -0.005)
    assert not bool(found) and float(time) == pytest.approx(6.0)  # 1 + 0.025 / 0.005
    below = [float(event_time(t, rising, slope, level)[0]) for level in (0.04, 0.03)]
    assert below == pytest.approx([1.5, 1 + 1 / 3]) and below[0] > below[1] > 1.0
    time, found = event_time(t, rising, slope, 0.01)
    assert bool(found) and float(time) == pytest.approx(0.5)


def test_an_angle_event_level_in_degrees_is_refused():
    """Found 2026-12-25 (an API pass): EventTime(..., "phi", level=90.0, ...), degrees
    for rad, was fitted: the level is never crossed, the start came back as the
    result. A crawl's level in m is not an angle: 90 m is its own business."""
    lift = Experiment("l", cj.LiftModel(), cj.LiftParams(), 3.0)
    with pytest.raises(
        cj.InputError,
        # the whole message: the bound read "|t90: level| <= 2 pi" until 2026-12-25
        match=r"^t90: level = 90.0 rad is more than a full turn \(2 pi = 6.283 rad\): an"
        r" angle is in rad here; allowed: \|level\| <= 2 pi, or level ="
        r" math.radians\(90.0\) for degrees$",
    ):
        EventTime("l", "phi", 90.0, 0.9, 0.01, "t90").validate(lift)
    EventTime("l", "phi", math.pi / 2, 0.9, 0.01, "t90").validate(lift)
    EventTime("c", "x1", 90.0, 0.9, 0.01, "far").validate(EXP)


def test_a_trace_from_python_takes_lists_and_a_scalar_sigma():
    """Found 2026-12-24 (an API pass): a TraceMeasurement built from Python with a
    scalar sigma failed in validation ("cannot broadcast a non-scalar to a scalar
    array") and one with lists failed while tracing (a TypeError); now they are (K,)
    arrays, and shapes that do not fit are one clear line naming the field."""
    times = [0.25, 0.5, 1.0]
    given = TraceMeasurement("c", "x1", times, [0.0, 0.01, 0.02], 1e-3, "x1")
    same = TraceMeasurement(
        "c", "x1", np.array(times), np.array([0.0, 0.01, 0.02]), np.full(3, 1e-3), "x1"
    )
    given.validate(EXP)
    assert given.sigma.shape == (3,) and given.values.dtype == float
    free = (FreeParameter("k_E_hot", 8.0, 1.0, 50.0),)
    p = jnp.asarray([8.5])
    np.testing.assert_array_equal(
        Problem((EXP,), (given,), free).residuals(p),
        Problem((EXP,), (same,), free).residuals(p),
    )
    with pytest.raises(cj.InputError, match=r"^x1: values has shape \(2,\); allowed: the"):
        TraceMeasurement("c", "x1", times, [0.0, 0.01], 1e-3, "x1")
    with pytest.raises(cj.InputError, match=r"^x1: sigma has shape \(2,\); allowed: a"):
        TraceMeasurement("c", "x1", times, [0.0, 0.01, 0.02], [1e-3, 1e-3], "x1")
    with pytest.raises(cj.InputError, match=r"times has shape \(\); allowed: a non-empty"):
        TraceMeasurement("c", "x1", 0.5, 0.0, 1e-3)
    with pytest.raises(cj.InputError, match=r"values = \['a'\] is not allowed: it must"):
        TraceMeasurement("c", "x1", [0.5], ["a"], 1e-3)


def test_a_trace_from_python_with_a_nan_time_or_value_is_refused():
    """Found 2026-12-25 (an API pass): a NaN time passed the check of the run's bounds
    and was fitted; a NaN value became a residual of 1e6 sigma inside the loss (the
    recipe's reader leaves an empty cell out instead, and counts it in `missing`)."""
    for times, values, field in (
        ([0.25, math.nan, 1.0], [0.0, 0.01, 0.02], r"times\[1\] = nan"),
        ([0.25, 0.5, 1.0], [0.0, 0.01, math.nan], r"values\[2\] = nan"),
        ([0.25, 0.5, math.inf], [0.0, 0.01, 0.02], r"times\[2\] = inf"),
    ):
        with pytest.raises(
            cj.InputError, match=rf"^x1: {field} is not allowed: finite numbers only"
        ):
            TraceMeasurement("c", "x1", times, values, 1e-3, "x1")


def test_a_measurement_without_a_label_is_named_by_its_kind_experiment_and_column():
    """Found 2026-12-24 (an API pass): built from Python without a label, a measurement
    was '' in messages (': experiment = 'x' is not defined'), the residual table and
    the fit's statuses ('stalled:  not reached')."""
    event = EventTime("x", "x1", 0.01, 0.5, 0.01)
    assert event.label == "EventTime of 'x', column 'x1'"
    assert PointValue("c", "v1", 0.3, 0.0, 1.0).label == "PointValue of 'c', column 'v1'"
    assert _trace(GRID).label == "x1"  # a label given stays
    free = (FreeParameter("k_E_hot", 8.0, 1.0, 50.0),)
    with pytest.raises(cj.InputError, match="^EventTime of 'x', column 'x1': experiment"):
        Problem((EXP,), (event,), free).validate()


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: EventTime("c", "x1", math.nan, 0.5, 0.01), "x1'.*: level = nan is not"),
        (lambda: EventTime("c", "x1", 0.01, math.nan, 0.01), "x1'.*: value = nan is not"),
        (lambda: EventTime("c", "x1", "a", 0.5, 0.01), "x1'.*: level = 'a' is not a"),
        (lambda: PointValue("c", "v1", None, 0.0, 1.0), "v1'.*: time = None is not a"),
        (lambda: PointValue("c", "v1", 0.3, [0.0, 1.0], 1.0), r": value = \[0.0, 1.0\]"),
        (lambda: PointValue("c", "v1", 0.3, 0.0, "x"), "v1'.*: sigma = 'x' is not a"),
    ],
)
def test_an_event_or_point_that_is_no_finite_number_is_refused(build, match):
    """Found 2026-12-24 (an API pass): built from Python, a NaN level or value and a
    time of None passed validation (the fit then met a 1e6-sigma residual), a str or a
    list failed in numpy (ValueError)."""
    with pytest.raises(cj.InputError, match=match):
        build()


def test_an_experiment_takes_its_scheme_by_name_as_simulate_does():
    """Found 2026-12-24 (an API pass): Experiment(..., scheme="imex_euler") ran the fit
    and then failed in its step-error analysis (AttributeError: 'str' object has no
    attribute 'order'); the name is now the scheme, a bad one refused up front."""
    from caterjax.solvers import SCHEMES

    exp = Experiment("c", cj.CrawlModel(), cj.CrawlParams(), 1.0, scheme="imex_euler")
    assert exp.scheme is SCHEMES["imex_euler"] and exp.scheme.order == 1
    assert Experiment("c", cj.CrawlModel(), cj.CrawlParams(), 1.0).scheme is None
    with pytest.raises(cj.InputError, match="^scheme = 'exact_flow' is not allowed for"):
        Experiment("p", cj.PlanarModel(), cj.PlanarParams(), 1.0, scheme="exact_flow")


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize(
    ("t_end", "dt", "save_every"),
    [(1.0, 1e-3, 1), (1.0, 1e-3, 50), (1.7, 3e-4, 1), (0.3, 1e-3, 3)],
)
def test_the_hosts_save_times_are_the_runs_bit_for_bit(t_end, dt, save_every, dtype):
    """A trace's read finds its intervals and weights on the host, on `save_times`:
    those must be the times the run's Trajectory holds, to the bit (XLA evaluates
    the program's (k / n) t_end in float64 as k ((1 / n) t_end): the exact quotient's
    grid differs in the last bit at about a quarter of the samples)."""
    from caterjax.solvers.run_limits import save_times

    traj = cj.simulate(
        cj.CrawlModel(), cj.CrawlParams(), t_end, dt, save_every=save_every, dtype=dtype
    )
    t = np.asarray(traj.t)
    host = save_times(t_end, t.shape[0] - 1, t.dtype)
    assert host.dtype == t.dtype
    np.testing.assert_array_equal(host, t)


def _interp_cases():
    """A grid of 41 samples over 0-2 s (XLA's grid, `save_times`), a smooth signal on
    it and read times: off the grid, on its samples, at both ends, one just past the
    end (validation allows t_end (1 + 1e-12)), one before the start, unsorted."""
    from caterjax.solvers.run_limits import save_times

    grid = save_times(2.0, 40)
    y = np.sin(3.0 * grid) + 0.1 * grid
    rng = np.random.default_rng(0)
    times = np.concatenate(
        [rng.uniform(0.0, 2.0, 200), grid, [0.0, 2.0, 2.0 * (1 + 1e-12), -1e-3]]
    )
    return grid, y, times[rng.permutation(times.size)]


def test_a_linear_read_is_jnp_interp_bit_for_bit_values_and_tangents():
    """`LinearRead` (intervals and weights on the host, a gather and a multiply-add
    in the program) gives jnp.interp's values and forward-mode tangents to the bit,
    compiled as a fit compiles it, and the ends outside the grid."""
    import jax

    from caterjax.models.trajectory import LinearRead

    grid, y, times = _interp_cases()
    read = LinearRead.on_grid(times, grid)
    tangent = np.cos(5.0 * grid)

    def both(f):
        return jax.jit(lambda y, dy: jax.jvp(f, (y,), (dy,)))(y, tangent)

    new = both(read)
    old = both(lambda y: jnp.interp(jnp.asarray(times), jnp.asarray(grid), y))
    for a, b in zip(new, old, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert float(new[0][times.argmin()]) == y[0]  # before the grid: the first sample
    assert float(new[0][times.argmax()]) == y[-1]  # past its end: the last


def test_a_traces_read_is_a_gather_not_a_search():
    """The read of a trace at fixed times on the run's fixed grid does no search of
    the grid in the program (jnp.interp searched it on every call: ~1 s of each
    Levenberg-Marquardt iteration at 1e6 samples, 2026-12-25), and reads what
    jnp.interp read, to the bit, off a real run saving every step and one saving
    less often."""
    import jax

    times = np.linspace(0.0, 1.0, 333)
    meas = _trace(times)
    for every in (1, 50):
        traj = cj.simulate(cj.CrawlModel(), cj.CrawlParams(), 1.0, 1e-3, save_every=every)
        expected = jnp.interp(jnp.asarray(times), traj.t, traj.q[:, 0])
        got = jax.jit(lambda traj: meas.predict(EXP, traj))(traj)
        np.testing.assert_array_equal(np.asarray(got), np.asarray(expected))
        text = jax.jit(lambda traj: meas.predict(EXP, traj)).lower(traj).as_text()
        assert "stablehlo.while" not in text and "stablehlo.sort" not in text
        assert "stablehlo.gather" in text


def test_a_trace_is_read_off_any_trajectory_outside_a_program():
    """Outside a compiled program the read takes the trajectory's own times, so a
    Trajectory built by hand on an uneven grid is read as jnp.interp reads it."""
    times = np.array([0.0, 0.1, 0.25, 0.5, 0.9, 1.0])
    t = np.array([0.0, 0.05, 0.3, 0.31, 0.8, 1.0])
    q = np.sin(3 * t)[:, None] * np.ones((1, 2))
    traj = cj.Trajectory(t, q, q, np.zeros((6, 0)), {}, True)
    got = np.asarray(_trace(times).predict(EXP, traj))
    np.testing.assert_array_equal(got, np.asarray(jnp.interp(times, t, q[:, 0])))
