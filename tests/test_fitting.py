"""Fitting: transforms, bounds, the forward-mode loss gradient, recovery of a truth."""

from __future__ import annotations

import dataclasses
import logging
import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import caterjax as cj
from caterjax.inference.identify import identify
from caterjax.inference.measurements import (
    EventTime,
    Experiment,
    PointValue,
    TraceMeasurement,
)
from caterjax.inference.problem import Problem
from caterjax.inference.uncertainty import analyse, chi2_survival
from caterjax.optim.bounds import FreeParameter, Transform
from caterjax.optim.engine import Settings, least_squares_loss, start_points

QUIET = Settings(progress=False, profile=False)


@pytest.mark.parametrize(
    "free",
    [
        FreeParameter("a", 1.5, 0.0, 10.0),  # two bounds: scaled logistic
        FreeParameter("a", 0.02, 0.0),  # lower bound: log
        FreeParameter("a", -0.3, upper=0.0),  # upper bound: log of the distance
        FreeParameter("a", -2.0),  # unbounded: scaled identity
    ],
)
def test_transform_round_trip_and_bounds(free):
    tr = Transform((free,))
    z = tr.to_unconstrained([free.init])
    assert float(tr.to_physical(jnp.asarray(z))[0]) == pytest.approx(free.init, rel=1e-12)
    # any z maps inside the bounds
    for zz in (-30.0, -3.0, 0.0, 3.0, 30.0):
        p = float(tr.to_physical(jnp.asarray([zz]))[0])
        assert free.lower <= p <= free.upper


def test_an_unbounded_parameter_started_at_zero_is_scaled_by_one():
    """An unbounded parameter (T_amb, a transition temperature) may start at 0: its
    unconstrained z is p / 1 then, not p / 1e-12, whose gradient in z is 1e-12 of the
    physical one and stops every start at once (found 2026-12-24: `[free.T_amb] init
    = 0` on the prototype lift "converged" in 0 iterations at chi^2 135; from init 1
    it reaches 11.8 degC, chi^2 0); its random starts spread as those of init 1."""
    tr = Transform((FreeParameter("a", 0.0),))
    _, slope = tr.physical_and_slope(np.array([[0.0], [3.0]]))
    np.testing.assert_array_equal(slope, 1.0)
    z = start_points(tr, Settings(starts=3, seed=0))
    np.testing.assert_array_equal(
        z, start_points(Transform((FreeParameter("a", 1.0),)), Settings(starts=3)) - 1.0
    )
    assert np.ptp(z) > 0.1


def test_bounds_spanning_the_whole_float_range_stay_finite():
    """-1.7e308..1.7e308 (upper - lower overflows): the round trip, the map and its
    slope stay finite and inside the bounds; until 2026-12-22 the start mapped to
    z = -inf (u = p / inf = 0) and the slope was inf. Ordinary bounds round exactly as
    lo + (hi - lo) sigma does (halving is exact)."""
    free = FreeParameter("a", 3.0, -1.7e308, 1.7e308)
    tr = Transform((free,))
    z = tr.to_unconstrained([free.init])
    assert np.isfinite(z).all()
    assert float(tr.to_physical(jnp.asarray(z))[0]) == pytest.approx(3.0, abs=1e293)
    p, slope = tr.physical_and_slope(np.array([[-30.0], [0.0], [30.0]]))
    assert np.isfinite(slope).all() and (slope > 0).all()
    assert (np.abs(p) <= 1.7e308).all() and p[0, 0] < 0 < p[2, 0]
    lo, hi = 0.3, 7.9
    sig = jax.nn.sigmoid(jnp.linspace(-5.0, 5.0, 101))
    p = Transform((FreeParameter("b", 1.0, lo, hi),)).to_physical
    np.testing.assert_array_equal(
        jax.vmap(p)(jnp.log(sig / (1 - sig))[:, None])[:, 0],
        jax.vmap(lambda s: lo + (hi - lo) * s)(jax.nn.sigmoid(jnp.log(sig / (1 - sig)))),
    )


