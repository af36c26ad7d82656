"""Thermal SMA activation (docs/model.md): coil formulas and heat balance."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import expit

import caterjax
from caterjax import CrawlParams, LiftModel, LiftParams
from caterjax.models import thermal

# Hand-computed from the Table 1 geometry and the section 4 constants. With
# D = D_o - d, L_w = pi D n_c, A = pi d^2/4 the formulas simplify to
#   R_w = 4 rho_e D n_c / d^2,   tau = C / G = rho c_p d / (4 h_c),
#   k = G_shear d^4 / (8 D^3 n_c).
# NiTi (expander E_): d = 2 mm, D = 9.5 mm, n_c = 5
#   k_hot  = 20e9 * 16e-12 / (8 * 857.375e-9 * 5) = 0.32 / 3.42950e-5   = 9330.81 N/m
#   k_cold = 7.5e9 * 16e-12 / 3.42950e-5                                = 3499.05 N/m
#   R_w    = 4 * 0.8e-6 * 9.5e-3 * 5 / 4e-6                             = 0.038 Ohm
#   P_el   = 81 * 0.038 / 1.538^2 = 3.078 / 2.365444                    = 1.30124 W
#   m_w    = 6450 * (pi * 1e-6) * (pi * 9.5e-3 * 5) = 6450 * 3.14159e-6 * 0.149226
#                                                                       = 3.02380e-3 kg
#   C      = 460 * m_w                                                  = 1.39095 J/K
#   G      = 20 * pi * 2e-3 * 0.149226                                  = 0.0187522 W/K
#   tau    = 6450 * 460 * 2e-3 / 80                                     = 74.175 s
# NiTiCu (contractor C_ and lift L_): d = 0.75 mm, D = 5.75 mm, n_c = 21
#   k_hot  = 20e9 * 0.316406e-12 / (8 * 190.109e-9 * 21) = 6.32813e-3 / 3.19384e-5
#                                                                       = 198.135 N/m
#   k_cold = 7.5e9 * 0.316406e-12 / 3.19384e-5                          = 74.3008 N/m
#   R_w    = 4 * 0.8e-6 * 5.75e-3 * 21 / 0.5625e-6                      = 0.686933 Ohm
#   P_el   = 81 * 0.686933 / 2.186933^2 = 55.6416 / 4.78268             = 11.6340 W
#   m_w    = 6450 * (pi * 0.140625e-6) * (pi * 5.75e-3 * 21)
#          = 6450 * 4.41786e-7 * 0.379347                               = 1.08096e-3 kg
#   C      = 460 * m_w                                                  = 0.497241 J/K
#   G      = 20 * pi * 0.75e-3 * 0.379347                               = 0.0178763 W/K
#   tau    = 6450 * 460 * 0.75e-3 / 80                                  = 27.815625 s
NITI = dict(k_hot=9330.81, k_cold=3499.05, R_w=0.038, P_el=1.30124, m_w=3.02380e-3,
            C=1.39095, G=0.0187522, tau=74.175)  # fmt: skip
NITICU = dict(k_hot=198.135, k_cold=74.3008, R_w=0.686933, P_el=11.6340, m_w=1.08096e-3,
              C=0.497241, G=0.0178763, tau=27.815625)  # fmt: skip
ELEMENTS = [
    (CrawlParams(), "E_", NITI),
    (CrawlParams(), "C_", NITICU),
    (LiftParams(), "L_", NITICU),
]
IDS = ["expander", "contractor", "lift"]


@pytest.mark.parametrize(("params", "prefix", "hand"), ELEMENTS, ids=IDS)
def test_coil_formulas_match_hand_computed_table1_values(params, prefix, hand):
    c = thermal.coil(params, prefix)
    # The hand values carry 6 significant digits: relative tolerance 1e-5.
    for name in ("k_hot", "k_cold", "P_el", "m_w", "C", "G"):
        assert math.isclose(float(getattr(c, name)), hand[name], rel_tol=1e-5), name
    assert math.isclose(float(c.C / c.G), hand["tau"], rel_tol=1e-12)  # exact identity
    # P_el = V^2 R_w / (R_w + R_s)^2 with the hand R_w.
    r = hand["R_w"]
    assert math.isclose(float(c.P_el), 81 * r / (r + 1.5) ** 2, rel_tol=1e-5)


@pytest.mark.parametrize(("params", "prefix", "hand"), ELEMENTS, ids=IDS)
def test_stiffness_and_activation_limits(params, prefix, hand):
    c = thermal.coil(params, prefix)
    assert float(thermal.stiffness(params, prefix, 0.0)) == pytest.approx(
        c.k_cold, rel=1e-15
    )
    assert float(thermal.stiffness(params, prefix, 1.0)) == pytest.approx(
        c.k_hot, rel=1e-15
    )
    T_tr = getattr(params, prefix + "T_tr")
    assert float(thermal.activation(params, prefix, T_tr)) == 0.5
    # 20 w_T below / above the transition: a within exp(-20) of 0 / 1.
    assert float(thermal.activation(params, prefix, T_tr - 20 * params.w_T)) < 3e-9
    assert float(thermal.activation(params, prefix, T_tr + 20 * params.w_T)) > 1 - 3e-9


@pytest.mark.parametrize(("params", "prefix", "hand"), ELEMENTS, ids=IDS)
def test_rate_vanishes_at_the_steady_state_temperature(params, prefix, hand):
    c = thermal.coil(params, prefix)
    T_ss = params.T_amb + c.P_el / c.G  # the steady state of C T' = P_el - G (T - T_amb)
    rate = float(thermal.temperature_rate(params, prefix, jnp.asarray(T_ss), 1.0))
    # Cancellation of P_el and G (T_ss - T_amb): a few ulps of P_el / C.
    assert abs(rate) <= 1e-13 * c.P_el / c.C
    assert float(thermal.temperature_rate(params, prefix, jnp.asarray(T_ss - 1), 1.0)) > 0
    assert float(thermal.temperature_rate(params, prefix, jnp.asarray(T_ss + 1), 1.0)) < 0
    # Cold and unheated: at rest.
    assert float(thermal.temperature_rate(params, prefix, params.T_amb, 0.0)) == 0.0


def test_latent_heat_slows_heating_only_near_the_transition():
    params = LiftParams()
    c = thermal.coil(params, "L_")
    for T, expected_capacity in [
        (params.L_T_tr, c.C + c.m_w * params.L_lat * 0.25 / params.w_T),  # a (1-a) = 1/4
        (params.T_amb, c.C),  # 18 w_T below: latent term ~ e^-18, below 1e-5 of C
    ]:
        rate = float(thermal.temperature_rate(params, "L_", jnp.asarray(T), 1.0))
        power = c.P_el - c.G * (T - params.T_amb)
        assert math.isclose(rate, power / expected_capacity, rel_tol=1e-5)


def test_constant_heater_settles_at_ambient_plus_power_over_conductance():
    # h_c = 200 W/(m^2 K) makes tau = 2.78 s and T_ss = T_amb + 65 K, which crosses
    # T_tr = 65 C (so the latent-heat capacity is visited); the heater stays on
    # (t_heat beyond t_end). After 100 s = 36 tau the transient is 65 K e^-36 < 1e-13 K,
    # and a Runge-Kutta step keeps the fixed point T_ss exactly.
    params = LiftParams(h_c=200.0, t_heat=1e3)
    c = thermal.coil(params, "L_")
    traj = caterjax.simulate(LiftModel("thermal"), params, 100.0, save_every=100)
    T_ss = params.T_amb + c.P_el / c.G
    assert T_ss > params.L_T_tr + 5
    assert abs(float(traj.T[-1, 0]) - T_ss) <= 1e-9


def exact_heating(params, t):
    """T(t) of C T' = P_el h(t) - G (T - T_amb), T(0) = T_amb, with the smooth heater."""
    c = thermal.coil(params, "L_")
    tau, w = c.C / c.G, params.w

    def heater(s):
        return expit(s / w) - expit((s - params.t_heat) / w)

    out = []
    for ti in t:
        if ti == 0:
            out.append(params.T_amb)
            continue
        integral, _ = quad(
            lambda s, ti=ti: math.exp(-(ti - s) / tau) * heater(s),
            0.0,
            ti,
            points=[min(0.2, ti / 2)],
            epsabs=1e-13,
            epsrel=1e-13,
            limit=200,
        )
        out.append(params.T_amb + c.P_el / c.C * integral)
    return np.array(out)


