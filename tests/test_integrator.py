"""The integrator entry point `simulate`: batching, precision, sampling, step, flags."""

from __future__ import annotations

import functools
import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import caterjax
import caterjax as cj
from caterjax import CrawlModel, CrawlParams, LiftModel, LiftParams, State
from caterjax.errors import InputError
from caterjax.models.protocol import failed_checks
from caterjax.solvers import SCHEMES

THERMAL_CRAWL = CrawlParams(V=8.0, R_s=0.1, delta_E=0.01, delta_C=-0.01)


def test_default_steps_are_per_model():
    assert CrawlModel().default_dt == 1e-3 and LiftModel().default_dt == 5e-3
    assert len(caterjax.simulate(CrawlModel(), CrawlParams(), 1.0).t) == 1001
    assert len(caterjax.simulate(LiftModel(), LiftParams(), 1.0).t) == 201


def test_vmap_over_a_crawl_parameter_equals_a_loop():
    values = jnp.array([5.0, 10.0, 20.0])
    p = CrawlParams()
    batch = jax.vmap(lambda k: caterjax.simulate(CrawlModel(), p.replace(k_E_hot=k), 2.0))(
        values
    )
    assert batch.q.shape == (3, 2001, 2) and batch.ok.shape == (3,)
    for i, k in enumerate(values):
        one = caterjax.simulate(CrawlModel(), p.replace(k_E_hot=float(k)), 2.0)
        # Same arithmetic in a batched layout: rounding only (measured <= 2e-18).
        np.testing.assert_allclose(batch.q[i], one.q, rtol=0, atol=1e-14)
        np.testing.assert_allclose(batch.v[i], one.v, rtol=0, atol=1e-13)
        np.testing.assert_allclose(
            caterjax.displacement(batch)[i], caterjax.displacement(one), rtol=0, atol=1e-14
        )


@pytest.mark.parametrize("activation", ["instant", "thermal"])
def test_vmap_over_a_lift_parameter_equals_a_loop(activation):
    model = LiftModel(activation)
    if activation == "instant":
        name, values, t_end = "M_max", jnp.array([1.8, 1.9, 2.5]), 1.2
    else:
        name, values, t_end = "V", jnp.array([12.0, 15.0, 18.0]), 3.0
    batch = jax.vmap(
        lambda x: caterjax.simulate(model, LiftParams().replace(**{name: x}), t_end)
    )(values)
    times, found = jax.vmap(caterjax.time_to_angle)(batch)
    assert bool(jnp.all(found))
    for i, x in enumerate(values):
        one = caterjax.simulate(model, LiftParams().replace(**{name: float(x)}), t_end)
        np.testing.assert_allclose(batch.q[i], one.q, rtol=0, atol=1e-13)
        np.testing.assert_allclose(batch.T[i], one.T, rtol=0, atol=1e-11)
        # Time to 90 deg: rounding only, relative to ~1 s.
        assert abs(float(times[i]) - float(caterjax.time_to_angle(one)[0])) <= 1e-12


CASES = {
    "crawl": (CrawlModel(), CrawlParams(), 6.0, None),
    # dt 1e-3 s: at 2e-3 s the hot Table 1 expander (9.3e3 N/m) fails the step check
    "crawl-thermal": (CrawlModel(activation="thermal"), THERMAL_CRAWL, 2.0, None),
    "lift": (LiftModel(), LiftParams(), 1.2, None),
    # to 4.3 s: past the time to 90 deg (4.24 s), before the landing at pi (4.47 s),
    # where a float32 shift of the impact time by ~1e-6 s changes omega by 1e-2 rad/s.
    "lift-thermal": (LiftModel("thermal"), LiftParams(), 4.3, None),
}
# Float32 vs float64, measured max differences: crawl (6000 steps) q 1.3e-6 m, v 5.5e-6
# m/s; thermal crawl q 1.7e-7 m, v 2.5e-6 m/s, T 2.3e-4 K (T ~ 100 C, 1.2e-7 relative
# per operation); lift phi 6.9e-6 rad, omega 2.5e-4 rad/s; thermal lift phi 1.1e-5 rad,
# omega 3.8e-5 rad/s, T 5.1e-5 K. Tolerances are 4-10x those.
FLOAT32_TOL = {
    "crawl": dict(q=5e-6, v=3e-5, T=0.0),
    "crawl-thermal": dict(q=1e-6, v=2e-5, T=2e-3),
    "lift": dict(q=5e-5, v=1e-3, T=0.0),
    "lift-thermal": dict(q=1e-4, v=4e-4, T=5e-4),
}


