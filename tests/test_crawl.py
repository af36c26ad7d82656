"""The crawl chain (docs/model.md) against analytic solutions and scipy Radau."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference

import caterjax
from caterjax import CrawlModel, CrawlParams, PlanarModel, State
from caterjax.models.crawl import solve_friction
from caterjax.solvers import SCHEMES

G = 9.81
DT = 5e-3  # s, the base of the step ladders below (the lift's default step)


def radau_crawl(as_floats, params, n, t_end):
    """scipy Radau at rtol 1e-10 on the reference's Python-float right-hand side (the
    same equations as `reference.crawl_rhs`, checked equal in test_error_estimate.py;
    the default 6 s crawl in 6-7 s against 15-17 s)."""
    return reference.solve(
        reference.crawl_rhs_fast(as_floats(params), n), np.zeros(2 * n), t_end
    )


@pytest.fixture(scope="module")
def ref_default(as_floats):
    """The default 6 s two-segment crawl by scipy Radau, rtol 1e-10."""
    return radau_crawl(as_floats, CrawlParams(), 2, 6.0)


THREE = CrawlParams(m=np.array([0.2, 0.3, 0.15]), delta_C=-0.03)


@pytest.fixture(scope="module")
def ref_three(as_floats):
    """One period (3 s) of a three-segment chain with unequal masses, by Radau."""
    return radau_crawl(as_floats, THREE, 3, 3.0)


RESOLVED = CrawlParams(v_s=1e-2)


@pytest.fixture(scope="module")
def ref_resolved(as_floats):
    """2 s crawl with v_s = 1e-2 m/s (friction resolved by the default step), by Radau."""
    return radau_crawl(as_floats, RESOLVED, 2, 2.0)


def errors_against(sol, traj, n):
    """(max |x - x_ref| at the final time, max over all samples), in m."""
    t = np.asarray(traj.t, dtype=float)
    q = np.asarray(traj.q, dtype=float)
    ref_q = sol.sol(t)[:n].T
    return float(np.max(np.abs(q[-1] - ref_q[-1]))), float(np.max(np.abs(q - ref_q)))


# --- (a) analytic check: free damped oscillator of the relative coordinate -----------

M1, M2, K_EACH, B = 0.2, 0.3, 10.0, 0.5
OSCILLATOR = CrawlParams(
    m=np.array([M1, M2]), mu_off=0.0, mu_on=0.0, delta_E=0.0, delta_C=0.0,
    k_E_cold=K_EACH, k_E_hot=K_EACH, k_C_cold=K_EACH, k_C_hot=K_EACH, b=B,
)  # fmt: skip
Q0, V0 = np.array([0.01, -0.02]), np.array([0.1, 0.3])
OSC_INITIAL = State(jnp.asarray(Q0), jnp.asarray(V0), jnp.zeros(0))


def exact_extension(t):
    """e(t) of mu_red e'' + b e' + (k_E + k_C) e = 0 (underdamped), from (Q0, V0)."""
    mu_red = M1 * M2 / (M1 + M2)
    k = 2 * K_EACH
    w0 = math.sqrt(k / mu_red)
    zeta = B / (2 * math.sqrt(k * mu_red))
    wd = w0 * math.sqrt(1 - zeta**2)
    e0, de0 = Q0[0] - Q0[1], V0[0] - V0[1]
    decay = np.exp(-zeta * w0 * t)
    return decay * (e0 * np.cos(wd * t) + (de0 + zeta * w0 * e0) / wd * np.sin(wd * t))


def oscillator_error(dt, t_end=2.0, scheme=None):
    traj = caterjax.simulate(
        CrawlModel(), OSCILLATOR, t_end, dt, initial=OSC_INITIAL, scheme=scheme
    )
    t, q = np.asarray(traj.t), np.asarray(traj.q)
    return traj, float(np.max(np.abs(q[:, 0] - q[:, 1] - exact_extension(t))))


