"""The links' stroke limits (docs/model.md 3.3) and the crawl's physical envelope."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference

import caterjax as cj
from caterjax.models.crawl.outputs import STEP_EVIDENCE, chain_factor
from caterjax.models.crawl.stops import stop_force

NO_STOPS = {"e_max": 1e3, "e_min": -1e3}


@pytest.mark.parametrize("n", [2, 3])
def test_default_stops_do_not_change_the_default_crawl(n):
    model = cj.CrawlModel(n_segments=n)
    with_stops = cj.simulate(model, cj.CrawlParams(), 6.0)
    without = cj.simulate(model, cj.CrawlParams(**NO_STOPS), 6.0)
    assert float(np.max(np.abs(with_stops.q - without.q))) <= 1e-9
    e = np.asarray(with_stops.q[:, :-1] - with_stops.q[:, 1:])
    # the link ranges of docs/model.md: [-0.040, 0.158] m (n = 2), [-0.078, 0.193] (3)
    low, high = {2: (-0.040, 0.158), 3: (-0.078, 0.193)}[n]
    assert e.min() == pytest.approx(low, abs=1e-3) and e.max() == pytest.approx(
        high, abs=1e-3
    )


def test_stop_force_is_zero_inside_and_a_stiff_spring_beyond():
    p = cj.CrawlParams()
    inside = stop_force(np.array([0.0, 0.3, -0.1]), np.zeros(3), p)
    # 10 cm (100 smoothing lengths) from a stop: k_s s_s e^-100 = 4e-44 N
    assert np.all(np.abs(np.asarray(inside)) < 1e-40)
    # 1 cm (10 s_s) beyond a stop: k_s (e - e_max) to within k_s s_s e^-10 = 4.5e-5 N
    beyond = float(stop_force(np.array(p.e_max + 0.01), np.array(0.0), p))
    assert beyond == pytest.approx(-p.k_s * 0.01, abs=1e-4)
    below = float(stop_force(np.array(p.e_min - 0.01), np.array(0.1), p))
    # plus the damping at a contact weight 1 - e^-10
    assert below == pytest.approx(p.k_s * 0.01 - p.c_s * 0.1, abs=2e-4)


def test_stop_force_equals_the_softplus_form_and_its_derivative():
    # the one-exponential evaluation against the definition k_s s_s [sp(z_lo) - sp(z_hi)]
    # - c_s de [sigmoid(z_lo) + sigmoid(z_hi)], written with jax.nn, float64, from far
    # inside (z = -500) through both stops to far beyond them
    p = cj.CrawlParams()
    e = jnp.concatenate(
        [jnp.linspace(p.e_min - 0.02, p.e_min + 0.02, 401), jnp.linspace(-0.1, 0.4, 51)]
        + [jnp.linspace(p.e_max - 0.02, p.e_max + 0.02, 401)]
    )
    de = 0.1 * jnp.ones_like(e)

    def definition(e, de):
        lo, hi = (p.e_min - e) / p.s_s, (e - p.e_max) / p.s_s
        sp, sg = jax.nn.softplus, jax.nn.sigmoid
        return p.k_s * p.s_s * (sp(lo) - sp(hi)) - p.c_s * de * (sg(lo) + sg(hi))

    np.testing.assert_allclose(
        stop_force(e, de, p), definition(e, de), rtol=1e-12, atol=1e-15
    )
    slope = jax.vmap(jax.grad(stop_force), in_axes=(0, 0, None))(e, de, p)
    expected = jax.vmap(jax.grad(definition))(e, de)
    np.testing.assert_allclose(slope, expected, rtol=1e-10, atol=1e-12)


def test_engaged_stops_match_the_scipy_reference(as_floats):
    # stops at +-3 cm bind every phase: the expander pushes to 0.1 m, the chain hits e_max
    params = cj.CrawlParams(e_max=0.03, e_min=-0.03)
    traj = cj.simulate(cj.CrawlModel(), params, 3.0, 2.5e-4)
    rhs = reference.crawl_rhs_fast(as_floats(params), 2)
    final = reference.samples(rhs, np.zeros(4), [0.0, 3.0])[-1, :2]
    e = np.asarray(traj.q[:, 0] - traj.q[:, 1])
    assert e.max() > 0.03  # engaged
    np.testing.assert_allclose(np.asarray(traj.q[-1]), final, rtol=0, atol=1e-4)
    assert bool(traj.ok)


def test_resonant_gait_is_bounded_by_the_stops():
    # docs/model.md: at t_phase = 0.38 s the default stops bound the link to
    # [-0.203, 0.314] m, x(6 s) = 2.988, 3.144 m (converged step); unlimited
    # [-0.25, 0.35] m, x(6 s) = 3.094, 3.288 m
    traj = cj.simulate(cj.CrawlModel(), cj.CrawlParams(t_phase=0.38), 6.0, 2.5e-4)
    e = np.asarray(traj.q[:, 0] - traj.q[:, 1])
    assert e.min() == pytest.approx(-0.203, abs=1e-3)
    assert e.max() == pytest.approx(0.314, abs=1e-3)
    np.testing.assert_allclose(np.asarray(traj.q[-1]), [2.988, 3.144], atol=2e-3)
    free = cj.simulate(
        cj.CrawlModel(), cj.CrawlParams(t_phase=0.38, **NO_STOPS), 6.0, 2.5e-4
    )
    np.testing.assert_allclose(np.asarray(free.q[-1]), [3.094, 3.288], atol=2e-3)


def test_a_stiff_expander_at_the_default_step_is_not_ok():
    # k_E_hot = 1e4 N/m: omega h = 0.32, growth exponent 7.5 > 3; the default step gives
    # a wrong answer (the converged one is [-0.063, -0.110] m), and so does its error
    # estimate (err_est 2.1 m: beyond STEP_EVIDENCE, which would pass the check)
    traj = cj.simulate(cj.CrawlModel(), cj.CrawlParams(k_E_hot=1e4), 6.0)
    assert not bool(traj.ok) and not bool(traj.checks["step"])
    estimated = cj.simulate(
        cj.CrawlModel(), cj.CrawlParams(k_E_hot=1e4), 6.0, estimate_error=True
    )
    assert float(estimated.err_est) > 1.0 and not bool(estimated.checks["step"])
    fine = cj.simulate(cj.CrawlModel(), cj.CrawlParams(k_E_hot=1e4), 6.0, 1.25e-4)
    assert bool(fine.checks["step"])


def test_an_error_estimate_within_step_evidence_passes_the_step_check():
    """The prototype preset with five segments for 20 s at the default step: growth
    exponent 3.13 > STEP_GROWTH, so without an error estimate the run is flagged, yet
    friction damps the mode: its err_est (3.5e-7 m, measured 2026-12-25) is within
    STEP_EVIDENCE, the run passes, and its positions are within 1e-6 m of the run at a
    sixteenth of the step (measured 5.9e-8 m; the run at twice the step, which the
    estimate compares, would have grown an undamped mode e^21 times more)."""
    params, activation = cj.CrawlModel.presets()["prototype"]
    model = cj.CrawlModel(n_segments=5, activation=activation)
    plain = cj.simulate(model, params, 20.0, save_every=5)
    assert not bool(plain.checks["step"]) and not bool(plain.ok)
    traj = cj.simulate(model, params, 20.0, save_every=5, estimate_error=True)
    assert float(traj.err_est) <= STEP_EVIDENCE
    assert bool(traj.checks["step"]) and bool(traj.ok)
    fine = cj.simulate(model, params, 20.0, 1e-3 / 16, save_every=80)
    np.testing.assert_allclose(np.asarray(traj.q), np.asarray(fine.q), rtol=0, atol=1e-6)


@pytest.mark.parametrize("n", range(2, 9))
def test_the_chain_factor_bounds_the_chains_fastest_mode(n):
    """omega_max^2 <= chain_factor(n) max k / min m, with equality for equal springs
    and masses (the path Laplacian's largest eigenvalue), on 200 random chains."""
    laplacian = (
        np.diag(np.r_[1.0, np.full(n - 2, 2.0), 1.0]) - np.eye(n, k=1) - np.eye(n, k=-1)
    )
    assert np.linalg.eigvalsh(laplacian).max() == pytest.approx(chain_factor(n), rel=1e-12)
    rng = np.random.default_rng(n)
    for _ in range(200):
        k, m = rng.uniform(1.0, 1e4, n - 1), rng.uniform(0.05, 1.0, n)
        d = np.eye(n)[:-1] - np.eye(n)[1:]  # link l's extension, e_l = x_l - x_{l+1}
        K, inv_sqrt_m = d.T @ np.diag(k) @ d, 1.0 / np.sqrt(m)
        fastest = np.linalg.eigvalsh(inv_sqrt_m[:, None] * K * inv_sqrt_m).max()
        assert fastest <= chain_factor(n) * k.max() / m.min() * (1 + 1e-12)


def test_the_prototype_crawl_of_three_segments_passes_the_step_check():
    """The prototype preset (thermal; the cold 2 mm expander is 3.5e3 N/m) with three
    segments over 6 s at the default step: growth exponent 2.3 (4.1 when the check
    took the endless chain's factor 4, which flagged it), and its positions within
    1e-7 m of the run at a quarter of the step (measured 7.5e-9 m)."""
    model, params = (
        cj.CrawlModel(n_segments=3, activation="thermal"),
        cj.CrawlParams(delta_E=0.010, delta_C=-0.010),
    )
    traj = cj.simulate(model, params, 6.0)
    assert bool(traj.ok) and bool(traj.checks["step"])
    fine = cj.simulate(model, params, 6.0, 2.5e-4, save_every=4)
    np.testing.assert_allclose(np.asarray(traj.q), np.asarray(fine.q), rtol=0, atol=1e-7)


def test_a_link_far_beyond_its_stop_is_not_ok():
    # stops too soft for the spring: k_s = 1 N/m cannot stop a 10 N/m expander
    traj = cj.simulate(cj.CrawlModel(), cj.CrawlParams(e_max=0.02, k_s=1.0), 6.0)
    assert not bool(traj.checks["stops"]) and not bool(traj.ok)
