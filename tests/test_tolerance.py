"""The tolerance (caterjax.solvers.tolerance): only the designs above it are re-run,
each at the level its estimate asks for, and splitting the designs over devices does not
change a result. (That the estimate bounds the true error: test_error_estimate.py.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import caterjax
from caterjax import CrawlModel, CrawlParams
from caterjax.errors import InputError


def test_simulate_batch_to_tol_meets_it_and_keeps_the_sample_times():
    p = CrawlParams().replace(
        k_E_hot=np.linspace(5, 20, 5), mu_off=np.linspace(0.05, 0.2, 5)
    )
    model = CrawlModel()
    coarse = caterjax.simulate_batch(model, p, 2.0, 4e-3, save_every=5, estimate_error=True)
    tol = float(np.median(coarse.err_est))
    traj = caterjax.simulate_batch_to_tol(model, p, 2.0, 4e-3, tol=tol, save_every=5)
    np.testing.assert_array_equal(traj.t, coarse.t)
    assert np.all(traj.err_est[traj.checks["tol"]] <= tol)
    assert np.any(traj.h < 4e-3) and np.any(traj.h == 4e-3)
    np.testing.assert_array_equal(traj.ok, np.asarray(coarse.ok) & traj.checks["tol"])


def test_next_level_asks_for_the_halvings_an_order_p_estimate_needs():
    from caterjax.solvers.tolerance import next_level

    err = np.array([2e-4, 4.1e-4, 1e-3, 2.3e-3, 1e-2, np.nan, np.inf])
    # order 2: the estimate falls 4x per halving, so 2e-4 needs 1, 4.1e-4 (> 4 tol) 2,
    # 1e-3 (log4 10 = 1.66) 2, 2.3e-3 3, 1e-2 (log4 100 = 3.3) 4; non-finite: one more
    got = next_level(np.zeros(7, int), err, 1e-4, 2, 6)
    assert got.tolist() == [1, 2, 2, 3, 4, 1, 1]
    # never beyond the last level, always at least one more than the current
    got = next_level(np.array([3, 1]), np.array([1.0, 1.0001e-4]), 1e-4, 2, 4)
    assert got.tolist() == [4, 2]
    assert next_level(np.zeros(1, int), np.array([8.1e-4]), 1e-4, 1, 6).tolist() == [4]


def test_padded_rows_are_powers_of_two_or_three_halves_of_one():
    from caterjax.solvers.tolerance import padded_rows

    sizes = [padded_rows(k, 1, 10**6) for k in range(1, 26)]
    assert sizes[:9] == [1, 2, 3, 4, 6, 6, 8, 8, 12]
    assert set(sizes) == {1, 2, 3, 4, 6, 8, 12, 16, 24, 32}
    assert all(s >= k and s <= 1.5 * k for k, s in enumerate(sizes, 1) if k > 1)
    assert padded_rows(1770, 1, 2000) == 2000  # capped at the first run's rows
    assert padded_rows(1100, 1, 2000) == 1536
    assert padded_rows(5, 4, 100) == 8 and padded_rows(9, 4, 100) == 12  # multiples


def test_refine_to_tol_jumps_to_the_level_each_design_needs():
    """A fake run whose estimate is c_i h^2: each design is re-run once, at its level."""
    from caterjax.solvers.tolerance import refine_to_tol

    c = np.array([1.0, 50.0, 300.0, 1e3, 3e3, 2e6])  # err at h = 1e-2: c * 1e-4
    calls = []

    def run(dt, rows, coarse):
        calls.append((dt, len(rows)))
        assert coarse is None  # every refinement skips a level: nothing to reuse
        err = c[rows] * dt**2
        return {"row": rows.astype(float)}, err, np.full(len(rows), dt), None

    result, err, h, met = refine_to_tol(run, 6, 1e-2, 1e-3, order=2, max_refinements=4)
    # at h = 1e-2 the estimates are 1e-4, 5e-3, 3e-2, 0.1, 0.3, 200 (tol 1e-3): they need
    # 0, 2, 3 and 4 halvings (c h^2 falls 4x per halving); the last two miss it at the
    # last level (3e3 * 6.25e-4^2 = 1.2e-3)
    np.testing.assert_array_equal(h, [1e-2, 2.5e-3, 1.25e-3, 6.25e-4, 6.25e-4, 6.25e-4])
    assert met.tolist() == [True] * 4 + [False] * 2
    np.testing.assert_array_equal(err, c * h**2)
    np.testing.assert_array_equal(result["row"], np.arange(6))
    # one run per level, none at the levels skipped, each padded to the first run's 6
    # rows (at most SMALLEST_RUN per device pad a run: test_a_small_refinement_...)
    assert calls == [(1e-2, 6), (2.5e-3, 6), (1.25e-3, 6), (6.25e-4, 6)]


def test_a_small_refinement_is_padded_to_the_smallest_run_a_large_one_is_not():
    """Re-runs of 3 and of 700 of 2,000 designs on 2 devices: the small one runs
    SMALLEST_RUN x 2 rows (so few sizes compile), the large one `padded_rows`'s 768,
    and only the designs' own rows enter the result."""
    from caterjax.solvers.tolerance import SMALLEST_RUN, padded_rows, refine_to_tol

    for k, want in ((3, 2 * SMALLEST_RUN), (700, padded_rows(700, 2, 2000))):
        assert want == (128 if k == 3 else 768)
        c = np.where(np.arange(2000) < k, 3.0, 1.0)  # err at 1e-2: c * 1e-4 (tol 2e-4)
        calls = []

        def run(dt, rows, coarse, c=c, calls=calls):
            calls.append((dt, len(rows)))
            err = c[rows] * dt**2
            return {"row": rows.astype(float)}, err, np.full(len(rows), dt), None

        result, err, h, met = refine_to_tol(run, 2000, 1e-2, 2e-4, order=2, multiple=2)
        assert calls == [(1e-2, 2000), (5e-3, want)]
        np.testing.assert_array_equal(result["row"], np.arange(2000))
        np.testing.assert_array_equal(h, np.where(np.arange(2000) < k, 5e-3, 1e-2))
        assert met.all()


