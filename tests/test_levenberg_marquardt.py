"""The Levenberg-Marquardt engine: known least-squares solutions, failed starts,
max_iter, agreement with L-BFGS on a fit, and the refusal for scalar objectives."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

import caterjax as cj
from caterjax.inference.identify import identify
from caterjax.inference.measurements import Experiment, TraceMeasurement
from caterjax.inference.problem import Problem
from caterjax.optim.bounds import FreeParameter
from caterjax.optim.engine import (
    Iteration,
    Settings,
    minimize,
    minimize_loss,
)
from caterjax.optim.levenberg_marquardt import ABANDON_GAP, MAX_STEP, far_behind

LM = Settings(optimizer="lm", progress=False, profile=False, gtol=1e-14)


def test_linear_least_squares_in_one_or_two_steps():
    """An overdetermined linear problem: LM reaches the normal-equations solution."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(30, 4))
    b = rng.normal(size=30)
    exact = np.linalg.lstsq(A, b, rcond=None)[0]
    starts = rng.normal(size=(3, 4)) * 5
    results = minimize(lambda z, aux: jnp.asarray(A) @ z - b, starts, LM)
    for r, start in zip(results, starts, strict=True):
        assert r.status == "converged"
        # steps are capped at MAX_STEP per parameter (a trust bound in z): the walk to
        # the solution, then a few Gauss-Newton steps
        walk = int(np.ceil(np.max(np.abs(start - exact)) / MAX_STEP))
        assert r.iterations <= walk + 6
        np.testing.assert_allclose(r.z, exact, rtol=1e-9, atol=1e-9)


def test_rosenbrock_residuals_reach_the_minimum():
    """r = (10 (z1 - z0^2), 1 - z0): zero residual at (1, 1), a curved valley."""

    def residuals(z, aux):
        return jnp.stack([10.0 * (z[1] - z[0] ** 2), 1.0 - z[0]])

    starts = np.array([[-1.2, 1.0], [2.0, -1.0], [0.0, 0.0], [-3.0, 8.0]])
    results = minimize(residuals, starts, LM)
    for r in results:
        assert r.status == "converged"
        assert r.iterations <= 50  # accepted and rejected steps together
        np.testing.assert_allclose(r.z, [1.0, 1.0], atol=1e-8)


def test_progress_events_and_iterations():
    events = []
    settings = dataclasses.replace(LM, progress=events.append, chunk=2)
    results = minimize(
        lambda z, aux: jnp.stack([10.0 * (z[1] - z[0] ** 2), 1.0 - z[0]]),
        np.array([[-1.2, 1.0]]),
        settings,
    )
    assert events and all(isinstance(e, Iteration) for e in events)
    assert events[-1].running == 0
    assert events[-1].iteration == results[0].iterations


def test_non_finite_start_fails_and_is_frozen_others_unaffected():
    """A start whose loss is NaN is failed and frozen; a trial step into a NaN region is
    only rejected; the other starts converge as if alone."""

    def residuals(z, aux):
        return jnp.where(z[0] > 3.0, jnp.nan, z - 1.0)

    starts = np.array([[5.0, 0.0], [0.0, 0.0], [2.0, -1.0], [2.9, 2.9]])
    results = minimize(residuals, starts, LM)
    assert results[0].status.startswith("failed")
    np.testing.assert_array_equal(results[0].z, starts[0])
    assert all(r.status == "converged" for r in results[1:])
    for r in results[1:]:
        np.testing.assert_allclose(r.z, [1.0, 1.0], atol=1e-8)
    alone = minimize(residuals, starts[1:2], LM)[0]
    np.testing.assert_array_equal(alone.z, results[1].z)
    assert alone.iterations == results[1].iterations


@pytest.mark.parametrize("max_iter", [1, 3, 7])
def test_max_iter_is_respected(max_iter):
    """A problem LM cannot finish in max_iter iterations stops at exactly max_iter."""

    def residuals(z, aux):
        return jnp.stack([100.0 * (z[1] - z[0] ** 2), 1.0 - z[0]])

    settings = dataclasses.replace(LM, max_iter=max_iter, chunk=2)
    results = minimize(residuals, np.array([[-3.0, 8.0], [-2.0, 5.0]]), settings)
    for r in results:
        assert r.status == "max_iter"
        assert r.iterations == max_iter


