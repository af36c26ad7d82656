"""Gauss-Newton uncertainty, identifiability verdicts and profile intervals."""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np
import pytest

import caterjax as cj
from caterjax.inference.measurements import EventTime, Experiment, TraceMeasurement
from caterjax.inference.problem import Problem
from caterjax.inference.uncertainty import (
    CHI2_95,
    PROFILE_REACH,
    analyse,
    chi2_survival,
    profile,
    profile_notes,
    rescaled,
)
from caterjax.optim.bounds import FreeParameter
from caterjax.optim.engine import Settings


@dataclasses.dataclass(frozen=True, eq=False)
class LinearProblem:
    """r = (A p - y) / sigma: the Gauss-Newton covariance is exact, (A^T A)^-1 sigma^2."""

    A: np.ndarray
    y: np.ndarray
    sigma: float
    free: tuple

    @property
    def names(self):
        return tuple(f.name for f in self.free)

    def residuals(self, p):
        return (jnp.asarray(self.A) @ p - self.y) / self.sigma

    def jacobian(self, p):
        return self.residuals(p), jnp.asarray(self.A) / self.sigma


def _linear(A, y, sigma=0.1):
    A = np.asarray(A, float)
    free = tuple(FreeParameter(f"p{i}", 1.0) for i in range(A.shape[1]))
    return LinearProblem(np.asarray(A, float), np.asarray(y, float), sigma, free)


def test_standard_errors_and_correlations_of_a_linear_model():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(20, 3))
    problem = _linear(A, A @ [1.0, 2.0, 3.0])
    ident = analyse(problem, [1.0, 2.0, 3.0])
    cov = np.linalg.inv(A.T @ A) * 0.1**2
    np.testing.assert_allclose(ident.stderr, np.sqrt(np.diag(cov)), rtol=1e-10)
    corr = cov / np.outer(np.sqrt(np.diag(cov)), np.sqrt(np.diag(cov)))
    np.testing.assert_allclose(ident.correlation, corr, rtol=1e-9, atol=1e-12)
    assert all(v.startswith("well determined") for v in ident.verdicts.values())


def test_one_residual_two_parameters_is_flagged():
    problem = _linear([[1.0, 2.0]], [3.0])
    ident = analyse(problem, [1.0, 1.0])
    assert np.all(np.isnan(ident.stderr))
    assert all(v.startswith("not identifiable") for v in ident.verdicts.values())
    assert [d["status"] for d in ident.directions] == ["null"]


def test_profile_of_a_linear_model_is_estimate_plus_minus_1_96_se():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(15, 2))
    problem = _linear(A, A @ [1.0, -0.5] + 0.1 * rng.normal(size=15))
    p_hat = np.linalg.lstsq(A, problem.y, rcond=None)[0]
    ident = analyse(problem, p_hat)
    intervals = profile(problem, p_hat, ident, Settings(progress=False))
    half = math.sqrt(CHI2_95) * ident.stderr
    for j, name in enumerate(problem.names):
        lo, hi = intervals[name]
        # interpolated in sqrt(delta chi^2), a parabola's crossing is exact; what is
        # left is the re-optimisation's convergence
        np.testing.assert_allclose(
            [lo, hi], [p_hat[j] - half[j], p_hat[j] + half[j]], atol=1e-4 * ident.stderr[j]
        )


def test_a_scaled_profile_is_as_wide_as_the_scaled_standard_errors():
    """On a misfit the sigmas are taken as too small by a common factor: the profile of
    chi^2 / factor^2 ends at p_hat +- 1.96 scaled s.e., not at the stated sigmas'."""
    rng = np.random.default_rng(1)
    A = rng.normal(size=(15, 2))
    problem = _linear(A, A @ [1.0, -0.5] + 0.1 * rng.normal(size=15))
    p_hat = np.linalg.lstsq(A, problem.y, rcond=None)[0]
    ident = rescaled(analyse(problem, p_hat), problem, 8.0, "misfit")
    intervals = profile(problem, p_hat, ident, Settings(progress=False), scale=8.0)
    half = math.sqrt(CHI2_95) * ident.stderr
    for j, name in enumerate(problem.names):
        np.testing.assert_allclose(
            intervals[name], [p_hat[j] - half[j], p_hat[j] + half[j]], rtol=1e-4
        )