def test_a_refinement_one_level_on_is_given_its_last_runs_samples():
    """A fake run whose estimate is c_i h^q_i and whose samples record (step, row): a
    re-run whose designs are all one level beyond their last run gets those runs'
    samples as coarse; one that holds a design skipping a level runs its own estimate
    (one program per level)."""
    from caterjax.solvers.tolerance import refine_to_tol

    # at h = 1e-2 (tol 1e-3) the estimates are 1e-4 (met); 3e-3, 3.5e-3 and 3.9e-3
    # (<= 4 tol: one halving); 6e-3 (two halvings). Row 1's falls as h, not h^2: 1.5e-3
    # at 5e-3 s, so it goes on to 2.5e-3 s with row 3, which skipped a level
    c = np.array([1.0, 0.3, 35.0, 60.0, 39.0])
    q = np.array([2, 1, 2, 2, 2])
    calls = []

    def run(dt, rows, coarse):
        calls.append((dt, rows.tolist(), None if coarse is None else coarse.tolist()))
        err = c[rows] * dt ** q[rows]
        samples = np.stack([np.full(len(rows), dt), rows.astype(float)], axis=1)
        return {"row": rows.astype(float)}, err, np.full(len(rows), dt), samples

    result, err, h, met = refine_to_tol(run, 5, 1e-2, 1e-3, order=2, max_refinements=4)
    assert met.all()
    np.testing.assert_array_equal(h, [1e-2, 2.5e-3, 5e-3, 2.5e-3, 5e-3])
    np.testing.assert_array_equal(result["row"], np.arange(5))
    assert calls == [
        (1e-2, [0, 1, 2, 3, 4], None),
        # rows 1, 2, 4 one level on, given their samples of the run at 1e-2 s (padded to
        # the first run's 5 rows, repeating the last)
        (5e-3, [1, 2, 4, 4, 4], [[1e-2, 1.0], [1e-2, 2.0]] + [[1e-2, 4.0]] * 3),
        (2.5e-3, [1, 3, 3, 3, 3], None),  # row 3 skipped 5e-3 s: no run at twice its step
    ]


@pytest.mark.compiled_as_users  # bitwise equal runs (tests/conftest.py)
def test_a_given_coarse_run_gives_the_estimate_of_running_it():
    """simulate_batch with `coarse` (the q of the same designs at twice the step, same
    sample times) gives the err_est its own run at twice the step gives, in float64
    (the same arithmetic, compiled in another program)."""
    p = CrawlParams().replace(
        k_E_hot=np.linspace(5, 20, 4), mu_off=np.linspace(0.05, 0.2, 4)
    )
    model = CrawlModel()
    coarse = caterjax.simulate_batch(model, p, 2.0, 4e-3, save_every=5)
    own = caterjax.simulate_batch(model, p, 2.0, 2e-3, save_every=10, estimate_error=True)
    given = caterjax.simulate_batch(
        model, p, 2.0, 2e-3, save_every=10, estimate_error=True, coarse=coarse.q
    )
    assert np.all(np.asarray(own.err_est) > 1e-6)
    np.testing.assert_allclose(given.err_est, own.err_est, rtol=1e-9, atol=0)
    np.testing.assert_array_equal(given.q, own.q)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"save_every": 5}, r"save_every = 5; allowed: coarse only with estimate_error"),
        ({"estimate_error": False}, r"estimate_error = False and save_every = 10"),
        (
            {"coarse": np.zeros((4, 11, 2))},
            r"coarse has shape \(4, 11, 2\); allowed: \(4, 101, 2\)",
        ),
    ],
)
def test_a_coarse_run_that_does_not_fit_is_refused(change, match):
    p = CrawlParams().replace(k_E_hot=np.linspace(5, 20, 4))
    args = {"save_every": 10, "estimate_error": True, "coarse": np.zeros((4, 101, 2))}
    with pytest.raises(InputError, match=match):
        caterjax.simulate_batch(CrawlModel(), p, 2.0, 2e-3, **{**args, **change})


