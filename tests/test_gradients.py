"""Derivatives in EVERY parameter, both models, both activations (float64).

For each case a scalar metric of a short run is differentiated with jax.grad (reverse)
and jax.jacfwd (forward) with respect to the whole parameter pytree, and compared with
central finite differences.

Finite differences: step h = 1e-5 * max(|p|, scale_p), scale_p a natural scale for the
few parameters whose value is 0 or tiny next to their effect (b, delta_C, M_mag);
Richardson-extrapolated central differences D = (4 D(h) - D(2h)) / 3, error O(h^4).
(Plain central differences at h = 1e-6 |p| leave up to 7e-7 relative truncation error
in t_phase: the stick-slip dynamics are strongly curved in the switching times.)
Their rounding error is at most noise * |f| / h, where the metric's relative rounding
noise after ~1000 steps was measured at 30-100 eps; FLOOR_ULPS = 1e3 covers it.
The comparison is |AD - FD| <= RTOL * (|FD| + 1e3 eps |f| / h) with RTOL = 1e-5;
measured worst: 2.7e-6 (b, thermal crawl), 8.7e-7 (v_s, instant crawl), 1e-8 (lift).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import caterjax
from caterjax import (
    CrawlModel,
    CrawlParams,
    LiftModel,
    LiftParams,
    PlanarModel,
    PlanarParams,
)
from caterjax.solvers import SCHEMES

REL_STEP = 1e-5
SCALE = {"b": 0.1, "delta_C": 0.01, "M_mag": 0.1}  # N s/m, m, N m
FLOOR_ULPS = 1e3
RTOL = 1e-5
EPS = float(np.finfo(np.float64).eps)

CRAWL_MECHANICS = {
    "m", "mu_off", "mu_on", "k_E_cold", "k_C_cold", "k_E_hot", "k_C_hot",
    "delta_E", "delta_C", "b", "t_phase", "w", "v_s",
}  # fmt: skip
# the stroke stops: used by the crawl, but at the defaults never engaged (their effect is
# ~1e-68 m), so their derivatives are resolved only in the "crawl-stops" case
STOPS = {"e_max", "e_min", "k_s", "s_s", "c_s"}
LIFT_MECHANICS = {
    "m", "R", "b_r", "I", "M_max", "k_f", "phi_s", "c_f", "M_mag", "t_heat", "w",
}  # fmt: skip


def crawl_metric(traj):
    """A weighted sum of the final state: positions (m), velocities, temperatures."""
    return (
        jnp.sum(traj.q[-1] * jnp.array([1.0, 2.0]))
        + 0.1 * jnp.sum(traj.v[-1] * jnp.array([1.0, -1.0]))
        + 1e-4 * jnp.sum(traj.T[-1])
    )


def lift_metric(traj):
    """Time to 90 deg, s."""
    return caterjax.time_to_angle(traj)[0]


@dataclasses.dataclass(frozen=True)
class Case:
    model: object
    params: object
    metric: object
    t_end: float
    dt: float | None
    unused: frozenset  # parameters the metric cannot depend on in this mode
    negligible: frozenset = frozenset()  # used, but below rounding at these values
    scheme: object = None  # the integrator (None: the default, ARS(2,2,2))


CASES = {
    # Default crawl, 1.5 s (phase A and half of phase B) at the default step 1e-3 s.
    "crawl-instant": Case(
        model=CrawlModel(),
        params=CrawlParams(),
        metric=crawl_metric,
        t_end=1.5,
        dt=None,
        unused=frozenset(CrawlParams.names()) - CRAWL_MECHANICS - STOPS,
        negligible=frozenset(STOPS),
    ),
    # Stops at +3 cm and -5 mm, with a contractor stroke of -2 cm: the expander drives
    # the link into e_max in phase A, the contractor into e_min in phase B (to -5.7 mm):
    # every stop parameter matters.
    "crawl-stops": Case(
        model=CrawlModel(),
        params=CrawlParams(e_max=0.03, e_min=-0.005, delta_C=-0.02),
        metric=crawl_metric,
        t_end=2.0,
        dt=None,
        unused=frozenset(CrawlParams.names()) - CRAWL_MECHANICS - STOPS,
    ),
    # Thermal crawl: R_s = 0.1 Ohm and V = 8 V heat both springs through their
    # transitions within 1.6 s (a_E up to 0.69 by 1 s, a_C to 1 by 1.6 s); Table 1 strokes.
    # The k_* fields are replaced by the coil geometry in this mode.
    "crawl-thermal": Case(
        model=CrawlModel(activation="thermal"),
        params=CrawlParams(V=8.0, R_s=0.1, delta_E=0.01, delta_C=-0.01),
        metric=crawl_metric,
        t_end=1.6,
        dt=None,
        unused=frozenset({"k_E_cold", "k_C_cold", "k_E_hot", "k_C_hot"}),
        negligible=frozenset(STOPS),
    ),
    # Instant lift: t_90 = 0.960 s; the heater stops at 0.9 s and a return magnet of
    # 0.3 N m acts from then on, so t_heat and M_mag influence the crossing.
    "lift-instant": Case(
        model=LiftModel(),
        params=LiftParams(t_heat=0.9, M_mag=0.3),
        metric=lift_metric,
        t_end=1.2,
        dt=None,
        unused=frozenset(LiftParams.names()) - LIFT_MECHANICS,
    ),
    # Thermal lift at 18 V: t_90 = 1.725 s; heater off at 1.6 s, magnet 0.3 N m.
    # The lift moment is M_max a_L: the shear moduli G_M, G_A play no part.
    "lift-thermal": Case(
        model=LiftModel("thermal"),
        params=LiftParams(V=18.0, t_heat=1.6, M_mag=0.3),
        metric=lift_metric,
        t_end=2.0,
        dt=None,
        unused=frozenset({"G_M", "G_A"}),
    ),
}


# The instant crawl and lift with the exact-flow scheme (solvers/exact_flow.py), the
# crawl at its step of 2e-3 s: the friction flow's derivatives come from its final
# Newton step (implicit function).
CASES["crawl-exact-flow"] = dataclasses.replace(
    CASES["crawl-instant"], dt=2e-3, scheme=SCHEMES["exact_flow"]
)
CASES["lift-exact-flow"] = dataclasses.replace(
    CASES["lift-instant"], scheme=SCHEMES["exact_flow"]
)


@pytest.fixture(scope="module", params=list(CASES))
def derivatives(request):
    case = CASES[request.param]
    params = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), case.params)

    def f(p):
        traj = caterjax.simulate(case.model, p, case.t_end, case.dt, scheme=case.scheme)
        return case.metric(traj)

    names = params.names()
    steps = {
        n: REL_STEP * max(abs(float(getattr(params, n))), SCALE.get(n, 0.0)) for n in names
    }
    shifted = [
        params.replace(**{n: getattr(params, n) + k * steps[n]})
        for n in names
        for k in (1, -1, 2, -2)
    ]
    batch = jax.tree.map(lambda *leaves: jnp.stack(leaves), *shifted)

    # one program for all four: it compiles in about two thirds of the time the four
    # take apart (8.1 s against 11.9 s on the instant crawl, 2026-12-18)
    def everything(p, batch):
        return f(p), jax.grad(f)(p), jax.jacfwd(f)(p), jax.vmap(f)(batch)

    value, reverse, forward, values = jax.jit(everything)(params, batch)
    value, values = float(value), np.asarray(values).reshape(len(names), 4)
    rows = {}
    for i, n in enumerate(names):
        h = steps[n]
        d1 = (values[i, 0] - values[i, 1]) / (2 * h)
        d2 = (values[i, 2] - values[i, 3]) / (4 * h)
        rows[n] = dict(
            reverse=float(getattr(reverse, n)),
            forward=float(getattr(forward, n)),
            fd=(4 * d1 - d2) / 3,
            floor=FLOOR_ULPS * EPS * np.max(np.abs(values[i])) / h,
            values=values[i],
        )
    return request.param, case, value, rows


def test_value_and_all_derivatives_are_finite(derivatives):
    _, _, value, rows = derivatives
    assert np.isfinite(value)
    for n, r in rows.items():
        assert np.isfinite(r["reverse"]) and np.isfinite(r["forward"]), n
        assert np.all(np.isfinite(r["values"])), n


def test_forward_and_reverse_mode_agree(derivatives):
    _, _, _, rows = derivatives
    for n, r in rows.items():
        # The same derivative by two association orders: rounding (measured <= 6e-13).
        assert abs(r["forward"] - r["reverse"]) <= 1e-9 * abs(r["reverse"]), n


def test_gradients_match_finite_differences(derivatives):
    name, case, _, rows = derivatives
    worst, worst_name = 0.0, None
    for n, r in rows.items():
        if n in case.unused:
            continue
        error = abs(r["reverse"] - r["fd"]) / (abs(r["fd"]) + r["floor"])
        assert error <= RTOL, (name, n, r["reverse"], r["fd"], error)
        if error >= worst:
            worst, worst_name = error, n
    print(f"{name}: worst relative difference AD vs FD {worst:.2e} ({worst_name})")


def test_every_used_parameter_has_a_resolved_derivative(derivatives):
    # The metrics are chosen so no derivative is trivially zero: each one stands clear
    # of the finite differences' rounding floor, so the comparison above means something.
    name, case, _, rows = derivatives
    for n, r in rows.items():
        if n not in case.unused | case.negligible:
            assert abs(r["fd"]) > 100 * r["floor"], (name, n, r["fd"], r["floor"])


def test_unused_parameters_have_exactly_zero_derivative(derivatives):
    name, case, _, rows = derivatives
    assert case.unused, name
    for n in case.unused:
        r = rows[n]
        assert r["reverse"] == 0.0 and r["forward"] == 0.0, (name, n)
        # The metric does not change at all when they do.
        assert np.all(r["values"] == r["values"][0]), (name, n)
    for n in case.negligible:  # far below the metric's rounding, in both modes
        r = rows[n]
        assert abs(r["reverse"]) <= 1e-12 and abs(r["forward"]) <= 1e-12, (name, n)


@pytest.mark.parametrize("scheme", ["ars222", "exact_flow"])
def test_second_derivatives_of_a_crawl_match_differences_of_its_gradient(scheme):
    """jax.hessian through the crawl's friction solves: ARS(2,2,2)'s backward-Euler
    solve and exact_flow's root of the flow both define their derivative as the
    implicit function's at the root, so it can be differentiated again (until
    2026-12-24 they held the iterate constant, and the Hessian was 33 % low, with a
    sign error in mu_off, for ARS(2,2,2), and up to 3e5 times off for exact_flow).
    Against central differences of jax.grad at a relative step of 1e-6 (measured
    agreement 6.5e-8 to 9.2e-7 for ARS(2,2,2), 2.3e-7 to 1.5e-6 for exact_flow)."""

    def travel(x):
        p = CrawlParams(k_E_hot=x[0], mu_off=x[1])
        traj = caterjax.simulate(CrawlModel(2), p, 2.0, scheme=scheme)
        return caterjax.displacement(traj)[1]

    x0 = jnp.array([10.0, 0.1])
    grad = jax.jit(jax.grad(travel))
    hessian = np.asarray(jax.hessian(travel)(x0))
    steps = 1e-6 * np.abs(np.asarray(x0))
    columns = [
        (grad(x0.at[j].add(s)) - grad(x0.at[j].add(-s))) / (2 * s)
        for j, s in enumerate(steps)
    ]
    np.testing.assert_allclose(hessian, np.array(columns).T, rtol=1e-5, atol=0)


def test_second_derivatives_of_a_planar_run_match_differences_of_its_gradient():
    """jax.hessian through the planar body's 3x3 implicit solve per segment (friction
    and floor damping, ARS(2,2,2)): its derivative is the implicit function's at the
    root, so it can be differentiated again (until 2026-12-24 the iterate and the
    Jacobian were held constant in a final Newton step, and this Hessian was 35-68 %
    off). Against central differences of jax.grad at a relative step of 1e-6 (measured
    agreement 8.6e-8 to 2.3e-6 as the suite compiles it, 6.0e-9 to 9.6e-7 with XLA's
    default options; the largest, d2/dmu2, is the differences' own error: at relative
    steps 3e-5, 1e-5, 3e-6, 1e-6, 1e-7 they differ from it by 2.1e-6, 6.3e-7, 3.7e-7,
    8.4e-7, 3.0e-5, truncation and then rounding)."""

    def travel(x):
        p = PlanarParams(mu=x[0], k_E_hot=x[1])
        traj = caterjax.simulate(PlanarModel(2), p, 2.0, save_every=100)
        return caterjax.displacement(traj)[1]

    x0 = jnp.array([0.1, 10.0])
    grad = jax.jit(jax.grad(travel))
    hessian = np.asarray(jax.hessian(travel)(x0))
    steps = 1e-6 * np.abs(np.asarray(x0))
    columns = [
        (grad(x0.at[j].add(s)) - grad(x0.at[j].add(-s))) / (2 * s)
        for j, s in enumerate(steps)
    ]
    np.testing.assert_allclose(hessian, np.array(columns).T, rtol=1e-5, atol=0)