@pytest.mark.parametrize("case", list(CASES))
def test_float32_agrees_with_float64(case):
    model, params, t_end, dt = CASES[case]
    low = caterjax.simulate(model, params, t_end, dt, dtype=jnp.float32)
    high = caterjax.simulate(model, params, t_end, dt, dtype=jnp.float64)
    for field in ("t", "q", "v", "T"):
        assert getattr(low, field).dtype == jnp.float32
        assert getattr(high, field).dtype == jnp.float64
    # Normal runs are flagged ok (finite) in both precisions.
    assert low.ok.shape == () and bool(low.ok) and bool(high.ok)
    tol = FLOAT32_TOL[case]
    for field in ("q", "v", "T"):
        a = np.asarray(getattr(low, field), dtype=float)
        b = np.asarray(getattr(high, field))
        np.testing.assert_allclose(a, b, rtol=0, atol=tol[field] or 1e-30, err_msg=field)


@pytest.mark.parametrize("case", list(CASES))
def test_save_every_gives_the_same_samples_as_every_step(case):
    model, params, t_end, dt = CASES[case]
    t_end = min(t_end, 2.0)
    dt = dt or model.default_dt
    sparse = caterjax.simulate(model, params, t_end, dt, save_every=10)
    dense = caterjax.simulate(model, params, t_end, dt)
    assert len(dense.t) == 10 * (len(sparse.t) - 1) + 1
    # The same steps are taken: states agree to rounding, a few ulp (bit-identical
    # until 2026-12-24; the two programs are fused apart, and the thermal crawl's
    # temperatures of ~40 degC, whose ulp is 7e-15, then differ by 1.4e-14)
    for field in ("q", "v", "T"):
        np.testing.assert_allclose(
            getattr(sparse, field), getattr(dense, field)[::10], rtol=1e-14, atol=1e-14
        )
    # Sample times are computed as k * (10 h) instead of k * h: one ulp.
    np.testing.assert_allclose(sparse.t, dense.t[::10], rtol=1e-15, atol=0)
    for name in dense.signals:
        np.testing.assert_allclose(
            sparse.signals[name], dense.signals[name][::10], rtol=0, atol=1e-12
        )


RUNS = [
    (1.0, 3e-3, 1),
    (6.0, 5e-3, 1),
    (0.7, 1e-3, 7),
    (2.3, 5e-3, 10),
    (1.1, 5e-3, 3),
    (0.3, 7e-3, 1),
    (4.8, 5e-3, 1),
    (1.2, 5e-3, 1),
]


@functools.cache
def sample_times(t_end, dt, save_every, dtype):
    """The saved times of a lift run (computed once per setting for both tests)."""
    traj = caterjax.simulate(
        LiftModel(), LiftParams(), t_end, dt, save_every=save_every, dtype=dtype
    )
    return np.asarray(traj.t)


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@pytest.mark.parametrize(("t_end", "dt", "save_every"), RUNS)
def test_step_is_uniform_and_at_most_dt(t_end, dt, save_every, dtype):
    t = sample_times(t_end, dt, save_every, dtype).astype(float)
    n_steps = save_every * math.ceil(t_end / (dt * save_every) - 1e-9)
    assert len(t) == n_steps // save_every + 1  # the smallest N, a multiple of save_every
    h = t_end / n_steps
    assert h <= dt * (1 + 1e-12)
    eps = float(jnp.finfo(dtype).eps)
    np.testing.assert_allclose(np.diff(t), h * save_every, rtol=4 * eps * len(t))
    assert abs(t[-1] - t_end) <= 2 * eps * t_end  # within an ulp or two ...


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@pytest.mark.parametrize(("t_end", "dt", "save_every"), RUNS)
def test_t_end_is_hit_exactly(t_end, dt, save_every, dtype):
    # ... and exactly, as simulate's docstring promises ("so t_end is hit exactly").
    t = sample_times(t_end, dt, save_every, dtype)
    assert t[0] == 0
    assert t[-1] == np.asarray(t_end, dtype), float(t[-1]) - t_end


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_ok_is_false_when_the_run_diverges(dtype):
    # k_E_hot = 1e9 N/m with dt = 0.1 s: omega dt ~ 1e4 for the explicit springs; the
    # state overflows to inf/NaN within ~60 steps.
    params = CrawlParams(k_E_hot=1e9)
    traj = caterjax.simulate(CrawlModel(), params, 10.0, 0.1, dtype=dtype)
    assert not bool(traj.ok)
    assert not np.all(np.isfinite(np.asarray(traj.q)))