@pytest.mark.parametrize(
    "changes",
    [dict(L_lat=0.0), dict(L_T_tr=1e3)],
    ids=["no-latent-heat", "far-below-transition"],
)
def test_heating_follows_the_exponential_approach(changes):
    # Without latent heat (L_lat = 0, or T_tr so far above that a (1 - a) ~ e^-130) the
    # temperature is linear: T = T_amb + P_el/C * int_0^t e^-(t-s)/tau h(s) ds, which
    # with the heater fully on is T_amb + P_el/G (1 - e^-t/tau).
    params = LiftParams().replace(**changes)
    traj = caterjax.simulate(LiftModel("thermal"), params, 3.0, 1e-3)
    t, T = np.asarray(traj.t), np.asarray(traj.T[:, 0])
    pick = np.linspace(0, len(t) - 1, 31).astype(int)
    # Measured max error: 2.7e-5 K at dt = 1e-3 (6.8e-4 K at 5e-3, second order) on a
    # 66 K rise; 1e-4 K is about 1.5e-6 of the rise.
    np.testing.assert_allclose(T[pick], exact_heating(params, t[pick]), rtol=0, atol=1e-4)
    c = thermal.coil(params, "L_")
    closed_form = params.T_amb + c.P_el / c.G * (1 - math.exp(-3.0 / c.C * c.G))
    # At t = 3 s the smooth switch-on at t = 0 has cost w ln 2 s of full heating:
    # P_el/C * 0.02 ln 2 = 0.33 K, within 0.5 K of the hard-switch closed form.
    assert abs(T[-1] - closed_form) < 0.5