KINDS = (
    FreeParameter("a", 1.5, 0.0, 10.0),
    FreeParameter("b", 0.02, 0.0),
    FreeParameter("c", -0.3, upper=0.0),
    FreeParameter("d", -2.0),
)


def test_physical_and_slope_match_the_jitted_transform_and_its_derivative():
    """The host's (numpy) map and slope against to_physical and jax.jacfwd of it, for
    each kind of bound; far out on the logistic the slope stays finite and positive
    (e^-|z| / (1 + e^-|z|)^2, not sigma (1 - sigma), which rounds to 0)."""
    tr = Transform(KINDS)
    rng = np.random.default_rng(5)
    for z in rng.normal(scale=3.0, size=(6, 4)):
        p, slope = tr.physical_and_slope(z)
        np.testing.assert_allclose(p, tr.to_physical(jnp.asarray(z)), rtol=1e-14)
        exact = np.diag(jax.jacfwd(tr.to_physical)(jnp.asarray(z)))
        np.testing.assert_allclose(slope, exact, rtol=1e-13)
    _, far = Transform(KINDS[:1]).physical_and_slope(np.array([[40.0], [-40.0]]))
    np.testing.assert_allclose(far[:, 0], 10.0 * math.exp(-40.0), rtol=1e-12)


def test_fit_jacobian_is_the_chain_rule_of_the_masked_residuals():
    """Problem.fit_jacobian (the program in physical values, the slope on the host)
    against jax.jacfwd of fit_residuals(z, aux), with and without a held parameter
    (its column is zero, its value the held one)."""
    free = (FreeParameter("M_max", 1.9, 1.6, 5.0), FreeParameter("b_r", 0.033, 0.0))
    problem = _lift_problem(free)
    z = np.array([[0.3, -0.2], [-1.0, 0.5]])
    aux = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.05]])
    r, J = problem.fit_jacobian(z, aux)
    for i in range(2):
        a_i, z_i = jnp.asarray(aux[i]), jnp.asarray(z[i])

        def fn(x, a_i=a_i):
            return problem.fit_residuals(x, a_i)

        np.testing.assert_allclose(r[i], fn(z_i), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(J[i], jax.jacfwd(fn)(z_i), rtol=1e-8, atol=1e-10)
    assert np.all(J[1][:, 1] == 0.0) and np.any(J[1][:, 0] != 0.0)


def test_bad_free_parameters_are_rejected():
    # each field named as the recipe or spec writes it: free.R_s.lower, design.X.init
    with pytest.raises(cj.InputError, match="^free.R_s.lower = 5.0 and free.R_s.upper"):
        FreeParameter("R_s", 1.0, 5.0, 1.0).check()
    with pytest.raises(cj.InputError, match="strictly between free.R_s.lower = 0.0 and"):
        FreeParameter("R_s", 6.0, 0.0, 5.0).check()
    # init would map onto a bound: the logistic's steps there are 3.8e292
    with pytest.raises(
        cj.InputError, match=r"apart for design.delta_C.init = -0.01.*3.8e\+292"
    ):
        FreeParameter("delta_C", -0.01, -1.7e308, 0.0).check("design")
    FreeParameter("delta_C", -0.01, -1e6, 0.0).check()  # wide, but init is resolved
    FreeParameter("k", 1e-6, 0.0, 1e4).check()  # near the lower bound: fine steps


def test_a_free_parameter_that_is_no_number_is_refused_naming_the_field():
    """Found 2026-12-24 (an API pass): FreeParameter("R_s", "1") failed with TypeError
    (bad operand type for abs(): 'str'), a bound None with TypeError and a bound NaN
    was reported as 'reversed or equal'."""
    cases = [
        (FreeParameter("R_s", "1"), r"^free.R_s.init = '1' is not allowed: a number$"),
        (FreeParameter("R_s", 1.0, None, 5.0), r"^free.R_s.lower = None is not allowed"),
        (FreeParameter("R_s", 1.0, 0.0, math.nan), r"^free.R_s.upper = nan is not allow"),
        (FreeParameter("R_s", True, 0.0, 5.0), r"^free.R_s.init = True is not allowed"),
    ]
    for free, match in cases:
        with pytest.raises(cj.InputError, match=match):
            free.check()
    FreeParameter("R_s", np.float32(1.0), 0, jnp.asarray(5.0)).check()  # numbers


def test_a_problem_built_in_python_is_checked_before_anything_runs():
    """Found 2026-12-24 (an API pass): two experiments of one name failed deep inside
    the fit (ValueError: zip() argument 4 is shorter), a free parameter named twice was
    fitted as one, and an experiment's params of another model's type was reported as
    'free parameter 'M_max' belongs to none of the experiments' models'."""
    lift = Experiment("e", cj.LiftModel(), cj.LiftParams(), 3.0)
    event = EventTime("e", "phi", math.pi / 2, 0.9, 0.01, "t90")
    free = FreeParameter("M_max", 1.5, 0.5, 5.0)
    with pytest.raises(cj.InputError, match="^experiment name 'e' is used twice"):
        Problem((lift, lift), (event,), (free,)).validate()
    with pytest.raises(cj.InputError, match="^free parameter name 'M_max' is used twice"):
        Problem((lift,), (event,), (free, free)).validate()
    crawl_params = Experiment("e", cj.LiftModel(), cj.CrawlParams(), 3.0)
    with pytest.raises(
        cj.InputError,
        match="^experiment 'e': params is a CrawlParams; allowed: LiftParams for the lift",
    ):
        Problem((crawl_params,), (event,), (free,)).validate()
    Problem((lift,), (event,), (free,)).validate()


@pytest.mark.parametrize("posterior", [True, {"chains": 2}])
def test_a_posterior_that_is_no_posterior_settings_is_refused(posterior):
    """Found 2026-12-25 (an API pass): Settings(posterior=True) or a dict was taken by
    identify, which samples no posterior (the command line samples after it), and
    nothing said so; now one error naming the field and what samples it."""
    lift = Experiment("e", cj.LiftModel(), cj.LiftParams(), 3.0)
    event = EventTime("e", "phi", math.pi / 2, 0.9, 0.01, "t90")
    problem = Problem((lift,), (event,), (FreeParameter("M_max", 1.5, 0.5, 5.0),))
    settings = dataclasses.replace(QUIET, posterior=posterior)
    with pytest.raises(
        cj.InputError,
        match=r"^Settings.posterior = .* is not allowed: None or a caterjax.inference"
        r".posterior.PosteriorSettings \(identify does not sample it: caterjax.inference"
        r".posterior.sample\(problem, result, settings.posterior\) does",
    ):
        identify(problem, settings)


def test_an_experiment_of_a_model_class_is_refused_before_anything_runs():
    """Found 2026-12-25 (an API pass): Experiment("e", cj.LiftModel, ...) (the class,
    not an instance) passed the params check and failed deep inside: TypeError
    LiftModel.columns() missing 1 required positional argument: 'self'."""
    event = EventTime("e", "phi", math.pi / 2, 0.9, 0.01, "t90")
    free = FreeParameter("M_max", 1.5, 0.5, 5.0)
    for model, given in ((cj.LiftModel, "the class LiftModel"), ("lift", "the name")):
        experiment = Experiment("e", model, cj.LiftParams(), 3.0)
        with pytest.raises(
            cj.InputError, match=f"^experiment 'e': model is {given}.*; allowed: a model"
        ):
            Problem((experiment,), (event,), (free,)).validate()


def test_a_problem_built_in_python_checks_bounds_and_runs_as_a_recipe_does():
    """Found 2026-12-25 (an API pass): FreeParameter("R_s", 1.5, -1.0, 5.0), refused in
    a recipe, was fitted from Python (negative resistances in its box), and an
    experiment's t_end = -1 was reported as its event time "outside the experiment's
    run" instead of as the t_end."""
    lift = Experiment("e", cj.LiftModel(), cj.LiftParams(), 3.0)
    event = EventTime("e", "phi", math.pi / 2, 0.9, 0.01, "t90")
    free = FreeParameter("M_max", 1.5, 0.5, 5.0)
    below = FreeParameter("R_s", 1.5, -1.0, 5.0)
    with pytest.raises(
        cj.InputError,
        match=re.escape(
            "free.R_s.lower = -1.0 is not allowed: R_s must be >= 0 (finite) in Ohm, so"
            " its bounds must lie within [0, inf]"
        ),
    ):
        Problem((lift,), (event,), (below,)).validate()
    backwards = Experiment("e", cj.LiftModel(), cj.LiftParams(), -1.0)
    with pytest.raises(
        cj.InputError, match=r"^experiment 'e': t_end = -1.0 s is not allowed: it must"
    ):
        Problem((backwards,), (event,), (free,)).validate()
    coarse = Experiment("e", cj.LiftModel(), cj.LiftParams(), 3.0, dt=5.0)
    with pytest.raises(cj.InputError, match=r"^experiment 'e': dt = 5.0 s is not allo"):
        Problem((coarse,), (event,), (free,)).validate()
    Problem((lift,), (event,), (FreeParameter("R_s", 1.5, 0.0, 5.0),)).validate()


def test_a_problem_or_settings_of_the_wrong_type_is_refused_naming_the_field():
    """Found 2026-12-24 (an API pass): Problem(exp, ...) with one experiment, not a
    tuple, failed with TypeError ('Experiment' object is not iterable), free names as
    strings with AttributeError, and identify(problem, {"starts": 1}) with
    AttributeError ('dict' object has no attribute 'starts')."""
    lift = Experiment("e", cj.LiftModel(), cj.LiftParams(), 3.0)
    event = EventTime("e", "phi", math.pi / 2, 0.9, 0.01, "t90")
    free = FreeParameter("M_max", 1.5, 0.5, 5.0)
    for args, match in (
        ((lift, (event,), (free,)), "^Problem.experiments is of type Experiment; allo"),
        (((lift,), event, (free,)), "^Problem.measurements is of type EventTime; allo"),
        (((lift,), (event,), ("M_max",)), "^Problem.free holds an item of type str; al"),
    ):
        with pytest.raises(cj.InputError, match=match):
            Problem(*args).validate()
    with pytest.raises(cj.InputError, match="^settings is of type dict; allowed: a cate"):
        identify(Problem((lift,), (event,), (free,)), {"starts": 1})
    with pytest.raises(cj.InputError, match="^problem is of type tuple; allowed: a cate"):
        identify((lift, event, free))
    Problem([lift], [event], [free]).validate()  # lists are taken


def _lift_problem(free):
    exp = Experiment("lift", cj.LiftModel(), cj.LiftParams(), 1.5)
    meas = (
        PointValue("lift", "phi", 0.8, 1.2, 0.01, "phi at 0.8 s"),
        EventTime("lift", "phi", math.radians(60), 0.75, 0.01, "time to 60 deg"),
    )
    return Problem((exp,), meas, free)


def test_loss_gradient_matches_central_differences():
    """The custom-VJP gradient J^T r (forward-mode J) equals central differences.

    Step: h = 1e-6 in the unconstrained coordinates (z is O(1)); the truncation error
    O(h^2 |loss'''|) and the rounding error O(eps |loss| / h) are both < 1e-8 relative.
    """
    free = (FreeParameter("M_max", 2.0, 1.6, 5.0), FreeParameter("b_r", 0.04, 0.0))
    problem = _lift_problem(free)
    tr = Transform(free)
    loss = least_squares_loss(lambda z, aux: problem.residuals(tr.to_physical(z)))
    z = jnp.asarray(tr.to_unconstrained([2.0, 0.04]))
    aux = jnp.zeros(0)
    grad = np.asarray(jax.grad(loss)(z, aux))
    f = jax.jit(lambda x: loss(x, aux))
    h = 1e-6
    fd = np.array([(f(z.at[i].add(h)) - f(z.at[i].add(-h))) / (2 * h) for i in range(2)])
    assert np.all(np.abs(grad) > 1.0)  # a real, non-trivial gradient
    np.testing.assert_allclose(grad, fd, rtol=1e-6)


@pytest.fixture(scope="module")
def synthetic_lift_fit():
    """Noisy synthetic instant-lift trace from stated truth; fit M_max and b_r."""
    truth = {"M_max": 2.1, "b_r": 0.05}
    model = cj.LiftModel()
    traj = cj.simulate(model, cj.LiftParams(**truth), 1.5, save_every=10)
    rng = np.random.default_rng(3)
    sigma = 0.01  # rad
    times = np.asarray(traj.t)
    data = np.asarray(traj.q[:, 0]) + sigma * rng.normal(size=times.size)
    exp = Experiment("syn", model, cj.LiftParams(), 1.5)
    meas = (TraceMeasurement("syn", "phi", times, data, np.full(times.size, sigma), "phi"),)
    free = (FreeParameter("M_max", 1.9, 1.6, 5.0), FreeParameter("b_r", 0.033, 0.0))
    problem = Problem((exp,), meas, free)
    return truth, problem, identify(problem, Settings(starts=2, progress=False))


def test_recovers_synthetic_truth_within_two_standard_errors(synthetic_lift_fit):
    truth, _, result = synthetic_lift_fit
    assert result.converged
    for name, value in truth.items():
        se = result.stderr[name]
        assert se is not None and 0 < se < 0.2 * value
        assert abs(result.params[name] - value) < 2 * se, (name, result.params[name], se)
    # chi^2 of a correct model with correct sigma: dof +- a few sqrt(2 dof)
    assert abs(result.chi2 - result.dof) < 4 * math.sqrt(2 * result.dof)


def test_profile_intervals_bracket_the_estimate(synthetic_lift_fit):
    _, _, result = synthetic_lift_fit
    for name in result.names:
        lo, hi = result.profile[name]
        se = result.stderr[name]
        assert lo < result.params[name] < hi
        # nearly linear here: the 95 % interval is close to +-1.96 s.e.
        assert (hi - lo) / (2 * 1.96 * se) == pytest.approx(1.0, rel=0.15)


def test_fit_is_deterministic_for_a_seed(synthetic_lift_fit):
    _, problem, result = synthetic_lift_fit
    again = identify(problem, Settings(starts=2, progress=False, profile=False))
    assert again.params == result.params


def test_the_fit_and_its_analysis_compile_one_program(caplog):
    """Levenberg-Marquardt, the stall check, Gauss-Newton, the profiles and the residual
    table all call Problem.linearized with the same rows: one compilation (jit(one)),
    and no second program for the trajectories when the runs save every step."""
    problem = _lift_problem(
        (FreeParameter("M_max", 1.9, 1.6, 5.0), FreeParameter("b_r", 0.033, 0.0))
    )
    assert problem.saves_every_step
    # off the suite's persistent cache: a program another test compiled would load
    jax.config.update("jax_enable_compilation_cache", False)
    try:
        with jax.log_compiles(), caplog.at_level(logging.WARNING):
            result = identify(problem, Settings(starts=3, progress=False))
    finally:
        jax.config.update("jax_enable_compilation_cache", True)
    names = re.findall(r"Finished XLA compilation of (\S+)", caplog.text)
    assert result.converged and all(result.profile.values())
    assert names.count("jit(one)") == 1, names
    assert "every_step" not in vars(result.problem)  # the trajectories' program: unbuilt


def test_the_trajectories_of_a_fit_saving_less_often_are_every_step():
    """A trace on the step grid is fitted on runs saving 1 step in 50; the result's
    trajectories (figures, envelope checks) still hold every step."""
    truth = cj.CrawlParams(k_E_hot=9.0)
    traj = cj.simulate(cj.CrawlModel(), truth, 1.0, 1e-3, save_every=50)
    exp = Experiment("c", cj.CrawlModel(), cj.CrawlParams(), 1.0, 1e-3)
    meas = (
        TraceMeasurement(
            "c", "x1", np.asarray(traj.t), np.asarray(traj.q[:, 0]), np.full(21, 1e-4), "x1"
        ),
    )
    problem = Problem((exp,), meas, (FreeParameter("k_E_hot", 8.0, 1.0, 50.0),))
    result = identify(problem, dataclasses.replace(QUIET, starts=1))
    assert result.problem.save_intervals == {"c": 50}
    assert result.params["k_E_hot"] == pytest.approx(9.0, rel=1e-6)
    assert np.shape(result.trajectories["c"].t) == (1001,)


def test_a_good_fit_passes_the_chi2_test(synthetic_lift_fit):
    _, _, result = synthetic_lift_fit
    assert result.misfit is not None and not result.misfit.misfit
    assert result.misfit.p_value > 0.01
    assert not any("does not fit" in v for v in result.identifiability.verdicts.values())


def test_a_fit_to_pure_noise_says_the_model_does_not_fit():
    # a lift trace of noise around 0.5 rad with sigma 1e-3 rad: no M_max fits it
    model = cj.LiftModel()
    times = np.linspace(0.0, 1.5, 61)
    data = 0.5 + 0.3 * np.random.default_rng(0).normal(size=times.size)
    exp = Experiment("noise", model, cj.LiftParams(), 1.5)
    meas = (TraceMeasurement("noise", "phi", times, data, np.full(61, 1e-3), "phi"),)
    problem = Problem((exp,), meas, (FreeParameter("M_max", 1.9, 1.6, 5.0),))
    plain = identify(problem, QUIET)
    fit_test = plain.misfit
    assert fit_test.misfit and fit_test.p_value < 1e-10
    assert plain.identifiability.verdicts["M_max"].startswith(
        "the model does not fit these data"
    )
    # the standard error is scaled by sqrt(chi2 / dof), and says so
    assert fit_test.scale == pytest.approx(math.sqrt(plain.chi2 / plain.dof))
    assert "sqrt(chi^2/dof)" in fit_test.note
    raw = analyse(problem, np.array([plain.params["M_max"]])).stderr[0]
    assert plain.stderr["M_max"] == pytest.approx(raw * fit_test.scale, rel=1e-9)


def test_degrees_of_freedom_are_the_residuals_less_the_rank():
    """Scaling I, M_max, b_r, m, k_f and c_f together leaves a lift unchanged: six free
    parameters determine at most five combinations, and the chi^2 test counts those."""
    model, params = cj.LiftModel(), cj.LiftParams()
    traj = cj.simulate(model, params, 1.5, save_every=20)
    times, phi = np.asarray(traj.t, float)[:-1], np.asarray(traj.q[:-1, 0], float)
    data = phi + 0.01 * np.random.default_rng(3).normal(size=times.size)
    exp = Experiment("lift", model, params, 1.5)
    meas = (TraceMeasurement("lift", "phi", times, data, np.full(times.size, 0.01), "phi"),)
    names = ("I", "M_max", "b_r", "m", "k_f", "c_f")
    free = tuple(FreeParameter(n, float(getattr(params, n)), 0.0) for n in names)
    result = identify(Problem((exp,), meas, free), QUIET)
    rank = result.identifiability.rank
    assert 1 <= rank < len(names)
    assert result.dof == times.size - rank
    assert result.misfit.p_value == pytest.approx(
        chi2_survival(result.chi2, times.size - rank), rel=1e-12
    )


def test_a_fit_whose_every_start_overflows_names_the_measurement():
    """M_max = 1e300 turns the lift at 0.8 s with phi ~ 1e187 rad: that residual, squared,
    overflows, every start fails, and the error names the measurement and its |z|
    (until 2026-12-22 it said only "check the recipe")."""
    problem = _lift_problem((FreeParameter("M_max", 1e300, 0.0),))
    settings = dataclasses.replace(QUIET, starts=2, max_iter=3)
    with pytest.raises(cj.InputError) as info:
        identify(problem, settings)
    message = str(info.value)
    assert message.startswith("every start of the fit failed (non-finite loss): at the")
    assert "M_max = 1e+300" in message and "phi at 0.8 s: model " in message
    assert "time to 60 deg" not in message  # an event time stays within the run
    assert len(message.splitlines()) == 1


def test_a_start_that_ends_on_a_run_that_is_not_ok_has_not_converged():
    """From M_max = 1e200 N m the instant lift diverges (phi beyond 1e6 rad at once, so
    it reaches 60 deg at the first step) and the loss is flat in ln M_max there. Until
    2026-12-22 these starts ended as "max_iter" (from 1e200 in the thermal prototype
    lift, "converged"), with nothing said of the run; now each is stalled, naming the
    experiment whose run is not ok, and the fit is not converged."""
    exp = Experiment("lift", cj.LiftModel(), cj.LiftParams(), 1.5)
    meas = (EventTime("lift", "phi", math.radians(60), 0.75, 0.01, "time to 60 deg"),)
    problem = Problem((exp,), meas, (FreeParameter("M_max", 1e200, 0.0, 1e300),))
    result = identify(problem, dataclasses.replace(QUIET, starts=2, max_iter=5))
    assert [s["status"] for s in result.starts] == [
        "stalled: the run of experiment lift is not ok"
    ] * 2
    assert not result.converged and not bool(result.trajectories["lift"].ok)


def test_a_fitted_sigma_beside_a_fixed_one_is_found_by_refits_each_recorded():
    """A phi trace whose sigma is fitted (true 0.02 rad, started at 0.1) beside a point
    value of fixed sigma: the sigma weights the trace against the point, so identify
    alternates (sigma at its maximum-likelihood value, refit from the optimum) until
    no sigma moves by 0.1 %. Each refit is in FitResult.refits, and the result's
    convergence is the last one's."""
    truth = cj.LiftParams(M_max=2.1)
    ref = cj.simulate(cj.LiftModel(), truth, 1.0, 5e-3, save_every=10)
    times = np.asarray(ref.t)
    noise = 0.02 * np.random.default_rng(4).normal(size=times.size)
    trace = TraceMeasurement(
        "e", "phi", times, np.asarray(ref.q[:, 0]) + noise, np.full(times.size, 0.1),
        "phi", sigma_fit=True,
    )  # fmt: skip
    point = PointValue("e", "phi", 0.5, float(ref.q[10, 0]) + 0.05, 0.05, "phi at 0.5 s")
    exp = Experiment("e", cj.LiftModel(), cj.LiftParams(), 1.0, 5e-3)
    free = (FreeParameter("M_max", 1.9, 1.6, 5.0),)
    result = identify(Problem((exp,), (trace, point), free), QUIET)
    sigma = result.noise["sigma_phi.e"]
    assert abs(sigma["value"] - 0.02) < 3 * sigma["stderr"]
    assert len(result.refits) >= 2  # the first moves sigma from 0.1 to about 0.02
    assert all(r["reason"].startswith("sigma pass ") for r in result.refits)
    assert [int(r["reason"].split()[2][:-1]) for r in result.refits] == list(
        range(1, len(result.refits) + 1)
    )
    assert result.refits[-1]["status"] == "converged" and result.converged