def test_a_non_finite_initial_state_is_refused_or_flagged_when_traced():
    """Given before the run, a NaN initial state is refused (one clear line); traced
    (inside jit), the run flags it: ok is False."""
    initial = State(jnp.array([jnp.nan, 0.0]), jnp.zeros(2), jnp.zeros(0))
    with pytest.raises(InputError, match="initial.q is not allowed: it must be finite"):
        caterjax.simulate(CrawlModel(), CrawlParams(), 1.0, initial=initial)
    run = jax.jit(lambda s: caterjax.simulate(CrawlModel(), CrawlParams(), 1.0, initial=s))
    assert not bool(run(initial).ok)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"dtype": "bfloat16"}, r"dtype = 'bfloat16' is not allowed: float32 or float64"),
        # found 2026-12-25: a name numpy does not know was an AttributeError deep in
        # the run ('NoneType' object has no attribute 'itemsize')
        ({"dtype": "float99"}, r"dtype = 'float99' is not allowed: float32 or float64"),
        ({"scheme": caterjax.ExactFlow}, r"scheme = .* is a class; allowed: None, a name"),
        ({"initial": (jnp.zeros(2), jnp.zeros(2))}, r"initial is a tuple; allowed"),
        (
            {"initial": State(jnp.zeros(3), jnp.zeros(3), jnp.zeros(0))},
            r"initial.q has shape \(3,\); allowed: \(2,\)",
        ),
        ({"params": {"k_E_hot": [5.0, 20.0]}}, r"k_E_hot has shape \(2,\); allowed in"),
    ],
)
def test_bad_arguments_are_refused_before_the_run(change, match):
    """Found 2026-12-24 (an exploratory pass): each ran silently wrong or failed deep
    inside tracing."""
    change = dict(change)
    params = CrawlParams().replace(**change.pop("params", {}))
    with pytest.raises(InputError, match=match):
        caterjax.simulate(CrawlModel(), params, 0.5, **change)


@pytest.mark.parametrize(
    "model, match",
    [
        (CrawlModel, "model is the class CrawlModel; allowed: a model instance such as"),
        ("crawl", "model is the name 'crawl'; allowed: a model instance"),
        (CrawlParams(), "model is a CrawlParams; allowed: a model instance"),
    ],
)
def test_a_model_that_is_no_model_instance_is_refused(model, match):
    """Found 2026-12-24 (an API pass): a model class, a model's name or the arguments
    swapped failed with a TypeError or AttributeError ('CrawlParams' object has no
    attribute 'default_dt')."""
    for run in (caterjax.simulate, caterjax.simulate_batch):
        with pytest.raises(InputError, match=match):
            run(model, CrawlParams(), 0.5)


def test_a_numpy_or_jax_t_end_below_the_default_step_takes_two_steps():
    """Found 2026-12-24: a float t_end below the model's default step ran one step, a
    numpy float32 or JAX scalar one was refused ('dt = 0.005 s ... must be <= t_end').
    Since 2026-12-25 two steps, the fewest whose error is estimated (one step's
    err_est is NaN)."""
    for t_end in (0.004, np.float32(0.004), jnp.asarray(0.004)):
        run = caterjax.simulate(LiftModel(), LiftParams(), t_end, estimate_error=True)
        assert len(run.t) == 3 and np.isfinite(run.err_est)