def test_cooling_without_power_is_a_pure_exponential():
    params = LiftParams(V=0.0, L_lat=0.0)
    c = thermal.coil(params, "L_")
    T0 = 100.0
    init = caterjax.State(jnp.zeros(1), jnp.zeros(1), jnp.array([T0]))
    traj = caterjax.simulate(LiftModel("thermal"), params, 5.0, initial=init)
    t, T = np.asarray(traj.t), np.asarray(traj.T[:, 0])
    exact = params.T_amb + (T0 - params.T_amb) * np.exp(-t * c.G / c.C)
    # Second-order step error ~ (T0 - T_amb) (dt/tau)^2 (t/tau) / 6 ~ 8e-8 K (measured
    # 6.5e-8 K at the default step): tolerance 2e-7 K.
    np.testing.assert_allclose(T, exact, rtol=0, atol=2e-7)


def test_peak_activation_and_transition_take_only_heated_elements():
    """Three elements over three samples: the first heated and hot, the second heated
    and cold, the third never heated (a programme's idle lift tendon) and cold."""
    heat = jnp.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    act = jnp.array([[0.0, 0.0, 0.0], [0.4, 0.1, 0.0], [0.9, 0.2, 0.0]])
    assert float(thermal.peak_activation(heat, act)) == pytest.approx(0.2)
    assert not bool(thermal.transition_reached(heat, act))
    hot = act.at[:, 1].multiply(4.0)  # the second reaches 0.8
    assert float(thermal.peak_activation(heat, hot)) == pytest.approx(0.8)
    assert bool(thermal.transition_reached(heat, hot))
    idle = jnp.zeros_like(heat)  # nothing heated: the most activated, and no flag
    assert float(thermal.peak_activation(idle, act)) == pytest.approx(0.9)
    assert bool(thermal.transition_reached(idle, act))


@pytest.mark.parametrize(
    "model, params, t_end, flag, reached",
    [
        # the paper preset's 2 mm expander warms to 23 degC of its 90 (docs/model.md 5)
        (
            caterjax.CrawlModel(activation="thermal"),
            CrawlParams(),
            6.0,
            "transition_E",
            False,
        ),
        (
            caterjax.CrawlModel(activation="thermal"),
            CrawlParams(),
            6.0,
            "transition_C",
            True,
        ),
        (LiftModel("thermal"), LiftParams(V=4.0), 6.0, "transition_L", False),
        (LiftModel("thermal"), LiftParams(), 6.0, "transition_L", True),
    ],
    ids=["crawl-expander", "crawl-contractor", "lift-4V", "lift-9V"],
)
def test_a_heated_element_that_never_reaches_its_transition_is_flagged(
    model, params, t_end, flag, reached
):
    traj = caterjax.simulate(model, params, t_end, model.default_dt)
    values, flags = model.metrics(params, traj)
    prefix = flag[-1]
    peak = float(values[f"peak_activation_{prefix}"])
    assert bool(flags[flag]) is reached and (peak >= 0.5) is reached
    assert bool(flags["ok"])  # a note, not a fault
    assert (
        f"{prefix}_T_tr (its largest activation {peak:.3f})"
        in model.flag_notes(values)[flag]
    )


THERMAL_CRAWL = caterjax.CrawlModel(activation="thermal")


@pytest.mark.parametrize(
    "model, params, levels",
    [
        (
            THERMAL_CRAWL,
            CrawlParams(),
            ((90.0, "E_T_tr = 90 °C"), (65.0, "C_T_tr = 65 °C")),
        ),
        (LiftModel("thermal"), LiftParams(L_T_tr=70.0), ((70.0, "L_T_tr = 70 °C"),)),
        # found 2026-12-25: two elements at one temperature (the planar body's
        # contractor and lift spring, 65 degC) were two legend entries, the same black
        # dashes, for one line
        (THERMAL_CRAWL, CrawlParams(C_T_tr=90.0), ((90.0, "E_T_tr = C_T_tr = 90 °C"),)),
    ],
    ids=["crawl", "lift", "crawl-equal"],
)
def test_the_temperature_panel_marks_each_transition_temperature(model, params, levels):
    """Found 2026-12-25: the figure of a thermal crawl whose expander stayed at 23 degC
    did not show that its transition lies at 90 degC."""
    traj = caterjax.simulate(model, params, 0.2, model.default_dt)
    (panel,) = [p for p in model.panels(params, traj) if p.ylabel == "temperature (°C)"]
    assert panel.hlines == levels