def test_relative_coordinate_is_the_analytic_damped_oscillator():
    # w0 = 12.9 rad/s, zeta = 0.16: 4 oscillations in 2 s, amplitude 0.03 m.
    traj, error = oscillator_error(1e-4)
    # Second order with error ~ 2.0 m/s^2 * dt^2 (measured 2.0e-8 m at dt = 1e-4):
    # tolerance 5e-8 m, 1.7e-6 of the amplitude.
    assert error <= 5e-8
    # The centre of mass moves uniformly: total momentum and no external force.
    masses = np.array([M1, M2])
    t, q = np.asarray(traj.t), np.asarray(traj.q)
    centre = q @ masses / masses.sum()
    velocity = V0 @ masses / masses.sum()
    np.testing.assert_allclose(centre, centre[0] + velocity * t, rtol=0, atol=1e-13)


@pytest.mark.parametrize("scheme", list(SCHEMES.values()), ids=list(SCHEMES))
def test_analytic_oscillator_converges_at_each_schemes_order(scheme, observed_order):
    errors = [oscillator_error(dt, scheme=scheme)[1] for dt in (1e-3, 5e-4, 2.5e-4)]
    # Measured: ARS(2,2,2) 2.001 and 2.000; IMEX Euler 1.003 and 1.001.
    for order in observed_order(errors):
        assert abs(order - scheme.order) <= 0.05, errors


# The one-step map of the undamped, frictionless chain is linear; on its oscillating
# mode (x = w h) it rotates by theta = x (1 + c_theta x^2 + O(x^4)) and scales by
# r = 1 + c_r x^4 + O(x^6). Derived by hand from each scheme's stages (docs/model.md
# 8.6): exact_flow (explicit midpoint load, trapezoid positions) c_theta = -1/48,
# c_r = -1/32; ARS(2,2,2)'s explicit half (stability function 1 + z + z^2/2)
# +1/6 and +1/8. The phase error sets the accuracy of a freely swinging segment.
PHASE_AND_GAIN = {"exact_flow": (-1 / 48, -1 / 32), "ars222": (1 / 6, 1 / 8)}


@pytest.mark.parametrize("name", list(PHASE_AND_GAIN))
def test_the_oscillators_phase_and_gain_per_step_are_the_derived_ones(name):
    c_theta, c_r = PHASE_AND_GAIN[name]
    params = OSCILLATOR.replace(b=0.0)
    w = math.sqrt(2 * K_EACH / (M1 * M2 / (M1 + M2)))
    # the map is linear, so any state gives it; one with both segments moving
    at = jnp.array([0.01, -0.02, 0.1, 0.3])
    for h in (5e-3, 2.5e-3):

        def step(z, h=h):
            start = State(z[:2], z[2:], jnp.zeros(0))
            traj = caterjax.simulate(
                CrawlModel(), params, h, h, initial=start, scheme=SCHEMES[name]
            )
            return jnp.concatenate([traj.q[-1], traj.v[-1]])

        eig = np.linalg.eigvals(np.asarray(jax.jacfwd(step)(at)))
        mode = eig[np.argmax(np.abs(eig.imag))]
        x = w * h
        # measured: within 0.3 % of the leading coefficients at x = 0.065 and 0.032
        np.testing.assert_allclose((np.angle(mode) / x - 1) / x**2, c_theta, rtol=0.02)
        np.testing.assert_allclose((abs(mode) - 1) / x**4, c_r, rtol=0.02)


# --- (b) momentum conservation with friction off ------------------------------------