def test_float64_without_x64_is_refused_not_run_in_float32():
    """Found 2026-12-24 (an API pass): dtype=float64 with jax_enable_x64 off ran in
    float32 (JAX's warnings aside) and returned float32 states; now one clear error,
    as run_sweep's for sweep.dtype."""
    needs = pytest.raises(InputError, match="dtype = 'float64' needs float64 enabled")
    batch = CrawlParams(k_E_hot=np.array([5.0, 9.0]))
    with jax.enable_x64(False):
        with needs:
            caterjax.simulate(CrawlModel(), CrawlParams(), 0.5, dtype=jnp.float64)
        with needs:
            caterjax.simulate_batch(CrawlModel(), batch, 0.5, dtype="float64")
        run = caterjax.simulate(CrawlModel(), CrawlParams(), 0.5, dtype="float32")
        assert run.q.dtype == jnp.float32


def test_a_scheme_by_name_a_list_of_masses_and_a_short_run_are_taken():
    by_name = caterjax.simulate(CrawlModel(), CrawlParams(), 0.5, scheme="exact_flow")
    same = caterjax.simulate(CrawlModel(), CrawlParams(), 0.5, scheme=caterjax.ExactFlow())
    np.testing.assert_array_equal(by_name.q, same.q)
    masses = caterjax.simulate(CrawlModel(), CrawlParams().replace(m=[0.2, 0.3]), 0.5)
    assert bool(masses.ok)
    short = caterjax.simulate(LiftModel(), LiftParams(), 0.004)  # below the default dt
    assert float(short.h) == pytest.approx(0.002) and len(short.t) == 3  # two steps


def test_a_traced_parameter_out_of_range_is_flagged():
    """mu_on = -1 inside jit cannot be refused before the run: check "params" fails."""
    run = jax.jit(lambda mu: caterjax.simulate(CrawlModel(), CrawlParams(mu_on=mu), 0.5))
    assert bool(run(1.0).ok) and bool(run(1.0).checks["params"])
    assert not bool(run(-1.0).ok) and not bool(run(-1.0).checks["params"])


def test_a_traced_t_end_is_refused_with_why():
    run = jax.jit(lambda t: caterjax.simulate(CrawlModel(), CrawlParams(), t))
    with pytest.raises(InputError, match="t_end is traced .* fixes the number of steps"):
        run(1.0)


def test_initial_state_overrides_rest_and_is_the_first_sample():
    q0, v0 = jnp.array([0.01, -0.02]), jnp.array([0.1, 0.3])
    T0 = jnp.array([30.0, 40.0])
    model = CrawlModel(activation="thermal")
    traj = caterjax.simulate(model, THERMAL_CRAWL, 0.1, initial=State(q0, v0, T0))
    np.testing.assert_array_equal(traj.q[0], q0)
    np.testing.assert_array_equal(traj.v[0], v0)
    np.testing.assert_array_equal(traj.T[0], T0)
    rest = caterjax.simulate(model, THERMAL_CRAWL, 0.1)
    np.testing.assert_array_equal(rest.q[0], jnp.zeros(2))
    np.testing.assert_array_equal(rest.T[0], jnp.full(2, THERMAL_CRAWL.T_amb))


@pytest.mark.parametrize(
    ("model", "params"),
    [
        (CrawlModel(activation="thermal"), CrawlParams()),
        (LiftModel(activation="thermal"), LiftParams()),
        (cj.PlanarModel(activation="thermal"), cj.PlanarParams()),
    ],
    ids=["crawl", "lift", "planar"],
)
def test_initial_state_defaults_to_the_simulators_float(model, params):
    """Found 2026-12-25: model.initial_state(params) without a dtype was a TypeError
    (dtype had no default) and initial_state(params, "int32") gave int32 zeros. Now its
    default is simulate's, JAX's default float (float64 here with jax_enable_x64,
    float32 without), and a type simulate refuses is refused the same way."""
    for x64, want in ((True, jnp.float64), (False, jnp.float32)):
        with jax.enable_x64(x64):
            rest = model.initial_state(params)
            traj = caterjax.simulate(model, params, 0.01)
            assert {x.dtype for x in rest} == {traj.q.dtype} == {jnp.dtype(want)}
            given = model.initial_state(params, want, (3,))
            assert given.q.shape == (rest.q.shape[0], 3)
    same = model.initial_state(params, jnp.float64)
    for got, expected in zip(model.initial_state(params), same, strict=True):
        np.testing.assert_array_equal(got, expected)
    with pytest.raises(InputError, match=r"^dtype = 'int32' is not allowed: float32 or"):
        model.initial_state(params, "int32")
    with jax.enable_x64(False), pytest.raises(InputError, match="needs float64 enabled"):
        model.initial_state(params, jnp.float64)


