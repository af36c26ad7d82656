"""solvers.lockstep: the error estimate compared at every step of the run at twice the
step (Model.estimate_every_step, the planar body).

Checked against the definition computed independently from two plain runs: the run at
h saved after every second step and the run at 2h saved after every step, so the
estimate must be SAFETY max |q_h - q_2h| / (2^p - 1) over all their common states, for
even and odd step counts, save intervals that are odd, one design and a batch, and a
tolerance's refinements (substeps). The formerly unbounded thermal designs are in
tests/test_planar_accuracy.py.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import caterjax
from caterjax.solvers.integrate import SAFETY

MODEL = caterjax.PlanarModel(activation="instant", n_segments=2)
PARAMS = caterjax.PlanarParams()
DT = 5e-4


def _every_step(params, t_end: float, h: float) -> float:
    """SAFETY max |q_h - q_2h| / 3 over every state of the run at 2h (ARS(2,2,2),
    order 2), from two plain runs of `params` (one design) to t_end with step h."""
    n = round(t_end / h)
    fine = caterjax.simulate(MODEL, params, t_end, h)
    coarse = caterjax.simulate(MODEL, params, 2 * h * (n // 2), 2 * h)
    q_f = np.asarray(fine.q)[: 2 * (n // 2) + 1 : 2]
    return SAFETY * float(np.max(np.abs(q_f - np.asarray(coarse.q)))) / 3.0


@pytest.mark.parametrize(
    "t_end, save_every",
    [(0.5, 25), (0.4995, 1)],  # 1000 steps saved every odd count; 999 steps
)
def test_estimate_is_the_difference_at_every_step(t_end, save_every):
    """float64 (conftest.py); measured 2026-12-24: agreement to 1.2e-11 relative on
    1 s runs."""
    traj = caterjax.simulate(
        MODEL, PARAMS, t_end, DT, save_every=save_every, estimate_error=True
    )
    want = _every_step(PARAMS, t_end, float(traj.h))
    assert want > 0
    np.testing.assert_allclose(float(traj.err_est), want, rtol=1e-8)


def test_batched_and_refined_estimates_are_each_designs_own():
    """simulate_batch's per-design estimate equals each design's own run's, and a
    refinement's (substeps = 2, the run at h / 2) equals the plain run's at h / 2."""
    k = jnp.array([8.0, 16.0])
    p = PARAMS.replace(k_E_hot=k)
    batch = caterjax.simulate_batch(MODEL, p, 0.5, DT, save_every=20, estimate_error=True)
    refined = caterjax.simulate_batch(
        MODEL, p, 0.5, DT, save_every=20, estimate_error=True, substeps=2
    )
    for i, ki in enumerate(np.asarray(k)):
        one = PARAMS.replace(k_E_hot=float(ki))
        np.testing.assert_allclose(
            float(batch.err_est[i]), _every_step(one, 0.5, DT), rtol=1e-8
        )
        np.testing.assert_allclose(
            float(refined.err_est[i]), _every_step(one, 0.5, DT / 2), rtol=1e-8
        )


def test_one_step_run_has_no_estimate():
    traj = caterjax.simulate(MODEL, PARAMS, DT, DT, estimate_error=True)
    assert np.isnan(float(traj.err_est))


def test_a_given_coarse_run_is_refused():
    """Its samples cannot stand for a comparison at every step."""
    p = PARAMS.replace(k_E_hot=jnp.array([8.0, 16.0]))
    coarse = np.zeros((2, 3, 6))
    with pytest.raises(caterjax.InputError, match="coarse is given for the 'planar'"):
        caterjax.simulate_batch(
            MODEL, p, 0.02, 0.01, save_every=2, estimate_error=True, coarse=coarse
        )


def test_a_run_whose_run_at_twice_the_step_overflowed_is_not_ok():
    """At 4e-3 s the default planar crawl is stable but its run at 8e-3 s overflows
    (inf, then NaN) by 8 s. Its comparison at every step gave NaN, which passed the
    "estimate" check: ok with err_est NaN, and the run moved 0.559 m where the default
    step's moves 0.315 m (found 2026-12-24)."""
    traj = caterjax.simulate(MODEL, PARAMS, 8.0, 4e-3, save_every=50, estimate_error=True)
    assert bool(traj.checks["finite"])  # the run itself did not diverge
    assert not bool(traj.checks["estimate"]) and not bool(traj.ok)
    assert float(traj.err_est) > 1e6
