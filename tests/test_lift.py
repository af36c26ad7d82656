"""The lift (rolling) model (docs/model.md) against Radau and energy balance."""

from __future__ import annotations

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference
from scipy.integrate import cumulative_trapezoid
from scipy.optimize import brentq

import caterjax
import caterjax as cj
from caterjax import LiftModel, LiftParams, State, lift_params

G = 9.81
HALF_PI = math.pi / 2


def radau_time_to(sol, theta=HALF_PI):
    """First upward crossing of theta by the dense Radau solution (brentq, 1e-14 s)."""
    k = int(np.argmax(sol.y[0] >= theta))
    assert k > 0, "the reference never reaches the angle"
    return brentq(lambda t: sol.sol(t)[0] - theta, sol.t[k - 1], sol.t[k], xtol=1e-14)


@pytest.fixture(scope="module")
def ref_instant_t90(as_floats):
    """Default instant lift by Radau (rtol 1e-10) to 1.2 s: time to 90 deg (0.9509 s)."""
    sol = reference.solve(reference.lift_rhs(as_floats(LiftParams())), [0.0, 0.0], 1.2)
    return radau_time_to(sol)


@pytest.fixture(scope="module")
def ref_thermal_t90(as_floats):
    """Thermal lift by Radau, R_s -> time to 90 deg (4.2427 s at R_s = 1.5 Ohm)."""
    out = {}
    for R_s in (1.5, 1.62):
        p = as_floats(LiftParams(R_s=R_s))
        sol = reference.solve(reference.lift_thermal_rhs(p), [0.0, 0.0, p["T_amb"]], 4.8)
        out[R_s] = radau_time_to(sol)
    return out


def t90(traj):
    time, found = caterjax.time_to_angle(traj)
    assert bool(found)
    return float(time)


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_instant_time_to_90_matches_radau(ref_instant_t90, dtype):
    traj = caterjax.simulate(LiftModel(), LiftParams(), 1.2, dtype=dtype)
    assert traj.q.dtype == dtype
    # Measured 5.8e-5 s at the default dt = 5e-3 s in both dtypes; target 1e-3 s.
    assert abs(t90(traj) - ref_instant_t90) <= 1e-3
    assert abs(t90(traj) - ref_instant_t90) <= 2e-4  # tighter: 3x the measured error


def test_instant_time_to_90_converges_at_second_order(ref_instant_t90, observed_order):
    errors = [
        abs(t90(caterjax.simulate(LiftModel(), LiftParams(), 1.2, dt)) - ref_instant_t90)
        for dt in (5e-3, 2.5e-3, 1.25e-3)
    ]
    # Measured orders 2.05 and 2.04 (errors 5.8e-5, 1.4e-5, 3.4e-6 s).
    for order in observed_order(errors):
        assert 1.8 <= order <= 2.3, errors


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@pytest.mark.parametrize("R_s", [1.5, 1.62])
def test_thermal_time_to_90_matches_radau(ref_thermal_t90, R_s, dtype):
    traj = caterjax.simulate(LiftModel("thermal"), LiftParams(R_s=R_s), 4.8, dtype=dtype)
    # Measured <= 1.6e-5 s at the default step in both dtypes; target 1e-3 s.
    assert abs(t90(traj) - ref_thermal_t90[R_s]) <= 1e-4


@pytest.mark.parametrize(("R_s", "spec"), [(1.5, 4.24), (1.62, 4.64)])
def test_thermal_time_to_90_is_the_spec_value(ref_thermal_t90, R_s, spec):
    # docs/model.md: "about 4.24 s"; R_s = 1.62 Ohm gives the prototype's 4.64 s.
    # Both quoted to 3 digits, so within half a unit of the last digit (5e-3 s).
    traj = caterjax.simulate(LiftModel("thermal"), LiftParams(R_s=R_s), 4.8)
    assert abs(t90(traj) - spec) <= 5e-3  # caterjax: 4.2427 and 4.6360 s
    assert abs(ref_thermal_t90[R_s] - spec) <= 5e-3  # and the independent reference