def test_trajectory_shapes_and_signals():
    n = 3
    traj = caterjax.simulate(
        CrawlModel(n_segments=n, activation="thermal"), CrawlParams(), 0.5
    )
    N = len(traj.t)
    assert traj.q.shape == traj.v.shape == (N, n) and traj.T.shape == (N, 2 * (n - 1))
    assert set(traj.signals) == {"magnets", "heat_E", "heat_C", "a_E", "a_C"}
    assert traj.signals["magnets"].shape == (N, n)
    for name, s in traj.signals.items():
        # In [0, 1] up to the rounding of a sum of windows (measured 1 + 2.7e-15).
        s = np.asarray(s)
        assert s.shape[0] == N and np.all((s >= -1e-12) & (s <= 1 + 1e-12)), name
    lift = caterjax.simulate(LiftModel(), LiftParams(), 0.5)
    assert lift.T.shape == (len(lift.t), 0)
    assert set(lift.signals) == {"heater", "magnet", "a_L"}


def test_accelerations_are_the_models_right_hand_side():
    # Friction off, constant stiffness: m_i x_i'' = +-(-(k_E + k_C) e - b e') exactly.
    k, b = 10.0, 0.5
    params = CrawlParams(
        m=np.array([0.2, 0.3]), mu_off=0.0, mu_on=0.0, delta_E=0.0, delta_C=0.0,
        k_E_cold=k, k_E_hot=k, k_C_cold=k, k_C_hot=k, b=b,
    )  # fmt: skip
    initial = State(jnp.array([0.01, -0.02]), jnp.array([0.1, 0.3]), jnp.zeros(0))
    traj = caterjax.simulate(CrawlModel(), params, 1.0, initial=initial)
    acc = np.asarray(CrawlModel().accelerations(params, traj))
    q, v = np.asarray(traj.q), np.asarray(traj.v)
    force = -2 * k * (q[:, 0] - q[:, 1]) - b * (v[:, 0] - v[:, 1])
    np.testing.assert_allclose(acc[:, 0], force / 0.2, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(acc[:, 1], -force / 0.3, rtol=1e-12, atol=1e-12)
    # and they are the derivative of the saved velocities (central differences, O(h^2)).
    h = float(traj.t[1] - traj.t[0])
    central = (v[2:] - v[:-2]) / (2 * h)
    np.testing.assert_allclose(central, acc[1:-1], rtol=0, atol=1e-3 * np.abs(acc).max())


# --- simulate_batch: the (channels, designs) layout ---------------------------------


@pytest.mark.parametrize(
    ("model", "base", "varied"),
    [
        (
            cj.CrawlModel(),
            cj.CrawlParams(),
            {"k_E_hot": (5.0, 20.0), "delta_E": (0.05, 0.15)},
        ),
        (
            cj.CrawlModel(n_segments=3, activation="thermal"),
            cj.CrawlParams(V=30.0),
            {"V": (20.0, 40.0), "t_phase": (0.8, 1.2)},
        ),
        (cj.LiftModel(), cj.LiftParams(), {"M_max": (1.7, 2.5)}),
        (cj.LiftModel("thermal"), cj.LiftParams(), {"R_s": (1.0, 2.0), "w": (0.01, 0.03)}),
    ],
    ids=["crawl", "crawl-thermal-3", "lift", "lift-thermal"],
)
def test_simulate_batch_equals_vmap(model, base, varied):
    """Same arithmetic, other layout: equal to vmap(simulate) to rounding (1e-12)."""
    values = {k: np.linspace(lo, hi, 5) for k, (lo, hi) in varied.items()}
    batch = cj.simulate_batch(model, base.replace(**values), 2.0, save_every=10)

    def one(*xs):
        return cj.simulate(
            model, base.replace(**dict(zip(values, xs, strict=True))), 2.0, save_every=10
        )

    ref = jax.vmap(one)(*(jnp.asarray(v) for v in values.values()))
    assert jax.tree.structure(batch) == jax.tree.structure(ref)
    for a, b in zip(jax.tree.leaves(batch), jax.tree.leaves(ref), strict=True):
        assert a.shape == b.shape
        np.testing.assert_allclose(
            np.asarray(a, float), np.asarray(b, float), rtol=0, atol=1e-12
        )


def _final_and_checks(model, params, traj):
    """A per-design reduction: the final positions, the step check and the mass."""
    return traj.q[-1], traj.checks["step"], params.m * traj.t[-1]


def test_simulate_batch_reduce_equals_the_reduction_of_each_trajectory():
    """`reduce` gives what applying it to each design's trajectory (vmap(simulate))
    gives, to rounding (1e-12), with a leading design axis; thermal, 3 segments."""
    model, base = cj.CrawlModel(n_segments=3, activation="thermal"), cj.CrawlParams(V=30.0)
    values = {"V": np.linspace(20.0, 40.0, 4), "k_s": np.linspace(1e3, 3e3, 4)}
    params = base.replace(**values)
    out = cj.simulate_batch(model, params, 1.0, save_every=10, reduce=_final_and_checks)
    trajs = cj.simulate_batch(model, params, 1.0, save_every=10)
    ref = jax.vmap(
        lambda V, k_s, tr: _final_and_checks(model, base.replace(V=V, k_s=k_s), tr)
    )(*(jnp.asarray(v) for v in values.values()), trajs)
    assert out[0].shape == (4, 3) and out[1].shape == (4,) and out[2].shape == (4,)
    for a, b in zip(out, ref, strict=True):
        np.testing.assert_allclose(
            np.asarray(a, float), np.asarray(b, float), rtol=0, atol=1e-12
        )


def test_a_reduce_that_is_no_function_is_refused_before_the_run():
    """Found 2026-12-25 (an API pass): reduce=3 was a TypeError ('int' object is not
    callable) from inside the traced run."""
    params = cj.CrawlParams().replace(k_E_hot=[5.0, 6.0])
    with pytest.raises(InputError, match=r"^reduce = 3 is not allowed: None or a func"):
        cj.simulate_batch(cj.CrawlModel(), params, 0.5, reduce=3)


def test_simulate_batch_flags_each_diverging_design():
    """A design that blows up is flagged in its own `ok` entry; the others are fine."""
    params = cj.CrawlParams()
    k = np.array([10.0, 1e9, 10.0])  # 1e9 N/m with dt = 1e-2 s is far past stability
    traj = cj.simulate_batch(cj.CrawlModel(), params.replace(k_E_hot=k), 1.0, 1e-2)
    assert np.asarray(traj.ok).tolist() == [True, False, True]


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"k_E_hot": np.ones((2, 2))}, "k_E_hot has shape (2, 2)"),
        # found 2026-12-25: the counts "[3, 4]" without the parameters that have them
        (
            {"k_E_hot": np.ones(3), "delta_E": np.full(4, 0.1), "k_C_hot": np.ones(3)},
            "different design counts (k_E_hot, k_C_hot: 3; delta_E: 4)",
        ),
        ({"k_E_hot": np.array([1.0, -1.0])}, "k_E_hot = -1.0 is not allowed"),
        ({"m": np.array([0.2, np.nan])}, "m = nan is not allowed"),
    ],
)
def test_simulate_batch_rejects_bad_batches(values, message):
    with pytest.raises(cj.InputError, match=re.escape(message)):
        cj.simulate_batch(cj.CrawlModel(), cj.CrawlParams().replace(**values), 1.0)