def test_a_misfit_fit_reports_profiles_as_wide_as_its_standard_errors():
    """A lift trace whose stated sigma is 10x too small: chi^2/dof ~ 100, a misfit, the
    standard errors scaled by ~10. Found 2026-12-24: the profile intervals beside them
    stayed at the stated sigma, ~10x narrower ('1.614 +- 0.00685, 95% profile [1.614,
    1.614]'); now both say the same."""
    from caterjax.inference.identify import identify

    truth = cj.LiftParams(M_max=2.1)
    ref = cj.simulate(cj.LiftModel(), truth, 1.0, 5e-3, save_every=10)
    t = np.asarray(ref.t)
    phi = np.asarray(ref.q[:, 0]) + 0.02 * np.random.default_rng(4).normal(size=t.size)
    trace = TraceMeasurement("lift", "phi", t, phi, np.full(t.size, 0.002), "phi")
    exp = Experiment("lift", cj.LiftModel(), cj.LiftParams(), 1.0, 5e-3)
    free = (FreeParameter("M_max", 1.9, 1.6, 5.0), FreeParameter("b_r", 0.033, 0.0))
    result = identify(Problem((exp,), (trace,), free), Settings(starts=1, progress=False))
    assert result.misfit.misfit and 5 < result.misfit.scale < 20
    for name, se in result.stderr.items():
        lo, hi = result.profile[name]
        half = (hi - lo) / 2
        assert half == pytest.approx(math.sqrt(CHI2_95) * se, rel=0.2), name


def test_a_misfit_restates_the_verdicts_from_the_scaled_standard_errors():
    """Found 2026-12-24: the verdict's percentage came from the unscaled s.e. while the
    printed s.e. was the scaled one (8x apart), and could carry the wrong label."""
    problem = _linear([[1.0], [1.0], [1.0]], [2.0, 2.0, 2.0], sigma=0.1)
    ident = analyse(problem, [2.0])  # s.e. 0.1 / sqrt(3) = 0.0577: 2.89 %
    assert ident.verdicts["p0"] == "well determined: +-2.89% (1 s.e.)"
    scaled = rescaled(ident, problem, 8.0, "misfit")
    assert scaled.stderr[0] == pytest.approx(8 * ident.stderr[0], rel=1e-12)
    assert scaled.verdicts["p0"] == "misfit; weakly determined: +-23% (1 s.e.)"
    np.testing.assert_array_equal(scaled.covariance, ident.covariance)  # (J^T J)^-1
    flat = _linear([[1.0, 2.0]], [3.0])  # not identifiable: its verdict is kept
    unident = analyse(flat, [1.0, 1.0])
    again = rescaled(unident, flat, 8.0, "misfit")
    assert again.verdicts == {k: f"misfit; {v}" for k, v in unident.verdicts.items()}


def test_an_open_profile_inside_the_bounds_qualifies_the_verdict():
    free = (FreeParameter("a", 1.0, 0.0, 10.0), FreeParameter("b", 1.0, 0.0, 1.2))
    problem = LinearProblem(np.eye(2), np.ones(2), 0.1, free)
    p_hat, se = np.array([1.0, 1.0]), np.array([0.1, 0.1])
    assert PROFILE_REACH == 5  # the note below: open within 0.5 of p_hat
    prof = {"a": (0.8, 1.2), "b": (0.8, None)}
    assert profile_notes(problem, p_hat, se, prof) == {}  # b's open end: its bound 1.2
    notes = profile_notes(problem, p_hat, se, {"a": (None, None), "b": (None, 1.1)})
    assert set(notes) == {"a", "b"}
    assert "open on the lower and upper sides" in notes["a"]
    assert "open on the lower side:" in notes["b"] and "less well" in notes["b"]


@pytest.mark.parametrize("dof", [1, 2, 3, 7, 30, 239, 1000])
def test_chi2_survival_matches_scipy(dof):
    from scipy.stats import chi2

    for x in (1e-6, 0.1, 0.5 * dof, dof, dof + 3 * math.sqrt(2 * dof), 4 * dof + 40):
        expected = chi2.sf(x, dof)
        got = chi2_survival(x, dof)
        assert abs(got - expected) <= 1e-12 + 1e-10 * expected, (dof, x, got, expected)


def _lift_trace_problem(free_names):
    """A noise-free instant lift angle trace and the named free parameters."""
    model = cj.LiftModel()
    params = cj.LiftParams()
    traj = cj.simulate(model, params, 1.5, save_every=20)
    times, phi = np.asarray(traj.t), np.asarray(traj.q[:, 0])
    exp = Experiment("lift", model, params, 1.5)
    meas = (TraceMeasurement("lift", "phi", times, phi, np.full(times.size, 0.01), "phi"),)
    free = tuple(FreeParameter(n, float(getattr(params, n)), 0.0) for n in free_names)
    return Problem((exp,), meas, free), np.array([getattr(params, n) for n in free_names])


