"""The planar body (MODEL_SPEC section 7, PLANAR_MODEL.md): reductions, accuracy,
gradients, and a crawl-roll-crawl programme.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import planar_reference
import pytest
from scipy.integrate import solve_ivp

import caterjax
from caterjax import CrawlModel, CrawlParams, LiftModel, LiftParams, thermal
from caterjax.planar import (
    PlanarModel,
    PlanarParams,
    Programme,
    inertia,
    lift_phase,
    roll_programme,
    wave_programme,
)
from caterjax.trajectory import first_crossing

jax.config.update("jax_enable_x64", True)
G = 9.81


def split(traj, n):
    q = np.asarray(traj.q)
    return q[..., :n], q[..., n : 2 * n], q[..., 2 * n :]


# --- 1. crawl reduction ---------------------------------------------------------------


def test_default_magnet_maps_to_crawl_mu_on():
    p = PlanarParams()
    assert p.mu == CrawlParams().mu_off
    assert p.mu * (p.m * G + p.F_mag) / (p.m * G) == pytest.approx(CrawlParams().mu_on)


STIFF = dict(k_n=3e5, c_n=219.0)  # N/m, N s/m per corner: 30x the default stiffness


@pytest.mark.parametrize(("n", "tol"), [(2, 4e-4), (3, 8e-4)])
def test_crawl_reduction(n, tol):
    """Lift tendon never heated, stiff floor: x_i follow the 1-D chain all along."""
    crawl = caterjax.simulate(CrawlModel(n), CrawlParams(), 6.0, 1e-4, save_every=100)
    traj = caterjax.simulate(PlanarModel(n), PlanarParams(**STIFF), 6.0, 1e-4,
                             save_every=100)
    x, z, th = split(traj, n)
    assert bool(traj.ok)
    dx = x - x[0]
    err = np.max(np.abs(dx - np.asarray(crawl.q)))
    # The difference is the floor's response time: the normal load (so the friction)
    # lags the magnet switching. Max over the 6 s, converged in dt, measured for
    # k_n = 1e4 / 1e5 / 1e6 N/m: 1.6e-3 / 4.9e-4 / 1.5e-4 m (n = 2), 3.1e-3 / 9.2e-4 /
    # 2.6e-4 m (n = 3), about k_n^(-1/2). At k_n = 3e5 (tested): see tol. Spec: 1e-3 m.
    assert err <= tol, err
    assert np.max(np.abs(th)) < 1e-3  # it stays flat
    assert np.min(dx[-1]) > 0.15  # and it does crawl


def test_crawl_reduction_at_the_default_floor():
    """Default floor (k_n = 1e4 N/m) at the default step: final positions."""
    crawl = caterjax.simulate(CrawlModel(2), CrawlParams(), 6.0, 1e-4, save_every=100)
    traj = caterjax.simulate(PlanarModel(2), PlanarParams(), 6.0, save_every=20)
    x, _, _ = split(traj, 2)
    # measured 1.3e-4 m
    assert np.max(np.abs(x[-1] - x[0] - np.asarray(crawl.q[-1]))) <= 3e-4


def test_crawl_reduction_needs_the_magnet():
    """Without F_mag the anchoring is mu m g only: far from the chain (test can fail)."""
    crawl = caterjax.simulate(CrawlModel(2), CrawlParams(), 6.0, 1e-4, save_every=100)
    traj = caterjax.simulate(PlanarModel(2), PlanarParams(F_mag=0.0), 6.0, save_every=20)
    x, _, _ = split(traj, 2)
    assert np.max(np.abs(x - x[0] - np.asarray(crawl.q))) > 1e-2


# --- 2. lift reduction ----------------------------------------------------------------

L_LIFT, H_LIFT, R_T, M_MAX = 1.54, 1e-3, 1e-3, 1.9


def lift_pair(activation):
    """(planar model, planar params, matching LiftParams) in the reduction's limit.

    Segment 1 is anchored by its magnet; segment 2 (length 2 R, nearly flat) pivots
    about its front-bottom corner, which the cold crawl link (k_E_cold = 1e3 N/m,
    attached at that corner so that it exerts no moment about it) holds in place. The
    tendon is a constant-force one (|delta_L| >> R_t pi/2, k_L_cold = k_L_hot or
    G_M = G_A so that the moment is M_max a_L), giving M_max = R_t k_L |delta_L|.
    Both floors are taken stiff (s_n = 1e-5 m, phi_s = 1e-5 rad): the lift model's own
    t_90 moves by 0.018 s between phi_s = 1e-3 and that limit.
    """
    prog = Programme.from_tables([10.0], [[1, 0]], [[0]], [[0]], [[1]], periodic=False)
    common = dict(length=L_LIFT, height=H_LIFT, b=0.0, b_r=0.033, R_t=R_T, s_t=1e-6,
                  k_E_cold=1e3, k_C_cold=0.0, s_n=1e-5)
    if activation == "instant":
        k = 19.0
        p = PlanarParams(k_L_cold=k, k_L_hot=k, delta_L=-M_MAX / (R_T * k), **common)
    else:
        p = PlanarParams(G_M=7.5e9, G_A=7.5e9, **common)
        k = float(thermal.coil(p, "L_").k_cold)
        p = p.replace(delta_L=-M_MAX / (R_T * k))
    r = math.hypot(L_LIFT, H_LIFT) / 2  # pivot to centre of mass
    lift = LiftParams(R=r, I=float(inertia(p)) + p.m * r * r, M_max=M_MAX, b_r=0.033,
                      phi_s=1e-5)
    return PlanarModel(2, activation, prog), p, lift


@pytest.mark.parametrize(("activation", "t_end"), [("instant", 1.2), ("thermal", 4.5)])
def test_lift_reduction(activation, t_end):
    model, p, lift = lift_pair(activation)
    t_lift, found = caterjax.time_to_angle(caterjax.simulate(LiftModel(activation), lift,
                                                             t_end, 1e-3))
    assert bool(found)
    traj = caterjax.simulate(model, p, t_end)
    theta2, omega2 = traj.q[:, 5], traj.v[:, 5]  # clockwise: rolling forwards
    t_planar, found = first_crossing(traj.t, -theta2, -omega2, math.pi / 2)
    assert bool(found)
    # Measured 3.6e-3 s (instant, t90 1.0977 vs 1.1013 s) and 2.5e-3 s (thermal,
    # 4.3914 vs 4.3939 s): the remaining smooth-floor and 1 mm-thickness effects.
    assert abs(float(t_planar) - float(t_lift)) <= 1e-2
    # the held segment stays put
    _, _, th = split(traj, 2)
    k90 = int(np.searchsorted(np.asarray(traj.t), float(t_planar)))
    assert np.max(np.abs(th[:k90, 0])) < 1e-3


# --- 3. accuracy against a tight LSODA solve of the same equations ----------------------


@pytest.fixture(scope="module")
def roll_case():
    prog = wave_programme(2).repeat(1).then(lift_phase(2, duration=1.0, settle=0.25))
    model = PlanarModel(2, programme=prog)
    p = PlanarParams()
    table = list(
        zip(prog.durations, prog.magnets, prog.expanders, prog.contractors, prog.lifts,
            strict=True)
    )
    y0 = np.concatenate([np.asarray(a) for a in model.initial_state(p, jnp.float64)[:2]])
    pf = {k: float(v) for k, v in p.as_dict().items()}
    f = jax.jit(planar_reference.planar_rhs(pf, 2, table))
    jac = jax.jit(jax.jacfwd(f, argnums=1))
    sol = solve_ivp(
        lambda t, y: np.asarray(f(t, y)), (0.0, prog.duration), y0, method="LSODA",
        rtol=1e-10, atol=1e-12, jac=lambda t, y: np.asarray(jac(t, y)), dense_output=True,
    )
    assert sol.success
    return model, p, prog.duration, sol


def test_accuracy_against_lsoda(roll_case):
    """Crawl one cycle, lift and roll segment 2 over: final state vs LSODA rtol 1e-10.

    (Radau at rtol 1e-10 agrees with this LSODA solution to 1e-12 m but takes 14 s.)
    """
    model, p, t_end, sol = roll_case
    traj = caterjax.simulate(model, p, t_end, save_every=10)
    q = np.asarray(traj.q)
    ref = sol.sol(np.asarray(traj.t))[:6].T
    assert abs(ref[-1, 5] + math.pi) < 0.01  # the reference did roll over
    err_x = np.max(np.abs(q[-1, :4] - ref[-1, :4]))
    err_th = np.max(np.abs(q[-1, 4:] - ref[-1, 4:]))
    # Measured at the default step 5e-4 s: 9e-8 m, 4e-10 rad (a 4 s variant with a
    # 1.5 s lift phase: 1.7e-6 m at 5e-4 s, 1.6e-5 m at 1e-3 s).
    assert err_x <= 1e-4 and err_th <= 1e-3
    assert err_x <= 1e-5  # tighter: 100x the measured error
    # along the whole trajectory, including mid-roll (measured 7.9e-6 m, 3.0e-5 rad)
    assert np.max(np.abs(q[:, :4] - ref[:, :4])) <= 1e-4
    assert np.max(np.abs(q[:, 4:] - ref[:, 4:])) <= 1e-3


# --- 4. gradients ---------------------------------------------------------------------

CRAWL_2S = PlanarModel(2)


def front_x(values, names):
    p = PlanarParams().replace(**dict(zip(names, values, strict=True)))
    traj = caterjax.simulate(CRAWL_2S, p, 2.0, save_every=100)
    return traj.q[-1, 0]


ROLL_ONLY = PlanarModel(2, programme=lift_phase(2, duration=1.0, settle=0.25))


def mid_roll_angle(values, names):
    p = PlanarParams().replace(**dict(zip(names, values, strict=True)))
    traj = caterjax.simulate(ROLL_ONLY, p, 0.35, save_every=50)
    return traj.q[-1, 5]


def central(f, x, names, rel=1e-6):
    """Central differences with step rel * |x_k| (float64)."""
    out = []
    for k in range(len(x)):
        h = rel * abs(x[k])
        up, dn = list(x), list(x)
        up[k] += h
        dn[k] -= h
        diff = float(f(jnp.array(up), names)) - float(f(jnp.array(dn), names))
        out.append(diff / (2 * h))
    return np.array(out)


@pytest.mark.parametrize(
    ("f", "names", "values"),
    [
        (front_x, ("k_E_hot", "delta_E", "F_mag", "mu"), (10.0, 0.1, 17.658, 0.1)),
        (mid_roll_angle, ("k_L_hot", "R_t", "b_r"), (300.0, 0.02, 0.033)),
    ],
)
def test_gradient_matches_central_differences(f, names, values):
    x = jnp.array(values)
    grad = np.asarray(jax.grad(f)(x, names))
    fd = central(f, values, names)
    assert np.all(np.isfinite(grad))
    assert np.all(np.abs(fd) > 1e-6)  # each parameter matters
    # Measured relative agreement <= 1.1e-6 (delta_E, F_mag), <= 4e-10 otherwise.
    np.testing.assert_allclose(grad, fd, rtol=1e-4)


def test_vmap_and_batch_equal_a_loop():
    values = jnp.array([6.0, 10.0, 14.0])

    def run(k):
        return caterjax.simulate(CRAWL_2S, PlanarParams(k_E_hot=k), 2.0, save_every=100).q

    looped = np.stack([np.asarray(run(k)) for k in values])
    mapped = np.asarray(jax.vmap(run)(values))
    np.testing.assert_allclose(mapped, looped, rtol=0, atol=1e-12)
    batch = caterjax.simulate_batch(CRAWL_2S, PlanarParams(k_E_hot=values), 2.0,
                                    save_every=100)
    assert bool(np.all(batch.ok))
    np.testing.assert_allclose(np.asarray(batch.q), looped, rtol=0, atol=1e-12)


# --- 5. crawl, roll over, crawl on --------------------------------------------------------


def corner_heights(model, p, traj):
    n = model.n_segments
    _, z, th = split(traj, n)
    heights = []
    for cx, cz in ((1, -1), (-1, -1), (1, 1), (-1, 1)):
        bx, bz = cx * p.length / 2, cz * p.height / 2
        heights.append(z + np.sin(th) * bx + np.cos(th) * bz)
    return np.stack(heights)


@pytest.mark.parametrize("n", [2, 3])
def test_crawl_roll_crawl(n):
    prog = roll_programme(n, cycles_before=3, cycles_after=3)
    model = PlanarModel(n, programme=prog)
    p = PlanarParams()
    traj = caterjax.simulate(model, p, prog.duration, save_every=20)
    assert bool(traj.ok)
    x, z, th = split(traj, n)
    t = np.asarray(traj.t)
    # physical: no corner more than 2 mm into the floor (the static compression under
    # a magnet is 1 mm), no segment flying off
    assert corner_heights(model, p, traj).min() > -2e-3
    assert z.max() < p.length
    # the rear segment rolled over forwards and lies on its back
    assert abs(th[-1, -1] + math.pi) < 0.02, th[-1]
    assert np.max(np.abs(th[-1, :-1])) < 0.02
    # ... and landed ahead of where it stood, by about length + height
    t_roll = 3 * n * p.t_phase
    k = int(np.searchsorted(t, t_roll))
    k_after = int(np.searchsorted(t, t_roll + 2.0 * p.t_phase))
    jump = x[k_after, -1] - x[k, -1]
    assert abs(jump - (p.length + p.height)) < 0.02, jump
    # the body's centre of mass moved forward over the whole run, and kept crawling
    # after the roll
    com = x.mean(axis=1)
    assert com[-1] - com[0] > 0.25
    assert x[-1, 0] - x[k_after, 0] > 0.1