SUBSTEP_DESIGNS = CrawlParams().replace(
    k_E_hot=np.linspace(5.0, 20.0, 4), mu_off=np.linspace(0.05, 0.2, 4)
)


@pytest.mark.parametrize("scheme", ["ars222", "exact_flow"])
def test_substeps_run_the_static_run_at_the_smaller_step(scheme):
    """simulate_batch(dt, save_every, substeps=s) is the run at dt / s saving every
    save_every * s steps: the same steps, in a loop of run-time length (float64; XLA
    compiles the two loops apart, so rounding only: measured bitwise equal)."""
    model, sc = CrawlModel(), SCHEMES[scheme]
    first = cj.simulate_batch(model, SUBSTEP_DESIGNS, 2.0, 4e-3, save_every=5, scheme=sc)
    for s in (1, 2, 4):
        static = cj.simulate_batch(
            model, SUBSTEP_DESIGNS, 2.0, 4e-3 / s, save_every=5 * s, scheme=sc,
            estimate_error=s > 1,
        )  # fmt: skip
        run = cj.simulate_batch(
            model, SUBSTEP_DESIGNS, 2.0, 4e-3, save_every=5, scheme=sc, substeps=s,
            estimate_error=s > 1,
        )  # fmt: skip
        np.testing.assert_array_equal(run.h, static.h)
        np.testing.assert_array_equal(run.t, static.t)
        np.testing.assert_allclose(run.q, static.q, rtol=0, atol=1e-13)
        np.testing.assert_allclose(run.v, static.v, rtol=0, atol=1e-12)
        assert np.asarray(run.ok).all()
        if s > 1:  # the estimate's run at twice the step: substeps / 2
            np.testing.assert_allclose(run.err_est, static.err_est, rtol=1e-9, atol=0)
    # given the run at twice the step (the first one), the same estimate again
    given = cj.simulate_batch(
        model, SUBSTEP_DESIGNS, 2.0, 4e-3, save_every=5, scheme=sc, substeps=2,
        estimate_error=True, coarse=first.q,
    )  # fmt: skip
    np.testing.assert_allclose(given.err_est, static_err(model, sc), rtol=1e-9, atol=0)