@pytest.mark.parametrize(
    ("n", "m"),
    [(2, 0.2), (2, [0.2, 0.35]), (3, [0.2, 0.3, 0.15]), (4, 0.2)],
    ids=["n2", "n2-masses", "n3-masses", "n4"],
)
def test_momentum_is_conserved_without_friction(n, m):
    params = CrawlParams(m=np.asarray(m), mu_off=0.0, mu_on=0.0, delta_C=-0.05)
    v0 = np.linspace(0.1, -0.05, n)  # nonzero initial momentum
    initial = State(jnp.zeros(n), jnp.asarray(v0), jnp.zeros(0))
    traj = caterjax.simulate(CrawlModel(n_segments=n), params, 6.0, initial=initial)
    masses = np.broadcast_to(np.asarray(m, dtype=float), (n,))
    momentum = np.asarray(traj.v) @ masses
    # Link forces cancel in pairs: only rounding remains (measured <= 1.6e-15 kg m/s
    # over 1200 steps with velocities up to 11 m/s).
    np.testing.assert_allclose(momentum, v0 @ masses, rtol=0, atol=1e-12)
    # Not trivial: every actuator switched fully on and off and the segments moved.
    for name in ("heat_E", "heat_C"):
        s = np.asarray(traj.signals[name])
        assert s.max() > 0.99 and s.min() < 0.01
    assert np.max(np.abs(np.asarray(traj.q) - np.asarray(traj.q)[0])) > 0.05


# --- (c) against the independent Radau reference ------------------------------------


# dt -> (final, whole-run) error bounds in m. Measured, float64 and float32 alike:
# default 1e-3 s: 1.4e-6 final, 2.1e-5 whole run; 5e-3: 3.2e-5 and 1.75e-4; 1e-2: 6.9e-5
# and 3.2e-4. The whole-run error peaks at the phase switches, where friction is stiff
# (K = dt mu g / v_s ~ 50 at 5e-3).
DEFAULT_CRAWL_BOUNDS = {None: (1e-5, 1e-4), 5e-3: (1e-4, 3e-4), 1e-2: (1e-4, 1e-3)}


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@pytest.mark.parametrize("dt", list(DEFAULT_CRAWL_BOUNDS), ids=["default", "5e-3", "1e-2"])
def test_default_crawl_matches_radau(ref_default, dt, dtype):
    traj = caterjax.simulate(CrawlModel(), CrawlParams(), 6.0, dt, dtype=dtype)
    assert traj.q.dtype == dtype
    final, whole = errors_against(ref_default, traj, 2)
    final_bound, whole_bound = DEFAULT_CRAWL_BOUNDS[dt]
    # The project's target is 1e-4 m on the final positions (docs/model.md).
    assert final <= final_bound
    assert whole <= whole_bound
    # The chain crawls forward by ~0.24 m.
    assert np.all(np.asarray(caterjax.displacement(traj)) > 0.2)


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_three_segment_chain_with_unequal_masses_matches_radau(ref_three, dtype):
    traj = caterjax.simulate(CrawlModel(n_segments=3), THREE, 3.0, dtype=dtype)
    final, whole = errors_against(ref_three, traj, 3)
    # At the default dt = 1e-3 s: measured 2.5e-5 m final and 5.2e-5 m over the run
    # (both dtypes); second order below (1.1e-6 m at 2e-4 s, 6.5e-8 m at 5e-5 s).
    assert final <= 1e-4
    assert whole <= 2e-4


def test_displacement_and_mean_speed_are_taken_from_the_trajectory(ref_default):
    traj = caterjax.simulate(CrawlModel(), CrawlParams(), 6.0, save_every=10)
    q = np.asarray(traj.q)
    np.testing.assert_array_equal(np.asarray(caterjax.displacement(traj)), q[-1] - q[0])
    np.testing.assert_allclose(caterjax.mean_speed(traj), (q[-1] - q[0]) / 6.0, rtol=1e-15)


# --- (d) convergence order ----------------------------------------------------------


