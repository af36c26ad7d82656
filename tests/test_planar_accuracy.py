"""The planar body's accuracy and error estimate on random designs, instant and thermal.

On random designs of tests/planar_space.py's instant box (the one-cycle crawl-lift-roll
programme; k_E_hot, k_C_hot, delta_E, mu, F_mag, k_L_hot, m, t_phase and the lift's
duration phase_3 varied: its docstring has the box and why), at the default step, the
error against the independent reference (tests/planar_reference.py, LSODA at rtol
1e-10) must be within the run's err_est on every design, and within a bound. Each
reference is computed in the test run (memoised per process), nothing is stored.

In the thermal box the estimate compared at the saved samples only fell short of the
true error on 2 of 78 designs (1.11x and 1.46x, at a sample where the rolled segment
lands and the runs at h and 2h err alike); compared at every step of the run at twice
the step (Model.estimate_every_step) it bounds them: the second test checks those two
among random thermal designs (docs/planar.md section 8, `python
benchmarks/planar_accuracy.py`).
"""

from __future__ import annotations

import numpy as np
import planar_space

import caterjax

COUNT, SEED = 20, 1

# References already computed in this process, by (activation, design, sample times).
_REFERENCES: dict = {}


def _reference(activation, values, t):
    key = (activation, tuple(sorted(values.items())), t.tobytes())
    if key not in _REFERENCES:
        _REFERENCES[key] = planar_space.reference(activation, values, t)
    return _REFERENCES[key]


def _errors(activation, values, n):
    """(true error along the run (n,), final position error (n,) m, err_est (n,),
    checks) of n designs of `values` at the default step, against the reference."""
    model = planar_space.model(activation)
    base, _, t_end = planar_space.BOXES[activation]
    dt = model.default_dt
    traj = caterjax.simulate_batch(
        model,
        base.replace(**values),
        t_end,
        dt,
        save_every=round(planar_space.SAMPLE / dt),
        estimate_error=True,
    )
    q, t = np.asarray(traj.q, dtype=float), np.asarray(traj.t[0], dtype=float)
    err = np.stack(
        [
            np.abs(q[i] - _reference(activation, planar_space.design(values, i), t)[:, :6])
            for i in range(n)
        ]
    )
    checks = {k: np.asarray(v) for k, v in traj.checks.items()}
    est = np.asarray(traj.err_est, dtype=float)
    return err.max(axis=(1, 2)), err[:, -1, :4].max(axis=1), est, checks


def test_error_estimate_bounds_the_true_error_on_random_instant_designs():
    """Measured 2026-12-24 (float64, the default step 5e-4 s, 5.4 s, samples every
    20 ms; all 20 ok, 17 roll over): the worst error along the run (the
    largest over x, z, theta and the samples) 2.16e-4, the worst final position error
    1.54e-4 m (final angles within 1.3e-9 rad), true / err_est at most 0.12 (median
    0.031; compared at the samples only: 0.54 and 0.12); the bounds are 2-3x those. On
    40 other designs (benchmarks/planar_accuracy.py, seed 4): 1.06e-3 and 2.2e-4 m,
    ratio at most 0.33 (median 0.023), none unbounded."""
    true, final_x, est, checks = _errors(
        "instant", planar_space.designs("instant", COUNT, SEED), COUNT
    )
    # A lift phase that ends mid-roll switches the rolling segment's magnet on: it is
    # slammed onto the floor, and a corner can sink more than 5 mm (the run's "floor"
    # check; the reference does the same): not ok, but the same equations, so compared.
    assert all(np.all(v) for k, v in checks.items() if k != "floor")
    ratio = true / est
    print(
        f"true/estimate max {ratio.max():.3f}, median {np.median(ratio):.3f}; true max"
        f" {true.max():.2e}, final position max {final_x.max():.2e} m"
    )
    assert np.all(true <= est), f"not bounded on {np.sum(true > est)} designs: {ratio}"
    assert true.max() <= 5e-4, true.max()  # measured 2.16e-4
    assert final_x.max() <= 4e-4, final_x.max()  # m, measured 1.54e-4


def test_error_estimate_bounds_the_true_error_on_random_thermal_designs():
    """8 random designs of the thermal box (seed 2) and design 25 of 30 of the same
    seed: the two where the estimate at the saved samples only missed the true error
    (design 0 of these 8: 1.46x, mid-impact of a segment slammed down at 2.3 m/s;
    design 25 of 30: 1.11x, just after the rolled segment lands; docs/planar.md
    section 8). Measured 2026-12-24 (float64, the default step 5e-4 s, 9.5 s; all 9
    ok): the worst error along the run 4.98e-4, the worst final position error 1.15e-5
    m, true / err_est at most 0.146 (median 0.040; the two: 0.050 and 0.042, at the
    samples only they were 1.46 and 1.11: this test fails on that estimate); the
    bounds are 2-3.5x those."""
    values = planar_space.designs("thermal", 8, 2)
    extra = planar_space.designs("thermal", 30, 2)
    values = {k: np.append(v, extra[k][25]) for k, v in values.items()}
    true, final_x, est, checks = _errors("thermal", values, 9)
    ratio = true / est
    print(
        f"true/estimate max {ratio.max():.3f}, median {np.median(ratio):.3f}; true max"
        f" {true.max():.2e}, final position max {final_x.max():.2e} m; ratios of the"
        f" two: {ratio[0]:.3f}, {ratio[8]:.3f}"
    )
    assert all(np.all(v) for v in checks.values()), checks
    assert np.all(true <= est), f"not bounded on {np.sum(true > est)} designs: {ratio}"
    assert true.max() <= 1e-3, true.max()  # measured 4.98e-4
    assert final_x.max() <= 4e-5, final_x.max()  # m