def static_err(model, scheme):
    return cj.simulate_batch(
        model, SUBSTEP_DESIGNS, 2.0, 2e-3, save_every=10, scheme=scheme,
        estimate_error=True,
    ).err_est  # fmt: skip


def test_substeps_compile_one_program_for_every_value():
    from caterjax.solvers.integrate import _integrate

    model = CrawlModel()

    def run(s):
        return cj.simulate_batch(
            model, SUBSTEP_DESIGNS, 1.0, 1e-2, save_every=2, substeps=s,
            estimate_error=True, dtype=jnp.float32,
        )  # fmt: skip

    run(2)
    before = _integrate._cache_size()
    hs = [float(run(s).h[0]) for s in (4, 8, 16)]
    assert _integrate._cache_size() == before
    np.testing.assert_allclose(hs, [1e-2 / 4, 1e-2 / 8, 1e-2 / 16], rtol=1e-7)


def test_substeps_are_differentiable_in_forward_mode():
    """jvp through the run-time loop equals the static run's (float64)."""
    model = CrawlModel()

    def end(k, **kw):
        p = SUBSTEP_DESIGNS.replace(k_E_hot=k)
        return cj.simulate_batch(model, p, 1.0, **kw).q[:, -1]

    k, dk = jnp.linspace(5.0, 20.0, 4), jnp.ones(4)
    _, dyn = jax.jvp(lambda k: end(k, dt=4e-3, save_every=5, substeps=4), (k,), (dk,))
    _, ref = jax.jvp(lambda k: end(k, dt=1e-3, save_every=20), (k,), (dk,))
    assert float(jnp.max(jnp.abs(ref))) > 1e-3  # the position depends on k_E_hot
    np.testing.assert_allclose(dyn, ref, rtol=1e-10, atol=1e-15)