def test_a_single_time_to_90_degrees_determines_one_combination():
    exp = Experiment("proto", cj.LiftModel("thermal"), cj.LiftParams(R_s=1.62), 6.0)
    meas = (EventTime("proto", "phi", math.pi / 2, 4.64, 0.05, "t90"),)
    free = (FreeParameter("R_s", 1.62, 0.0), FreeParameter("M_max", 1.9, 0.0))
    ident = analyse(Problem((exp,), meas, free), [1.62, 1.9])
    assert all(v.startswith("not identifiable") for v in ident.verdicts.values())
    assert len(ident.directions) == 1 and ident.directions[0]["status"] == "null"


def test_scaling_every_moment_and_the_inertia_together_is_a_null_direction():
    """I w' = M_max a - b_r w - m g R cos(phi) + floor: scaling I, M_max, b_r, m, k_f and
    c_f by one factor leaves the motion unchanged, so only ratios to I are determined."""
    names = ("I", "M_max", "b_r", "m", "k_f", "c_f")
    problem, p = _lift_trace_problem(names)
    ident = analyse(problem, p)
    null = [d for d in ident.directions if d["status"] == "null"]
    assert len(null) == 1
    loadings = np.abs(list(null[0]["loadings"].values()))
    np.testing.assert_allclose(loadings, 1 / math.sqrt(len(names)), rtol=1e-6)
    assert "only their ratios are determined" in null[0]["text"]
    assert all(v.startswith("not identifiable") for v in ident.verdicts.values())


def test_a_whole_trace_determines_moment_and_damping():
    problem, p = _lift_trace_problem(("M_max", "b_r"))
    ident = analyse(problem, p)
    assert np.all(np.isfinite(ident.stderr))
    assert not [d for d in ident.directions if d["status"] == "null"]
    assert ident.verdicts["M_max"].startswith("well determined")


def test_a_value_fitted_to_zero_is_not_called_unidentifiable():
    """Relative scaling at p = 0 would zero its column; the start's scale is used."""
    A = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    problem = dataclasses.replace(
        _linear(A, [0.0, 1.0, 1.0]),
        free=(FreeParameter("p0", -0.01), FreeParameter("p1", 1.0)),
    )
    ident = analyse(problem, [1e-14, 1.0])
    assert np.all(np.isfinite(ident.stderr))
    np.testing.assert_allclose(ident.stderr, np.sqrt(np.diag(np.linalg.inv(A.T @ A))) * 0.1)
    assert not ident.verdicts["p0"].startswith("not identifiable")


def test_a_value_fitted_to_zero_from_a_zero_start_is_not_called_unidentifiable():
    """A trace's time offset starts at 0 by default (fit/README.md) and fits to about
    0 on a clock that is right: there is no start's scale, so the bounds' is used.
    Found 2026-12-24: a recipe fitting a simulate trajectory.csv with a time_offset
    reported time_offset.e = -2.7e-11 as not identifiable, its stderr null."""
    A = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    problem = dataclasses.replace(
        _linear(A, [0.0, 1.0, 1.0]),
        free=(FreeParameter("p0", 0.0, -0.5, 0.5), FreeParameter("p1", 1.0)),
    )
    ident = analyse(problem, [-2.7e-11, 1.0])
    assert np.all(np.isfinite(ident.stderr))
    np.testing.assert_allclose(ident.stderr, np.sqrt(np.diag(np.linalg.inv(A.T @ A))) * 0.1)
    assert not ident.verdicts["p0"].startswith("not identifiable")
    assert not [d for d in ident.directions if d["status"] == "null"]
    # its precision is stated against its scale, not as a percentage of -2.7e-11
    # ("poorly determined: the 1 s.e. range (+-3e11 %, about) exceeds it" until now)
    se = float(ident.stderr[0])
    assert ident.verdicts["p0"] == (
        f"weakly determined: +-{se:.3g} (1 s.e.) about -2.7e-11, {se / 0.5:.2%} of its"
        " scale 0.5"
    )
    assert ident.verdicts["p1"] == f"well determined: +-{ident.stderr[1]:.2%} (1 s.e.)"