def test_convergence_order_with_resolved_friction(ref_resolved, observed_order):
    # v_s = 1e-2 m/s: the friction boundary layer (v_s / (mu_on g) = 1 ms) is resolved
    # from the default step on, and ARS(2,2,2) shows its order from dt = 5e-3 down.
    errors = []
    for dt in (DT, DT / 2, DT / 4):
        traj = caterjax.simulate(CrawlModel(), RESOLVED, 2.0, dt)
        errors.append(errors_against(ref_resolved, traj, 2))
    # Measured orders: final 1.90-1.93, whole run 1.96-1.97.
    for which in (0, 1):
        for order in observed_order([e[which] for e in errors]):
            assert 1.8 <= order <= 2.2, errors


def test_convergence_order_at_default_friction(ref_default, observed_order):
    # At the default v_s = 1e-3 m/s the friction solve is stiff (K = dt mu g / v_s = 49
    # at dt = 5e-3) and the error is pre-asymptotic for dt >= 6e-4 (orders measured
    # between 0.65 and 3.7 there). Second order is reached once dt mu g / v_s ~ 3:
    # dt = 5e-3/16, /32, /64 give orders 1.97 and 1.99 over the run, 1.88 and 1.93 at
    # the final time (errors 8.8e-7 -> 5.7e-8 m).
    errors = []
    for dt in (DT / 16, DT / 32, DT / 64):
        traj = caterjax.simulate(CrawlModel(), CrawlParams(), 2.0, dt, save_every=8)
        errors.append(errors_against(ref_default, traj, 2))
    for which in (0, 1):
        for order in observed_order([e[which] for e in errors]):
            assert 1.7 <= order <= 2.3, errors


# --- (e) towards hard Coulomb switching ----------------------------------------------


def test_anchored_segment_slip_vanishes_as_v_s_goes_to_zero():
    # Phase A (0-1 s): segment 2 is anchored (mu_on) while the hot expander pushes it
    # back with at most k_E_hot delta_E = 1 N < mu_on m g = 1.96 N, so hard Coulomb
    # friction holds it still. Regularised friction lets it creep at the quasi-static
    # speed v_s atanh(F / (mu_on m g)) <= v_s atanh(0.51) = 0.56 v_s.
    p = CrawlParams()
    creep = math.atanh(p.k_E_hot * p.delta_E / (p.mu_on * p.m * G))
    slips, fronts = [], []
    for v_s in (1e-2, 1e-3, 1e-4):
        # dt = 1e-3 keeps K = gamma dt mu g / v_s <= 29, inside the Newton's range.
        traj = caterjax.simulate(CrawlModel(), p.replace(v_s=v_s), 1.0, 1e-3)
        t, q = np.asarray(traj.t), np.asarray(traj.q)
        i0, i1 = np.searchsorted(t, 0.1), np.searchsorted(t, 0.9)
        slip = abs(q[i1, 1] - q[i0, 1])
        assert slip <= 0.8 * v_s * creep  # the creep bound over the 0.8 s window
        slips.append(slip)
        fronts.append(q[-1, 0])
    # Slip is proportional to v_s (measured 2.85e-4, 2.85e-5, 2.83e-6 m).
    assert slips[0] / slips[1] > 5 and slips[1] / slips[2] > 5
    # while the free front segment's stroke converges (differences shrink).
    assert abs(fronts[1] - fronts[2]) < abs(fronts[0] - fronts[1])
    assert fronts[2] > 0.05


@pytest.mark.parametrize("K", [0.1, 1.0, 10.0, 100.0])
def test_friction_solve_is_exact_and_never_reverses_motion(K):
    # v + h mu g tanh(v / v_s) = v_hat, in the Newton's documented range K <= 100.
    v_s, mu = 1e-3, 1.0
    h = K * v_s / (mu * G)
    v_hat = jnp.asarray(
        np.concatenate([-np.logspace(-8, 2, 300), [0.0], np.logspace(-8, 2, 300)])
    )
    v = solve_friction(v_hat, h, mu, v_s)
    residual = np.abs(np.asarray(v + h * mu * G * jnp.tanh(v / v_s) - v_hat))
    # Converged to rounding: measured <= 4e-16 relative to max(|v_hat|, v_s).
    assert np.all(residual <= 1e-13 * np.maximum(np.abs(np.asarray(v_hat)), v_s))
    # Friction only brakes: same sign as v_hat, never faster.
    assert np.all(np.asarray(v) * np.asarray(v_hat) >= 0)
    assert np.all(np.abs(np.asarray(v)) <= np.abs(np.asarray(v_hat)))


