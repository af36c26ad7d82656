"""The exact-flow scheme (caterjax/solvers/exact_flow.py) and the stiff flows it uses:
the crawl's friction under a frozen load (caterjax/models/crawl/friction_flow.py) and
the lift's linear damping.

References: scipy's DOP853 at rtol = atol = 1e-13 for the scalar flow (in the scaled
time its slope is at most 1: not stiff), and the independent crawl implementation of
tests/reference.py (ODEPACK's LSODA at rtol 1e-10) for whole runs.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference
from scipy.integrate import solve_ivp
from test_error_estimate import crawl_designs  # the benchmark's space

import caterjax
from caterjax import CrawlModel, CrawlParams, InputError, LiftModel, LiftParams
from caterjax.models.crawl.friction_flow import flow_u, friction_flow
from caterjax.solvers import SCHEMES

EXACT = SCHEMES["exact_flow"]


def flow_cases(n, seed):
    """(u0, alpha, tau) spanning creeping to fast sliding, loads far below, near and far
    above the friction limit |alpha| = 1, and steps from 1e-2 to 50 relaxation times."""
    rng = np.random.default_rng(seed)
    u0 = rng.choice([-1, 1], n) * 10 ** rng.uniform(-3, 3, n)
    k = n // 3
    alpha = np.concatenate(
        [
            rng.uniform(-10, 10, k),
            rng.choice([-1, 1], k) * (1 + rng.uniform(-1e-2, 1e-2, k)),
            rng.uniform(-0.5, 0.5, n - 2 * k),
        ]
    )
    tau = 10 ** rng.uniform(-2, 1.7, n)
    return u0, alpha, tau


def scipy_flow(u0, alpha, tau):
    return np.array(
        [
            solve_ivp(
                lambda t, u, a=a: a - np.tanh(u), (0, T), [u], method="DOP853",
                rtol=1e-13, atol=1e-13,
            ).y[0, -1]
            for u, a, T in zip(u0, alpha, tau, strict=True)
        ]
    )  # fmt: skip


@pytest.fixture(scope="module")
def cases():
    u0, alpha, tau = flow_cases(300, 0)
    return u0, alpha, tau, scipy_flow(u0, alpha, tau)


def test_friction_flow_matches_scipy_on_random_cases(cases):
    u0, alpha, tau, ref = cases
    got = np.asarray(jax.jit(flow_u)(u0, alpha, tau))
    # Measured 1.7e-13 (2026-12-18, tenth session: the float64 root polished from
    # float32's); scipy's own tolerance is 1e-13.
    np.testing.assert_array_less(np.abs(got - ref), 1e-12 * np.maximum(1, np.abs(ref)))
    low = [np.float32(x) for x in (u0, alpha, tau)]
    got32 = np.asarray(jax.jit(flow_u)(*low), dtype=float)
    # Measured 6.0e-5 (since |A - 1| is clamped at 4 eps, not sqrt(eps): it was 4.5e-4)
    np.testing.assert_array_less(np.abs(got32 - ref), 3e-4 * np.maximum(1, np.abs(ref)))


# Flows on which the all-float64 iteration used until 2026-12-18 (two Halley steps from
# the asymptotic start) stopped 2.3e-6 to 6.5e-6 (relative) short of the root: the six
# that changed most of 400,000 random ones when the float64 root came to be polished
# from float32's. Measured now: within 1.0e-14.
UNCONVERGED = [
    (-3.838418592833294, -0.9972248831964012, 0.057473778602152456),
    (1.2916997244058288, 0.5726404204511262, 0.06081765782876349),
    (1.2131212988502131, -0.7673685847744842, 0.592010971219744),
    (3.7799855297389606, 0.9968604149889976, 1.4211233228658278),
    (3.808315543877495, 0.9969956463400081, 4.5853327326263456),
    (-1.1374949810628794, -0.42061551521646834, 0.07989006209918041),
]


def test_the_float64_flow_converges_where_the_old_iteration_did_not():
    u0, alpha, tau = (np.array(x) for x in zip(*UNCONVERGED, strict=True))
    ref = scipy_flow(u0, alpha, tau)
    got = np.asarray(jax.jit(flow_u)(u0, alpha, tau))
    np.testing.assert_array_less(np.abs(got - ref), 1e-12 * np.maximum(1, np.abs(ref)))


def test_the_flow_near_the_friction_limit_is_as_accurate_as_documented():
    """Loads within 1e-5 of the friction limit (|alpha| - 1 in +-1e-5): the linear
    part's slope |A - 1| / 2 < 5e-6 makes a step's change of R a few eps of the small
    logarithms, which are formed from one expm1 and so only eps-accurate in absolute
    terms (docs/model.md 8.6). A known limitation, held
    here at what was measured (2026-12-23, three seeds of 300 such flows: float64 worst
    8.9e-7 relative, median 1.1e-13 to 1.6e-13; float32, against the flows of its
    rounded inputs, worst 4.4e-2, median 3.2e-5 to 1.1e-4), so that it cannot grow
    unseen."""
    rng = np.random.default_rng(0)
    n = 300
    u0 = rng.choice([-1, 1], n) * 10 ** rng.uniform(-3, 3, n)
    alpha = rng.choice([-1, 1], n) * (1 + rng.uniform(-1e-5, 1e-5, n))
    tau = 10 ** rng.uniform(-2, 1.7, n)
    ref = scipy_flow(u0, alpha, tau)
    scale = np.maximum(1, np.abs(ref))
    err = np.abs(np.asarray(jax.jit(flow_u)(u0, alpha, tau)) - ref) / scale
    assert err.max() < 1e-5 and np.median(err) < 1e-12, (err.max(), np.median(err))
    # float32 against the flows of its own (rounded) inputs: the solve's error alone
    low = [np.float32(x) for x in (u0, alpha, tau)]
    ref32 = scipy_flow(*(x.astype(float) for x in low))
    got32 = np.asarray(jax.jit(flow_u)(*low), dtype=float)
    err32 = np.abs(got32 - ref32) / np.maximum(1, np.abs(ref32))
    assert err32.max() < 0.1 and np.median(err32) < 1e-3, (err32.max(), np.median(err32))


def test_friction_flow_derivatives_are_the_implicit_ones(cases):
    """jax.grad against central differences with step 1e-6 max(1, |x|) (truncation
    ~1e-12 relative here, rounding ~1e-10): the final Newton step carries them."""
    u0, alpha, tau, _ = cases
    f = jax.jit(lambda x: flow_u(x[0], x[1], x[2]))
    grad = jax.jit(jax.grad(lambda x: flow_u(x[0], x[1], x[2])))
    for i in range(0, 300, 5):
        x = np.array([u0[i], alpha[i], tau[i]])
        g = np.asarray(grad(jnp.asarray(x)))
        for j in range(3):
            h = 1e-6 * max(1.0, abs(x[j]))
            up, down = x.copy(), x.copy()
            up[j] += h
            down[j] -= h
            fd = (float(f(up)) - float(f(down))) / (2 * h)
            assert abs(g[j] - fd) <= 1e-6 * max(1.0, abs(fd)), (x, j, g[j], fd)


def test_friction_flow_limits():
    v_s, mu, g = 1e-3, 0.5, 9.81
    # no friction: the load alone
    v = float(friction_flow(0.1, 2.0, 1e-3, 0.0, v_s))
    assert v == pytest.approx(0.1 + 2e-3, abs=1e-15)
    # a load held below the limit: the segment ends creeping at v_s atanh(a / (mu g))
    # (after 5 s: at a = 4.8 m/s^2, 2 % below the limit, a segment sliding at 0.05 m/s
    # slows at only 0.1 m/s^2)
    for a in (-4.0, 0.3, 4.8):
        for v0 in (-0.2, 0.0, 0.05):
            v = float(friction_flow(v0, a, 5.0, mu, v_s))
            # within sqrt(eps)/2 of it in u = v / v_s (the flow's cap below it)
            np.testing.assert_allclose(v, v_s * np.arctanh(a / (mu * g)), atol=1e-8 * v_s)
    # sliding fast (tanh = 1 to rounding): the velocity changes at a - mu g exactly
    v = float(friction_flow(0.3, 1.0, 2e-3, mu, v_s))
    assert v == pytest.approx(0.3 + (1.0 - mu * g) * 2e-3, rel=1e-13)
    # sliding against a load that balances the friction exactly (alpha = -1 with tanh u
    # = -1 in floating point: once gave -inf in float32): it keeps its velocity, to the
    # flow's clamp |A -+ 1| >= sqrt(eps) (an error of at most sqrt(eps) tau in u)
    for dtype in (np.float64, np.float32):
        for sign in (1, -1):
            u0, alpha, tau = (dtype(x) for x in (-53.5625 * sign, -1.0 * sign, 2.54))
            u = float(flow_u(u0, alpha, tau))
            root_eps = float(np.sqrt(np.finfo(dtype).eps))
            clamp = 1.001 * root_eps * tau + 8 * abs(np.spacing(u0))
            assert abs(u - u0) <= clamp, (dtype, sign, u)
    # a load above the limit reverses a sliding segment and drives it the other way
    v = float(friction_flow(0.05, -8.0, 0.02, mu, v_s))
    ref = scipy_flow([0.05 / v_s], [-8.0 / (mu * g)], [0.02 * mu * g / v_s])[0] * v_s
    np.testing.assert_allclose(v, ref, rtol=1e-9)
    assert v < -0.01
    # beyond float32's range (float64 finds its root from float32's where float32 does
    # not overflow): far from the equilibrium the velocity changes by (alpha -+ 1) tau
    u0 = np.array([1e100, -1e100, 1e39, 2.0, 3.0])
    alpha = np.array([0.5, 0.5, 2.0, 1e100, 1e39])
    u = np.asarray(flow_u(u0, alpha, np.ones(5)))
    expected = [1e100 - 0.5, -1e100 + 1.5, 1e39 + 1.0, 1e100, 1e39]
    np.testing.assert_allclose(u, expected, rtol=1e-15)


def test_lift_flow_is_the_exact_linear_flow():
    model, p = LiftModel(), LiftParams()
    cases = ((0.0, 0.5, 3.0, 5e-3), (-0.01, -1.0, 0.2, 2e-2), (0.8, 2.0, -1.0, 5e-3))
    for q, v, a, h in cases:
        q_, v_, a_ = (jnp.atleast_1d(jnp.asarray(x)) for x in (q, v, a))
        c = float(-model.implicit_accel(None, q_, jnp.ones(1), p)[0])
        got = float(model.implicit_flow(None, q_, v_, a_, h, p)[0])
        rate = lambda t, w, a=a, c=c: a - c * w  # noqa: E731
        ref = solve_ivp(rate, (0, h), [v], rtol=1e-13, atol=1e-14).y[0, -1]
        np.testing.assert_allclose(got, ref, rtol=1e-11)
    # no damping: w0 + a h
    free = LiftParams(b_r=0.0, c_f=0.0)
    got = model.implicit_flow(None, jnp.ones(1), jnp.ones(1), jnp.full(1, 2.0), 0.1, free)
    np.testing.assert_allclose(np.asarray(got), [1.2], rtol=1e-15)


def crawl_references(model, designs, t_end, as_floats, sample=0.1):
    """The reference positions (designs, samples, segments) every `sample` s."""
    t = np.arange(round(t_end / sample) + 1) * sample
    n, base = model.n_segments, CrawlParams()
    refs = []
    for i in range(len(next(iter(designs.values())))):
        p = as_floats(base.replace(**{k: float(v[i]) for k, v in designs.items()}))
        refs.append(reference.samples(reference.crawl_rhs_fast(p, n), np.zeros(2 * n), t))
    return np.stack(refs)[..., :n]


def crawl_errors(model, designs, t_end, dt, scheme, as_floats, sample=0.1, dtype=None,
                 refs=None):  # fmt: skip
    """The worst error (m) of the positions at every sample of each design against the
    reference (`crawl_references`, computed unless given)."""
    traj = caterjax.simulate_batch(
        model, CrawlParams().replace(**designs), t_end, dt, save_every=round(sample / dt),
        scheme=scheme, dtype=dtype,
    )  # fmt: skip
    if refs is None:
        refs = crawl_references(model, designs, t_end, as_floats, sample)
    q = np.asarray(traj.q, float)
    assert q.shape == refs.shape, (q.shape, refs.shape)
    return np.max(np.abs(q - refs), axis=(1, 2))


def test_exact_flow_keeps_fifty_random_six_second_crawls_within_1e4_m(as_floats):
    """The benchmark's space at 2e-3 s, every 0.1 s sample. Measured (2026-12-18,
    float64): worst 3.6e-5 m on 200 such designs (against a 2.5e-5 s run); here 50.
    ARS(2,2,2) at the same step misses by far (3.7e-3 m on the 200), so the test can
    fail."""
    designs = crawl_designs(50, 21)
    refs = crawl_references(CrawlModel(), designs, 6.0, as_floats)
    worst = crawl_errors(CrawlModel(), designs, 6.0, 2e-3, EXACT, as_floats, refs=refs)
    print(f"exact_flow at 2e-3 s: worst {worst.max():.2e} m, median {np.median(worst):.2e}")
    assert worst.max() <= 1e-4, worst.max()
    ars = crawl_errors(CrawlModel(), {k: v[:10] for k, v in designs.items()}, 6.0, 2e-3,
                       SCHEMES["ars222"], as_floats, refs=refs[:10])  # fmt: skip
    print(f"ars222 at 2e-3 s on 10 of them: worst {ars.max():.2e} m")
    assert ars.max() > 1e-4


def test_exact_flow_three_segments(as_floats):
    worst = crawl_errors(CrawlModel(n_segments=3), crawl_designs(10, 22), 3.0, 2e-3,
                         EXACT, as_floats)  # fmt: skip
    print(f"exact_flow, 3 segments, 3 s: worst {worst.max():.2e} m")
    assert worst.max() <= 1e-4, worst.max()


def test_a_load_at_the_friction_limit_in_float32(as_floats):
    """A design of the benchmark's space (the 52nd of 100 of seed 2) in which a segment
    is held within 3.5e-4 of its friction limit: in float32 within 1e-5 m of the
    reference at 1e-3 and 2.5e-4 s (measured 2.2e-6 and 3.4e-7 m). With |A - 1| clamped
    at sqrt(eps) instead of 4 eps (friction_flow.CLAMP) it was 1.2e-4 m off at every step
    from 1e-3 to 6.25e-5 s, which the error estimate cannot see (2.1e-6 m at 6.25e-5 s);
    ARS(2,2,2) 2.8e-6 m at 2.5e-4 s."""
    design = {
        "k_E_hot": np.array([11.846459313223342]),
        "k_C_hot": np.array([8.669901435389502]),
        "delta_E": np.array([0.080679885666842]),
        "mu_off": np.array([0.06951782674059073]),
    }
    refs = crawl_references(CrawlModel(), design, 6.0, as_floats)
    for dt in (1e-3, 2.5e-4):
        worst = crawl_errors(CrawlModel(), design, 6.0, dt, EXACT, as_floats,
                             dtype=jnp.float32, refs=refs)  # fmt: skip
        print(f"float32 at {dt:g} s: {worst.max():.2e} m")
        assert worst.max() <= 1e-5, (dt, worst.max())


def test_a_model_without_an_exact_flow_is_refused():
    from caterjax import PlanarModel, PlanarParams

    with pytest.raises(InputError, match="scheme = 'exact_flow' is not allowed") as err:
        caterjax.simulate(PlanarModel(), PlanarParams(), 0.1, scheme=EXACT)
    assert "ars222" in str(err.value)