def test_prototype_preset_lifts_like_the_thermal_model():
    params, activation = caterjax.preset("lift", "prototype")
    traj = caterjax.simulate(LiftModel(activation), params, 4.8)
    assert abs(t90(traj) - 4.24) <= 5e-3


def energy_residual(b_r, dt, t_end=0.6, phi0=0.3):
    """max |E(t) - E(0) - W_in(t) + D(t)| in J along a lift started off the floor.

    E = I w^2 / 2 + m g R sin(phi); W_in = int M_max a_L w dt the actuator's work;
    D = int b_r w^2 dt the rolling dissipation; both by the trapezoid rule on the samples.
    """
    params = LiftParams(b_r=b_r)
    initial = State(jnp.array([phi0]), jnp.zeros(1), jnp.zeros(0))
    traj = caterjax.simulate(LiftModel(), params, t_end, dt, initial=initial)
    t = np.asarray(traj.t)
    phi, omega = np.asarray(traj.q[:, 0]), np.asarray(traj.v[:, 0])
    a_L = np.asarray(traj.signals["a_L"][:, 0])
    # Off the floor the floor moment is < k_f phi_s e^(-phi/phi_s) = e^-298 (and past pi
    # it would act again): the run must stay inside (0.29, pi - 0.29).
    assert phi.min() > 0.29 and phi.max() < math.pi - 0.29
    energy = 0.5 * params.I * omega**2 + params.m * G * params.R * np.sin(phi)
    work = cumulative_trapezoid(params.M_max * a_L * omega, t, initial=0.0)
    dissipated = cumulative_trapezoid(b_r * omega**2, t, initial=0.0)
    return float(np.max(np.abs(energy - energy[0] - work + dissipated))), float(work[-1])


@pytest.mark.parametrize("b_r", [0.0, 0.033])
def test_energy_balance_off_the_floor(b_r):
    residual, work = energy_residual(b_r, 2.5e-4)
    # The actuator puts in ~1.2 J over 0.6 s (phi from 0.3 to 0.94 rad). The residual is
    # the O(dt^2) error of the scheme and of the trapezoid rule: measured 3.3e-7 J at
    # dt = 2.5e-4 s (b_r = 0), i.e. 3e-7 of the work; tolerance 1e-6 J.
    assert work > 1.0
    assert residual <= 1e-6
    # ... and it is discretisation error: halving dt quarters it (measured ratio 4.0).
    coarse, _ = energy_residual(b_r, 5e-4)
    assert 3.0 <= coarse / residual <= 5.0


def test_time_to_angle_is_inf_and_flagged_when_never_reached():
    for M_max in (0.0, 1.0):  # 1.0 N m < m g R = 1.51 N m: the segment never lifts
        traj = caterjax.simulate(LiftModel(), LiftParams(M_max=M_max), 1.2)
        time, found = caterjax.time_to_angle(traj)
        assert float(time) == math.inf and not bool(found)
        assert float(caterjax.peak_angle(traj)) < 0.01

    # The derivative of the "never" branch is finite (zero), not NaN.
    def f(M):
        traj = caterjax.simulate(LiftModel(), LiftParams(M_max=M), 1.2)
        return caterjax.time_to_angle(traj)[0]

    assert float(jax.grad(f)(0.0)) == 0.0


def test_time_to_angle_and_its_gradient_are_finite_when_reached():
    def f(M):
        traj = caterjax.simulate(LiftModel(), LiftParams(M_max=M), 1.2)
        return caterjax.time_to_angle(traj)[0]

    value, grad = jax.value_and_grad(f)(1.9)
    assert math.isfinite(float(value)) and 0.9 < float(value) < 1.0
    assert math.isfinite(float(grad)) and float(grad) < 0  # more moment, faster lift
    assert float(jax.jacfwd(f)(1.9)) == pytest.approx(float(grad), rel=1e-10)