@pytest.mark.parametrize("v_hat", [0.0, 1e-7, -3e-4, 0.02])
def test_friction_solve_derivative_is_the_implicit_functions_at_zero_too(v_hat):
    """dv/dv_hat = 1 / (1 + K sech^2(v / v_s)) (implicit function), also at v_hat = 0,
    where the magnitude's derivative is 0; against central differences (step 1e-9 m/s,
    float64, at rounding 1e-7 relative of the slope)."""
    v_s, mu, h = 1e-3, 0.5, 2e-3
    K = h * mu * G / v_s
    slope = jax.grad(lambda x: solve_friction(x, h, mu, v_s))(v_hat)
    v = solve_friction(v_hat, h, mu, v_s)
    implicit = 1 / (1 + K / np.cosh(float(v) / v_s) ** 2)
    np.testing.assert_allclose(float(slope), implicit, rtol=1e-12)
    step = 1e-9
    central = (
        solve_friction(v_hat + step, h, mu, v_s) - solve_friction(v_hat - step, h, mu, v_s)
    ) / (2 * step)
    np.testing.assert_allclose(float(slope), float(central), rtol=1e-5)


def test_a_gait_that_is_no_gait_is_refused():
    """Found 2026-12-24 (an API pass): CrawlModel(gait="wave") failed with
    AttributeError ('str' object has no attribute 'n_segments')."""
    with pytest.raises(caterjax.InputError, match=r"^gait = 'wave' is not allowed: a"):
        CrawlModel(gait="wave")
    with pytest.raises(caterjax.InputError, match="^gait is for 3 segments; allowed"):
        CrawlModel(n_segments=2, gait=caterjax.wave_gait(3))
    assert CrawlModel(n_segments=3, gait=caterjax.wave_gait(3)).n_segments == 3


def test_the_number_of_segments_follows_the_gait():
    """As PlanarModel's follows its programme: CrawlModel(gait=wave_gait(3)) was refused
    ("gait is for 3 segments; allowed: ... n_segments = 2")."""
    model = CrawlModel(gait=caterjax.wave_gait(3))
    assert model.n_segments == 3
    assert model == CrawlModel(n_segments=3) and hash(model) == hash(CrawlModel(3))
    assert CrawlModel().n_segments == 2 and CrawlModel() == CrawlModel(n_segments=2)


def test_a_temperature_below_ambient_is_not_ok():
    """Heating cannot cool an element below ambient. h_c = 1.116e6 W/(m^2 K) (allowed:
    > 0) puts the contractor's h G / C at 2.006 at the default step, just past the
    explicit heating's stability limit of 2: without an error estimate the run was ok
    with the contractor at -4.7e5 degC (found 2026-12-24). At 1.1e6 (1.98, stable) it
    dips 1e-3 K below ambient (the heater's switching) and passes."""
    model = CrawlModel(activation="thermal")
    bad = caterjax.simulate(model, CrawlParams(h_c=1.116e6), 3.0)
    assert float(jnp.min(bad.T)) < -1e5 and bool(bad.checks["finite"])
    assert not bool(bad.checks["temperature"]) and not bool(bad.ok)
    good = caterjax.simulate(model, CrawlParams(h_c=1.1e6), 3.0)
    assert float(jnp.min(good.T)) > 20.0 - 1e-2
    assert bool(good.checks["temperature"]) and bool(good.ok)