def test_a_tiny_standard_error_is_not_stated_as_zero():
    """A long trace determines a parameter to a few 1e-5 of its value. Found
    2026-12-25 on a 1e6-sample crawl trace: every verdict read "well determined:
    +-0.00% (1 s.e.)"; below 0.1 % the percentage now has two significant digits."""
    problem = _linear([[1.0], [1.0], [1.0]], [2.0, 2.0, 2.0], sigma=1e-4)
    ident = analyse(problem, [2.0])  # s.e. 1e-4 / sqrt(3) = 5.77e-5: 0.0029 %
    assert ident.verdicts["p0"] == "well determined: +-0.0029% (1 s.e.)"
    tiny = analyse(_linear([[1.0], [1.0], [1.0]], [2.0, 2.0, 2.0], sigma=1e-7), [2.0])
    assert tiny.verdicts["p0"] == "well determined: +-2.9e-06% (1 s.e.)"
    # and above 0.1 % the two decimals stay
    edge = analyse(_linear([[1.0]], [2.0], sigma=2.2e-3), [2.0])  # 0.11 %
    assert edge.verdicts["p0"] == "well determined: +-0.11% (1 s.e.)"


def test_a_value_at_its_bound_says_so():
    A = np.eye(2)
    free = (FreeParameter("p0", -0.5, upper=0.0), FreeParameter("p1", 1.0))
    problem = dataclasses.replace(_linear(A, [1.0, 1.0]), free=free)
    ident = analyse(problem, [0.0, 1.0])
    assert "at its upper bound 0" in ident.verdicts["p0"]
    assert "bound" not in ident.verdicts["p1"]


def test_a_value_at_its_bound_from_a_zero_start_says_so():
    """A time offset starts at 0 by default; fitted onto its bound it is within
    1e-6 of the bounds' magnitude of it, not of its start's 0. Found 2026-12-24: a
    time_offset.e fitted to -0.2 + 5.6e-12 (bounds -0.2, 0.2) had no bound note."""
    A = np.eye(2)
    free = (FreeParameter("p0", 0.0, -0.2, 0.2), FreeParameter("p1", 1.0))
    problem = dataclasses.replace(_linear(A, [1.0, 1.0]), free=free)
    ident = analyse(problem, [-0.2 + 5.6e-12, 1.0])
    assert "at its lower bound -0.2" in ident.verdicts["p0"]
    ident = analyse(problem, [-0.19, 1.0])
    assert "bound" not in ident.verdicts["p0"]


def test_a_million_point_trace_is_analysed_without_an_n_by_n_matrix():
    """A long trace (10^6 residuals, 2 parameters): the SVD works on the p x p triangle
    of a QR, never on a 10^6 x 10^6 matrix; the standard errors are the exact ones."""
    model, params = cj.LiftModel(), cj.LiftParams()
    times = np.linspace(0.0, 1.5, 1_000_000)
    phi = np.interp(times, *(np.asarray(a) for a in _lift_phi(model, params)))
    exp = Experiment("lift", model, params, 1.5)
    sigma = np.full(times.size, 0.01)
    meas = (TraceMeasurement("lift", "phi", times, phi, sigma, "phi"),)
    names = ("M_max", "b_r")
    free = tuple(FreeParameter(n, float(getattr(params, n)), 0.0) for n in names)
    problem = Problem((exp,), meas, free)
    p = np.array([getattr(params, n) for n in names])
    ident = analyse(problem, p)
    J = np.asarray(problem.jacobian(jnp.asarray(p))[1])
    exact = np.sqrt(np.diag(np.linalg.inv(J.T @ J)))
    np.testing.assert_allclose(ident.stderr, exact, rtol=1e-8)
    assert ident.verdicts["M_max"].startswith("well determined")


def _lift_phi(model, params):
    traj = cj.simulate(model, params, 1.5)
    return traj.t, traj.q[:, 0]


def test_rank_counts_the_determined_combinations():
    """Full rank for a whole trace of M_max and b_r; one fewer than six for the lift's
    scale family (I, M_max, b_r, m, k_f, c_f together), one of two for one residual."""
    assert analyse(*_lift_trace_problem(("M_max", "b_r"))).rank == 2
    names = ("I", "M_max", "b_r", "m", "k_f", "c_f")
    assert analyse(*_lift_trace_problem(names)).rank == 5
    assert analyse(_linear([[1.0, 2.0]], [3.0]), [1.0, 1.0]).rank == 1