def test_time_to_other_angles_is_ordered_and_interpolated():
    traj = caterjax.simulate(LiftModel(), LiftParams(), 1.2)
    thetas = [0.1, 0.5, 1.0, HALF_PI]
    times = [float(caterjax.time_to_angle(traj, th)[0]) for th in thetas]
    assert all(a < b for a, b in itertools.pairwise(times))
    # Between samples: the crossing time is not merely a sample time.
    t = np.asarray(traj.t)
    assert all(np.min(np.abs(t - ti)) > 1e-9 for ti in times)


def test_the_whole_roll_stays_between_the_two_floors():
    # Past 90 deg gravity turns the segment over and it lands on its other side: phi
    # stays in [0, pi] up to the smooth floor's give. At impact the kinetic energy
    # (< M_max pi + ... ~ 6 J) compresses the floor by at most sqrt(2 E / k_f) ~ 0.11 rad
    # (measured overshoot 0.052 rad, with the floor's damping).
    params = LiftParams()
    traj = caterjax.simulate(LiftModel(), params, 4.0)
    phi = np.asarray(traj.q[:, 0])
    assert bool(traj.ok)
    assert phi.min() >= -1e-3 and phi.max() < math.pi + 0.11
    # At rest on the far floor with the heater still on: the floor moment balances
    # M_max - m g R cos(phi) (both push further over).
    k_f, phi_s = params.k_f, params.phi_s

    def net_moment(x):
        floor = k_f * phi_s * np.logaddexp(0.0, (x - math.pi) / phi_s)
        return params.M_max - params.m * G * params.R * math.cos(x) - floor

    rest = brentq(net_moment, math.pi - 0.01, math.pi + 0.05, xtol=1e-14)
    # Floor and rolling damping (c_f / I = 169 1/s) settle it long before t = 4 s; the
    # remaining error is the scheme's at rest (zero) plus rounding: tolerance 1e-9 rad.
    assert abs(phi[-1] - rest) <= 1e-9
    assert abs(float(traj.v[-1, 0])) <= 1e-9


def test_a_featherweight_segment_is_not_ok_and_reports_no_metrics(tmp_path):
    # m = 1e-4 kg (I = m R^2): the floor is far too stiff for the step and the angle
    # runs away (22.9 rad "peak angle" before the envelope existed)
    traj = cj.simulate(LiftModel(), lift_params(m=1e-4), 6.0)
    assert not bool(traj.ok)
    assert not bool(traj.checks["angle"]) and not bool(traj.checks["step"])
    summary = LiftModel().summary(lift_params(m=1e-4), traj)
    assert summary == {"t_90": None, "peak_angle": None}
    # not "never reached" (said until 2026-12-24): the run says nothing either way
    assert LiftModel().headline(summary) == (
        "lift, instant: time to 90 deg: not reported (the run is not ok)"
    )
    never = {"t_90": None, "peak_angle": 0.5}  # ok, below 90 deg: t_90 inf, written null
    assert LiftModel().headline(never) == (
        "lift, instant: time to 90 deg: never reached (peak angle 28.6 deg)"
    )


def test_the_figure_of_a_run_that_is_not_ok_marks_no_t90():
    # M_max = 50 N m flings the segment past pi + 0.25 rad (check `angle`): summary.json
    # says t_90 null; until 2026-12-24 the figure still marked "t_90 = 0.100 s"
    params = lift_params(M_max=50.0)
    traj = cj.simulate(LiftModel(), params, 2.0)
    assert not bool(traj.ok) and LiftModel().summary(params, traj)["t_90"] is None
    angle = LiftModel().panels(params, traj)[0]
    assert angle.points == ()
    assert "run not ok: t_90 not reported" in angle.title
    ok = LiftModel().panels(LiftParams(), cj.simulate(LiftModel(), LiftParams(), 2.0))[0]
    assert len(ok.points) == 1 and "not" not in ok.title