def test_a_crawl_that_did_not_move_reads_zero_not_minus_zero():
    """The paper's thermal crawl (its springs never reach their transition within 6 s)
    moves 1.7e-13 and -2.7e-14 m; the headline read "0.0000, -0.0000" (found
    2026-12-25), as the planar body's "moved -0.0000 m"."""
    summary = {"displacement": [1.6592670353463118e-13, -2.6818928458194802e-14]}
    assert CrawlModel(activation="thermal").headline(summary) == (
        "crawl, thermal: displacement per segment (m): 0.0000, 0.0000"
    )
    assert CrawlModel().headline({"displacement": [-0.00004, -0.23]}) == (
        "crawl, instant: displacement per segment (m): 0.0000, -0.2300"
    )
    planar = PlanarModel(2, "instant")
    summary = {"displacement": -3e-15, "t_90_per_segment": [None, None]}
    assert planar.headline(summary).startswith(
        "planar, instant: centre of mass moved 0.0000 m"
    )


def test_a_gait_phase_too_short_for_the_smoothing_is_noted():
    """Until 2026-12-25 only the planar body noted a phase shorter than 2 ln 19 w
    (0.118 s at w = 20 ms); a crawl at t_phase = 0.05 s ran unnoted, its elements
    switched to 60 % at most. The note's peak is what the signals reach: expander 1,
    heated in phase 1 only, on a grid of 20,001 times over the period (0.1 s = 5 w,
    where the windows' normalisation lifts it above tanh(d / 4w) = 55 %)."""
    model, p = CrawlModel(), CrawlParams(t_phase=0.05)
    (note,) = model.run_notes(p, 6.0)
    assert note == (
        "each of the gait's 2 phases lasts 0.05 s, less than 5.9 w = 0.118 s (w = 0.02 s,"
        " the width of the smoothed signals): what it alone switches on or off reaches"
        " 60 % of full at most; lengthen them (t_phase) or give a smaller w"
    )
    t = np.linspace(0.0, 0.1, 20_001)
    _, heat_E, _ = model.gait.signals(t, 0.05, 0.02)
    assert f"{100 * float(heat_E[:, 0].max()):.0f} %" == "60 %"
    assert model.run_notes(CrawlParams(), 6.0) == []  # 1 s phases
    assert model.run_notes(p.replace(w=0.005), 6.0) == []  # 0.05 s = 10 w


def test_the_gaits_short_phases_are_named_and_counted_per_design():
    """Phases of one length share a note; batch_notes marks the designs (one t_phase
    each) in which they are short, the note's numbers as ranges over those."""
    magnets = [[0, 1], [1, 0], [1, 1]]
    gait = caterjax.Gait.from_tables(
        [1.0, 0.1, 0.05], magnets, [[1], [0], [0]], [[0], [1], [0]]
    )
    model = CrawlModel(gait=gait)
    notes = model.run_notes(CrawlParams(t_phase=1.0), 6.0)
    assert [n[: n.index(" s,")] for n in notes] == [
        "phase 2 of the gait lasts 0.1",
        "phase 3 of the gait lasts 0.05",
    ]
    even = caterjax.Gait.from_tables(
        [1.0, 0.1, 0.1], magnets, [[1], [0], [0]], [[0], [1], [0]]
    )
    (note,) = CrawlModel(gait=even).run_notes(CrawlParams(t_phase=1.0), 6.0)
    assert note.startswith("each of the gait's phases 2 and 3 lasts 0.1 s")
    assert note.endswith("lengthen them (t_phase) or give a smaller w")
    batch = model.batch_notes(CrawlParams(t_phase=np.array([1.0, 4.0, 0.5, 2.0])), 6.0)
    assert [mask.tolist() for _, mask in batch] == [
        [True, False, True, False],  # 0.1, 0.4, 0.05, 0.2 s
        [True, False, True, True],  # 0.05, 0.2, 0.025, 0.1 s
    ]
    assert "lasts 0.025 to 0.1 s" in batch[1][0]