def test_far_behind_rule():
    """Abandon only running starts well above a converged one that barely moved."""
    loss = np.array([10.0, 500.0, 500.0, 40.0, 500.0])
    last = np.array([10.0, 501.0, 900.0, 40.1, 501.0])
    converged = np.array([True, False, False, False, False])
    running = np.array([False, True, True, True, False])
    # 1: 490 above, closed 1 (< 1 %): abandoned; 2: closed 400: kept; 3: within the
    # gap of 50 (loss units): kept; 4: not running
    left = np.full(5, 50.0)
    np.testing.assert_array_equal(
        far_behind(loss, last, converged, running, left), [False, True, False, False, False]
    )
    # 2 closed 400 of 490 in its last chunk: with 1 chunk left it cannot draw level
    np.testing.assert_array_equal(
        far_behind(loss, last, converged, running, np.ones(5)),
        [False, True, True, False, False],
    )
    assert not far_behind(loss, last, ~converged & False, running, left).any()  # no peer
    assert ABANDON_GAP == 50.0


def test_a_start_creeping_far_above_a_converged_one_is_abandoned():
    """Per-start problems (aux): start 0 converges at once; start 1 creeps along a
    steep curved valley with a constant residual of 100 (loss >= 5000). Alone it runs
    on; beside the converged start it is abandoned after a few chunks."""

    def residuals(z, a):
        easy = jnp.stack([z[0] - 1.0, z[1] - 1.0, 0.0])
        hard = jnp.stack([100.0 * (z[1] - z[0] ** 2), 1.0 - z[0], 100.0])
        return jnp.where(a[0] > 0, hard, easy)

    starts = np.array([[0.0, 0.0], [-3.0, 8.0]])
    both = minimize(residuals, starts, LM, aux=np.array([[0.0], [1.0]]))
    alone = minimize(residuals, starts[1:], LM, aux=np.array([[1.0]]))[0]
    assert both[0].status == "converged"
    assert both[1].status.startswith("abandoned")
    assert alone.status != both[1].status
    assert both[1].iterations < alone.iterations
    assert both[1].loss > 5000.0


def test_aux_and_batch_padding():
    """Per-start constants reach the residuals; padding the batch changes nothing."""
    aux = np.array([[1.0], [-2.0], [0.5]])

    def residuals(z, a):
        return z - a[0]

    plain = minimize(residuals, np.zeros((3, 2)), LM, aux=aux)
    padded = minimize(residuals, np.zeros((3, 2)), LM, aux=aux, batch=8)
    assert len(padded) == 3
    for r, q, a in zip(plain, padded, aux, strict=True):
        np.testing.assert_allclose(r.z, a[0], atol=1e-12)
        np.testing.assert_array_equal(r.z, q.z)


def test_lm_is_refused_for_a_scalar_objective():
    with pytest.raises(cj.InputError, match="least-squares"):
        minimize_loss(lambda z, aux: jnp.sum(z**2), np.zeros((1, 2)), LM)


def test_lm_is_refused_in_a_design_spec():
    from caterjax.design.optimize_spec import parse_optimize_spec

    doc = {
        "sweep": {"model": "crawl", "t_end": 2.0},
        "optimize": {"optimizer": "lm"},
        "design": {"k_E_hot": {"init": 10.0, "lower": 2.0, "upper": 30.0}},
    }
    with pytest.raises(cj.InputError, match="optimize.optimizer = 'lm' is not allowed"):
        parse_optimize_spec(doc)
    doc["optimize"] = {}
    assert parse_optimize_spec(doc).settings.optimizer == "lbfgs"


def test_lm_agrees_with_lbfgs_on_a_lift_trace_fit():
    """A noisy synthetic lift-angle trace (instant model): LM and L-BFGS find the same
    optimum, well inside one standard error, and LM needs fewer iterations."""
    model = cj.LiftModel()
    traj = cj.simulate(model, cj.LiftParams(M_max=2.1, b_r=0.05), 1.5, save_every=10)
    times = np.asarray(traj.t)
    noise = np.random.default_rng(0).normal(size=times.size)
    data = np.asarray(traj.q[:, 0]) + 0.01 * noise
    exp = Experiment("lift", model, cj.LiftParams(), 1.5)
    meas = (TraceMeasurement("lift", "phi", times, data, np.full(times.size, 0.01), "phi"),)
    free = (FreeParameter("M_max", 1.9, 1.6, 5.0), FreeParameter("b_r", 0.033, 0.0))
    problem = Problem((exp,), meas, free)
    fits = {
        # profiles only where the test reads them
        name: identify(
            problem,
            Settings(optimizer=name, starts=2, progress=False, profile=name == "lm"),
        )
        for name in ("lm", "lbfgs")
    }
    lm, lb = fits["lm"], fits["lbfgs"]
    assert lm.converged
    for name in lm.names:
        assert abs(lm.params[name] - lb.params[name]) < 0.05 * lm.stderr[name]
        lo, hi = lm.profile[name]
        assert lo < lm.params[name] < hi
    assert lm.chi2 <= lb.chi2 + 1e-6
    best_lm = min(s["iterations"] for s in lm.starts)
    assert best_lm < min(s["iterations"] for s in lb.starts)