@pytest.mark.parametrize("R", [1e200, 1e-300, np.array([0.02, 1e-300])])
def test_an_inertia_m_R2_that_overflows_or_underflows_is_refused_naming_m_and_R(R):
    """m and R are each allowed, but the derived I = m R^2 is not (inf or 0): one
    InputError names both (not I alone, which the user did not set)."""
    with pytest.raises(cj.InputError, match=r"I = m R\^2 = (inf|0\.0) kg m\^2 \(m = .*R ="):
        lift_params(R=R)
    assert lift_params(R=R, I=1e-3).I == 1e-3  # I given: nothing is derived


def test_the_derived_inertia_is_unchecked_when_traced():
    """Inside jit (design optimisation, vmap over designs) I = m R^2 is traced and left
    to the run's flags: lift_params must not look at its value."""
    inertia = jax.jit(lambda R: lift_params(R=R).I)(jnp.asarray(0.02))
    np.testing.assert_allclose(float(inertia), LiftParams().m * 0.02**2, rtol=1e-15)


def test_an_overheated_spring_is_not_told_to_take_a_smaller_step():
    """sweeps/lift_power.toml from 13 V on: the spring passes 400 degC, a physical
    limit, not the step's; its note said only "(the heating's step too large ...; use
    a smaller dt)" (found 2026-12-25). It now names each cause with its remedy."""
    model = LiftModel("thermal")
    traj = cj.simulate(model, LiftParams(V=13.0), 10.0)
    assert float(jnp.max(traj.T)) > 400 and not bool(traj.checks["temperature"])
    note = model.check_notes()["temperature"]
    assert note.startswith("the lift spring exceeded 400 degC (too much heating for")
    assert note.index("use a smaller dt") > note.index("below ambient")


def test_a_temperature_below_ambient_is_not_ok():
    """Heating cannot cool an element below ambient. h_c = 2.25e5 W/(m^2 K) (allowed:
    > 0) makes the coil's time constant 2.47 ms, just under the explicit heating's
    stability limit at the default 5 ms step (h G / C = 2.02 > 2): the temperature ran
    away downwards to -17212 degC in 3 s, which the 400 degC check did not see, and the
    run was ok (found 2026-12-24). At h_c = 2e5 (h G / C = 1.80, stable) it stays
    between ambient and its steady state and passes."""
    model = LiftModel("thermal")
    bad = cj.simulate(model, LiftParams(h_c=2.25e5), 3.0)
    assert float(jnp.min(bad.T)) < -1000 and bool(bad.checks["finite"])
    assert not bool(bad.checks["temperature"]) and not bool(bad.ok)
    good = cj.simulate(model, LiftParams(h_c=2e5), 3.0)
    assert float(jnp.min(good.T)) >= 20.0 - 1e-9
    assert bool(good.checks["temperature"]) and bool(good.ok)


def test_a_heating_too_short_for_the_smoothing_is_noted():
    """Until 2026-12-25 nothing said that a heating shorter than 2 ln 19 w (0.118 s
    at w = 20 ms) never reaches full: at t_heat = 0.05 s the heater peaks at 55 %
    (tanh(t_heat / 4w), checked against the model's heater signal); per design in a
    batch."""
    model = LiftModel()
    (note,) = model.run_notes(LiftParams(t_heat=0.05), 3.0)
    assert note == (
        "the heating (from 0 to t_heat) lasts 0.05 s, less than 5.9 w = 0.118 s (w ="
        " 0.02 s, the width of the smoothed signals): what it alone switches on or off"
        " reaches 55 % of full at most; lengthen it (t_heat) or give a smaller w"
    )
    t = jnp.linspace(0.0, 0.05, 5_001)
    heater = model.drive(t, LiftParams(t_heat=0.05))[0]
    assert math.isclose(float(jnp.max(heater)), math.tanh(0.05 / 0.08), rel_tol=1e-6)
    assert model.run_notes(LiftParams(), 3.0) == []
    ((_, mask),) = model.batch_notes(LiftParams(t_heat=np.array([0.05, 1.0, 0.1])), 3.0)
    assert mask.tolist() == [True, False, True]