def test_a_traced_odd_substeps_flags_the_estimate_as_nan():
    model = CrawlModel()

    @jax.jit
    def err(s):
        return cj.simulate_batch(
            model, SUBSTEP_DESIGNS, 1.0, 1e-2, save_every=2, substeps=s,
            estimate_error=True,
        ).err_est  # fmt: skip

    assert np.isnan(err(3)).all() and np.isfinite(err(2)).all()


@pytest.mark.parametrize(
    ("substeps", "estimate", "message"),
    [
        (0, False, "substeps = 0 is not allowed: it must be an integer >= 1"),
        (1.5, False, "substeps = 1.5 is not allowed: it must be an integer >= 1"),
        (True, False, "substeps = True is not allowed"),
        (3, True, "substeps = 3 is not allowed: it must be an even integer >= 2 (with"),
        (10**9, False, "substeps = 1000000000 with t_end = 1.0 s and dt = 0.01 s would"),
    ],
)
def test_simulate_batch_rejects_bad_substeps(substeps, estimate, message):
    with pytest.raises(cj.InputError, match=re.escape(message)):
        cj.simulate_batch(
            CrawlModel(), SUBSTEP_DESIGNS, 1.0, 1e-2, substeps=substeps,
            estimate_error=estimate,
        )  # fmt: skip


def test_a_run_whose_estimate_companion_diverged_is_not_ok():
    """err_est beyond 1e6 (the run at twice the step diverged) fails the "estimate"
    check: the step is near its stability limit (found 2026-12-24: a planar run at
    4e-3 s was ok with err_est 1.9e62 m). Here the run at twice the step is given
    (`coarse`), one design's shifted by 1e7 m; without an estimate there is no check."""
    p = CrawlParams().replace(k_E_hot=np.linspace(5, 20, 3))
    model = CrawlModel()
    coarse = np.asarray(cj.simulate_batch(model, p, 1.0, 4e-3, save_every=5).q).copy()
    coarse[2, 1:] += 1e7
    run = cj.simulate_batch(
        model, p, 1.0, 2e-3, save_every=10, estimate_error=True, coarse=coarse
    )
    np.testing.assert_array_equal(run.checks["estimate"], [True, True, False])
    np.testing.assert_array_equal(run.ok, [True, True, False])
    assert np.all(np.asarray(run.checks["finite"]))  # the run itself did not diverge
    assert "estimate" not in cj.simulate_batch(model, p, 1.0, 2e-3).checks
    one = cj.simulate(model, CrawlParams(), 1.0, 2e-3, estimate_error=True)
    assert bool(one.checks["estimate"]) and failed_checks(model, one) == []


def test_a_run_whose_estimate_companion_became_nan_is_not_ok():
    """A run at twice the step that overflowed to NaN (inf - inf) gave err_est NaN,
    which passed the "estimate" check (NaN > 1e6 is false), so the run was ok with no
    error stated (found 2026-12-24: `caterjax simulate planar --dt 4e-3 --t-end 8`
    reported ok with err_est null and moved 0.559 m, 0.315 m at its default step).
    Here one design's given run at twice the step is NaN from its second sample on."""
    p = CrawlParams().replace(k_E_hot=np.linspace(5, 20, 3))
    model = CrawlModel()
    coarse = np.asarray(cj.simulate_batch(model, p, 1.0, 4e-3, save_every=5).q).copy()
    coarse[1, 2:] = np.nan
    run = cj.simulate_batch(
        model, p, 1.0, 2e-3, save_every=10, estimate_error=True, coarse=coarse
    )
    np.testing.assert_array_equal(run.checks["estimate"], [True, False, True])
    np.testing.assert_array_equal(run.ok, [True, False, True])
    assert np.all(np.asarray(run.checks["finite"]))  # the run itself did not diverge


@pytest.mark.parametrize("run", [caterjax.simulate, caterjax.simulate_batch])
def test_estimate_error_that_is_no_bool_is_refused(run):
    """Found 2026-12-25 (an API pass): estimate_error = "no" ran with the estimate,
    a string being true; now one InputError naming it."""
    with pytest.raises(InputError, match="estimate_error = 'no' is not allowed: True"):
        run(LiftModel(), LiftParams(), 0.5, estimate_error="no")