# run in a process of its own with two CPU devices (the device count is fixed when JAX
# starts): the same designs on JAX's default device and split over both; prints the
# trajectories' fields that the test compares, as JSON
TWO_DEVICES = """
import json, jax, numpy as np
jax.config.update("jax_enable_x64", True)
import caterjax
k, mu = np.linspace(5, 20, 5), np.linspace(0.05, 0.2, 5)
p = caterjax.CrawlParams().replace(k_E_hot=k, mu_off=mu)
out = {{"devices": len(jax.local_devices())}}
for name, devices in (("one", None), ("two", jax.local_devices())):
    traj = caterjax.simulate_batch_to_tol(
        caterjax.CrawlModel(), p, 2.0, 4e-3, tol={tol!r}, save_every=5, devices=devices
    )
    fields = {{"q": traj.q, "h": traj.h, "err": traj.err_est}}
    out[name] = {{k: np.asarray(v).tolist() for k, v in fields.items()}}
print(json.dumps(out))
"""


def test_designs_split_over_two_devices_give_the_one_device_result():
    """5 designs (padded to 6 for 2 devices), some refined: the same steps, estimates
    and positions as on one device, to rounding (the programs are partitioned, not
    changed)."""
    p = CrawlParams().replace(
        k_E_hot=np.linspace(5, 20, 5), mu_off=np.linspace(0.05, 0.2, 5)
    )
    coarse = caterjax.simulate_batch(
        CrawlModel(), p, 2.0, 4e-3, save_every=5, estimate_error=True
    )
    tol = float(np.median(coarse.err_est))
    flags = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    done = subprocess.run(
        [sys.executable, "-c", TWO_DEVICES.format(tol=tol)],
        env=dict(os.environ, XLA_FLAGS=flags),  # conftest's flags kept
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["devices"] == 2
    one, two = out["one"], out["two"]
    h = np.array(two["h"])
    assert np.any(h < 4e-3) and np.any(h == 4e-3)  # refinement was exercised
    np.testing.assert_array_equal(h, one["h"])
    np.testing.assert_allclose(two["err"], one["err"], rtol=1e-9, atol=0)
    np.testing.assert_allclose(two["q"], one["q"], rtol=0, atol=1e-12)


@pytest.mark.parametrize("devices", [[], ["cpu:0"], 2, "cpu", "one device"])
def test_split_over_refuses_what_is_not_a_list_of_devices(devices):
    """Found 2026-12-25 (an API pass): devices=2 or one Device (not in a list) was a
    TypeError ('int' object is not iterable), and devices="cpu" was named as its
    letters (devices = ['c', 'p', 'u'])."""
    import jax

    from caterjax.solvers import split_over

    if devices == "one device":
        devices = jax.local_devices()[0]
    with pytest.raises(InputError, match=r"devices = .* is not allowed: give a non-empty"):
        split_over(devices)
    if isinstance(devices, str):
        with pytest.raises(InputError, match=r"^devices = 'cpu' is not allowed"):
            split_over(devices)


@pytest.mark.parametrize(
    "change, match",
    [
        (
            {"k_E_hot": np.full(3, 5.0), "mu_off": np.full(4, 0.1)},
            r"2 different design counts \(k_E_hot: 3; mu_off: 4\)",
        ),
        ({"max_refinements": -1}, r"max_refinements = -1 is not allowed: an integer >= 0"),
        ({"max_refinements": 100}, r"max_refinements = 100 .* would need 1\.27e\+32 steps"),
    ],
)
def test_bad_tolerance_runs_are_refused_before_running(change, match):
    """Found 2026-12-24: mismatched design counts ended in an IndexError, and any
    max_refinements was taken."""
    change = dict(change)
    kwargs = (
        {"max_refinements": change.pop("max_refinements")}
        if "max_refinements" in change
        else {}
    )
    p = CrawlParams().replace(**(change or {"k_E_hot": np.array([5.0, 10.0])}))
    with pytest.raises(InputError, match=match):
        caterjax.simulate_batch_to_tol(CrawlModel(), p, 0.1, 1e-3, tol=1e-4, **kwargs)


def test_simulate_batch_to_tol_takes_a_scheme_by_name():
    """Found 2026-12-24 (an API pass): scheme="exact_flow", which simulate and
    simulate_batch take, failed with AttributeError ('str' object has no attribute
    'order'); a name that is no scheme is now refused as theirs are."""
    params = CrawlParams(k_E_hot=np.array([5.0, 10.0]))
    by_name = caterjax.simulate_batch_to_tol(
        CrawlModel(), params, 0.3, tol=1e-4, scheme="exact_flow"
    )
    given = caterjax.simulate_batch_to_tol(
        CrawlModel(), params, 0.3, tol=1e-4, scheme=caterjax.ExactFlow()
    )
    np.testing.assert_array_equal(by_name.q, given.q)
    with pytest.raises(InputError, match="^scheme = 'rk4' is not allowed: choose one"):
        caterjax.simulate_batch_to_tol(CrawlModel(), params, 0.3, tol=1e-4, scheme="rk4")
