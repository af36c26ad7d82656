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
measured worst: 2.7e-6 (b, thermal crawl), 6.7e-7 (v_s, instant crawl, 2 s), 1e-8 (lift).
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
    lift_params,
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
    # Default crawl, 2 s (phases A and B) at the default step 1e-3 s: the run of
    # "crawl-stops", so the two share one compiled program (the persistent cache).
    "crawl-instant": Case(
        model=CrawlModel(),
        params=CrawlParams(),
        metric=crawl_metric,
        t_end=2.0,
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
    CASES["crawl-instant"], t_end=1.5, dt=2e-3, scheme=SCHEMES["exact_flow"]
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


def assert_hessian_matches_gradient_differences(f, x0):
    """jax.hessian(f)(x0) against 4-point central differences of jax.grad(f),
    (-g(x + 2h) + 8 g(x + h) - 8 g(x - h) + g(x - 2h)) / 12h, at a relative step h of
    1e-5 per coordinate, to rtol 1e-5. Until 2026-12-25 2-point differences at 1e-6:
    their error in exact_flow's d2/dmu_off2 (rounding, the gradient's own over 2000
    steps and their solves, divided by h; truncation above) was 5.7e-6 to 7.8e-6 at
    relative steps 1e-6, 3e-6, 1e-5 on one tree and 6.7e-7 to 1.1e-5 one commit later,
    so the test passed or failed with the last bits of the run. Measured
    2026-12-25 with this stencil, the suite's options and XLA's defaults: worst 2.6e-8
    and 9.7e-8 (ARS(2,2,2) crawl), 9.7e-7 and 6.1e-7 (exact_flow crawl), 5.5e-7 and
    4.2e-7 (planar)."""
    grad = jax.jit(jax.grad(f))
    # jitted: one program; called as it is, jax.hessian runs the transform op by op
    # around simulate's jitted run and compiles about 55 small programs besides (the
    # planar case 25.8 -> 18.6 s, 2026-12-25; the crawl's unchanged)
    hessian = np.asarray(jax.jit(jax.hessian(f))(x0))
    steps = 1e-5 * np.abs(np.asarray(x0))

    def g(j, k):  # the gradient at x0 moved by k steps along coordinate j
        return np.asarray(grad(x0.at[j].add(k * steps[j])))

    columns = [
        (-g(j, 2) + 8 * g(j, 1) - 8 * g(j, -1) + g(j, -2)) / (12 * steps[j])
        for j in range(len(steps))
    ]
    np.testing.assert_allclose(hessian, np.array(columns).T, rtol=1e-5, atol=0)


@pytest.mark.parametrize("scheme", ["ars222", "exact_flow"])
def test_second_derivatives_of_a_crawl_match_differences_of_its_gradient(scheme):
    """jax.hessian through the crawl's friction solves: ARS(2,2,2)'s backward-Euler
    solve and exact_flow's root of the flow both define their derivative as the
    implicit function's at the root, so it can be differentiated again (until
    2026-12-24 they held the iterate constant, and the Hessian was 33 % low, with a
    sign error in mu_off, for ARS(2,2,2), and up to 3e5 times off for exact_flow).
    Against 4-point central differences of jax.grad (the helper above says how close)."""

    def travel(x):
        p = CrawlParams(k_E_hot=x[0], mu_off=x[1])
        traj = caterjax.simulate(CrawlModel(2), p, 2.0, scheme=scheme)
        return caterjax.displacement(traj)[1]

    assert_hessian_matches_gradient_differences(travel, jnp.array([10.0, 0.1]))


def test_second_derivatives_of_a_planar_run_match_differences_of_its_gradient():
    """jax.hessian through the planar body's 3x3 implicit solve per segment (friction
    and floor damping, ARS(2,2,2)): its derivative is the implicit function's at the
    root, so it can be differentiated again (until 2026-12-24 the iterate and the
    Jacobian were held constant in a final Newton step, and this Hessian was 35-68 %
    off). Against 4-point central differences of jax.grad (the helper above says how
    close; with 2-point ones at relative steps 3e-5, 1e-5, 3e-6, 1e-6, 1e-7 d2/dmu2
    differed by 2.1e-6, 6.3e-7, 3.7e-7, 8.4e-7, 3.0e-5: truncation, then rounding)."""

    def travel(x):
        p = PlanarParams(mu=x[0], k_E_hot=x[1])
        traj = caterjax.simulate(PlanarModel(2), p, 2.0, save_every=100)
        return caterjax.displacement(traj)[1]

    assert_hessian_matches_gradient_differences(travel, jnp.array([0.1, 10.0]))


# -- derivatives at random designs across a box, not only at the fixed cases above ---
#
# Five designs per case drawn (seed 0) from the box a researcher would vary (the fit
# recipes', the sweeps' and check-grad's parameters; log-uniform for stiffnesses and
# damping), every other parameter at its default; every parameter the run uses is
# differentiated by jax.grad and jax.jacfwd and compared with the Richardson central
# differences above (REL_STEP relative to the parameter, its SCALE where it is 0).
# The metrics are what fits read, smooth on the scale of the differences' steps: final
# positions (crawl, planar) and the time to 90 deg of a lift that passes it (every
# design of the lift boxes does). Each case compiles one program for its five designs.
#
# Measured (this machine, as the suite compiles it): AD against the differences worst
# 4.0e-6 of 65 resolved derivatives (crawl, d/dt_phase), 1.6e-8 of 45 (lift, d/db_r),
# 5.0e-7 of 110 (thermal lift, d/dL_d), 4.1e-6 of 118 (planar, d/dh_a); reverse
# against forward mode within 1.2e-11 relative, but the planar d/ds_t (-4e-6, below
# the differences' rounding) within 5.9e-9. The four take 33-35 s on the shared 2
# cores (planar 19 s, mostly compiling). A survey of 20 designs per configuration
# (crawl n = 2 and 3, instant, thermal and with the stroke stops engaged, ARS(2,2,2)
# and exact_flow; lift instant, thermal and exact_flow; planar instant and thermal, at
# relative steps 1e-7 to 1e-4) found no derivative off by more than the differences'
# own truncation or rounding; README "Checking gradients" says where the metrics
# themselves are not smooth.


def positions(traj):
    """x_1 + 2 x_2 + ... at the end of the run, m: what a trace fit's residuals read."""
    n = traj.q.shape[1]
    return jnp.sum(traj.q[-1] * jnp.arange(1, n + 1))


def planar_positions(traj):
    """sum_i i x_i + sum_i theta_i at the end of the run (m, rad)."""
    n = traj.q.shape[1] // 3
    return jnp.sum(traj.q[-1, :n] * jnp.arange(1, n + 1)) + jnp.sum(traj.q[-1, 2 * n :])


def _two_phase_programme():
    """check-grad's planar programme: a crawl stroke, then the rear segment lifting."""
    from caterjax.models.planar.programme import Programme, phase

    phases = [
        phase("stroke", 0.15, 2, magnets=[2], expanders=[1]),
        phase("lift", 1.0, 2, magnets=[1], lifts=[1]),
    ]
    return Programme.from_blocks([(phases, 1)])


def _planar_params(**values):
    # I_cm and the phase durations given: their default 0 ("the box's", "the
    # programme's") is not differentiable
    box = PlanarParams()
    m = values.get("m", box.m)
    values = {"phase_1": 0.15, "phase_2": 1.0, **values}
    return PlanarParams(I_cm=m * (box.length**2 + box.height**2) / 12, **values)


@dataclasses.dataclass(frozen=True)
class RandomCase:
    model: object
    make: object  # {name: value} -> params
    box: dict  # name -> (lower, upper, log-uniform?)
    metric: object
    t_end: float


CRAWL_BOX = {
    "m": (0.1, 0.4, False),
    "mu_off": (0.05, 0.3, False),
    "mu_on": (0.5, 1.5, False),
    "k_E_hot": (1.0, 50.0, True),
    "k_C_hot": (1.0, 50.0, True),
    "delta_E": (0.02, 0.3, False),
    "delta_C": (-0.05, -0.005, False),
    "b": (3e-4, 3e-3, True),
    "t_phase": (0.5, 2.0, False),
    "w": (0.01, 0.04, False),
}
# M_max > 1.1 m g R everywhere, so every design lifts; thermally it passes 90 deg
# within 1.1-5.4 s and stays below 375 degC at the box's corners
LIFT_BOX = {
    "m": (0.15, 0.25, False),
    "R": (0.6, 0.9, False),
    "b_r": (0.01, 0.1, True),
    "M_max": (2.6, 5.0, False),
    "w": (0.01, 0.04, False),
}
LIFT_THERMAL_BOX = {**LIFT_BOX, "V": (10.0, 12.0, False), "R_s": (1.0, 2.0, False)}
PLANAR_BOX = {
    "m": (0.1, 0.3, False),
    "mu": (0.05, 0.2, False),
    "F_mag": (12.0, 25.0, False),
    "k_E_hot": (2.0, 50.0, True),
    "delta_E": (0.02, 0.2, False),
    "k_L_hot": (150.0, 600.0, True),
    "R_t": (0.015, 0.03, False),
    "b_r": (0.01, 0.1, True),
    "phase_1": (0.1, 0.2, False),
    "t_phase": (0.8, 1.2, False),
}
RANDOM_CASES = {
    # the default scheme and step; 2.5 s: the longest phase (2 s) ends inside the run
    "crawl": RandomCase(
        CrawlModel(), lambda v: CrawlParams(**v), CRAWL_BOX, positions, 2.5
    ),
    "lift": RandomCase(LiftModel(), lambda v: lift_params(**v), LIFT_BOX, lift_metric, 1.5),
    "lift-thermal": RandomCase(
        LiftModel("thermal"), lambda v: lift_params(**v), LIFT_THERMAL_BOX, lift_metric, 6.0
    ),
    # the stroke and at least 0.06 s into the lift
    "planar": RandomCase(
        PlanarModel(2, "instant", _two_phase_programme()),
        lambda v: _planar_params(**v),
        PLANAR_BOX,
        planar_positions,
        0.3,
    ),
}
RANDOM_DESIGNS = 5
# The differences' rounding: the metric's relative rounding after ~1000 steps is
# 30-100 eps (above), so a derivative whose effect over the step is below 100 eps of
# the metric is compared with that absolute term, as check-grad does
RANDOM_NOISE_ULPS = 100


def _draw(box, n, seed=0):
    rng = np.random.default_rng(seed)
    designs = []
    for _ in range(n):
        design = {}
        for name, (lo, hi, log) in box.items():
            u = rng.uniform()
            design[name] = float(lo * (hi / lo) ** u if log else lo + u * (hi - lo))
        designs.append(design)
    return designs


@pytest.mark.parametrize("name", list(RANDOM_CASES))
def test_derivatives_at_random_designs_match_central_differences(name):
    case = RANDOM_CASES[name]
    model = case.model
    skip = set(model.unused_parameters())  # inert here (their zeros: the cases above)

    def f(p):
        traj = caterjax.simulate(model, p, case.t_end)
        return case.metric(traj), traj.ok

    def value(p):
        return f(p)[0]

    def everything(p, batch):
        v, ok = f(p)
        return v, ok, jax.grad(value)(p), jax.jacfwd(value)(p), jax.vmap(value)(batch)

    run = jax.jit(everything)  # compiled once, for every design
    worst, where, resolved = 0.0, None, 0
    for design in _draw(case.box, RANDOM_DESIGNS):
        params = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), case.make(design))
        names = [n for n in params.names() if n not in skip]
        # relative to the value (rho_e is 8e-7 Ohm m, s_n 1e-4 m: a step floored at
        # 1e-3 would move them by 1 % and more); a parameter at 0 steps by its scale
        steps = {
            n: REL_STEP * (abs(float(getattr(params, n))) or SCALE.get(n, 1e-3))
            for n in names
        }
        shifted = [
            params.replace(**{n: getattr(params, n) + k * steps[n]})
            for n in names
            for k in (1, -1, 2, -2)
        ]
        batch = jax.tree.map(lambda *leaves: jnp.stack(leaves), *shifted)
        v, ok, reverse, forward, values = run(params, batch)
        assert bool(ok) and np.isfinite(float(v)), (name, design)
        values = np.asarray(values).reshape(len(names), 4)
        for i, n in enumerate(names):
            h = steps[n]
            d1 = (values[i, 0] - values[i, 1]) / (2 * h)
            d2 = (values[i, 2] - values[i, 3]) / (4 * h)
            fd = (4 * d1 - d2) / 3
            noise = RANDOM_NOISE_ULPS * EPS * np.max(np.abs(values[i])) / h
            rev, fwd = float(getattr(reverse, n)), float(getattr(forward, n))
            assert abs(fwd - rev) <= 1e-9 * abs(rev) + 1e-3 * noise, (name, n, design)
            assert abs(rev - fd) <= RTOL * abs(fd) + noise, (name, n, rev, fd, design)
            if n in case.box:  # each varied parameter resolved: the check means something
                assert abs(fd) > 1e3 * noise, (name, n, fd, noise, design)
            if abs(fd) > 1e3 * noise:
                resolved += 1
                error = abs(rev - fd) / abs(fd)
                if error >= worst:
                    worst, where = error, n
    print(
        f"{name}: worst relative difference AD vs FD {worst:.2e} ({where}) of"
        f" {resolved} resolved derivatives"
    )
