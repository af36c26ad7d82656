"""The step-doubling error estimate (Trajectory.err_est) bounds the true error.

On random designs across the documented ranges (docs/model.md "Numerics"), the
estimate of the final coordinates' error is compared with the error against the
independent scipy Radau reference (tests/reference.py, rtol 1e-10): it must bound it
on every design. Short horizons keep the references to about a second each; nothing
is precomputed.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest
import reference

import caterjax
from caterjax import CrawlModel, CrawlParams, LiftModel, LiftParams

G = 9.81


def crawl_designs(n, seed):
    rng = np.random.default_rng(seed)
    return {
        "k_E_hot": rng.uniform(5, 20, n),
        "k_C_hot": rng.uniform(5, 20, n),
        "delta_E": rng.uniform(0.05, 0.15, n),
        "mu_off": rng.uniform(0.05, 0.2, n),
    }


def lift_designs(n, seed, thermal):
    rng = np.random.default_rng(seed)
    if thermal:
        return {
            "M_max": rng.uniform(1.5, 2.5, n),
            "V": rng.uniform(8.0, 10.0, n),
            "R_s": rng.uniform(1.0, 2.0, n),
        }
    return {"M_max": rng.uniform(1.5, 2.5, n), "t_heat": rng.uniform(0.6, 1.2, n)}


def _expit(z):
    if z >= 0:
        return 1.0 / (1.0 + math.exp(-z))
    e = math.exp(z)
    return e / (1.0 + e)


def _sp(z):
    return max(z, 0.0) + math.log1p(math.exp(-abs(z)))


def fast_crawl_rhs(p: dict, n: int):
    """reference.crawl_rhs (the same equations) on Python floats: about 10x faster,
    which the many Radau references here need; checked equal to it below."""
    T, w = p["t_phase"], p["w"]
    period = n * T
    m = np.broadcast_to(np.asarray(p["m"], float), (n,)).tolist()
    kEc, kEh, kCc, kCh = p["k_E_cold"], p["k_E_hot"], p["k_C_cold"], p["k_C_hot"]
    dE, dC, b, v_s = p["delta_E"], p["delta_C"], p["b"], p["v_s"]
    k_s, c_s, s_s, e_min, e_max = p["k_s"], p["c_s"], p["s_s"], p["e_min"], p["e_max"]
    mu_off, mu_on = p["mu_off"], p["mu_on"]

    def box(tau, t_on, t_off):
        return sum(
            _expit((tau + k * period - t_on) / w) - _expit((tau + k * period - t_off) / w)
            for k in (-1, 0, 1)
        )

    def rhs(t, y):
        x, v = y[:n].tolist(), y[n:].tolist()
        tau = t % period
        win = [box(tau, k * T, (k + 1) * T) for k in range(n)]
        total = sum(win)
        F = []
        for k in range(n - 1):
            a_E, a_C = win[k], win[k + 1]
            e, de = x[k] - x[k + 1], v[k] - v[k + 1]
            lo, hi = (e_min - e) / s_s, (e - e_max) / s_s
            stop = k_s * s_s * (_sp(lo) - _sp(hi)) - c_s * de * (_expit(lo) + _expit(hi))
            F.append(
                -(kEc + a_E * (kEh - kEc)) * (e - a_E * dE)
                - (kCc + a_C * (kCh - kCc)) * (e - a_C * dC)
                - b * de
                + stop
            )
        acc = []
        for i in range(n):
            mu = mu_off + (mu_on - mu_off) * (total - win[i])
            net = (F[i] if i < n - 1 else 0.0) - (F[i - 1] if i > 0 else 0.0)
            acc.append((net - mu * m[i] * G * math.tanh(v[i] / v_s)) / m[i])
        return np.array(v + acc)

    return rhs


def crawl_final(as_floats, n_seg, t_end):
    def final(p):
        rhs = fast_crawl_rhs(as_floats(p), n_seg)
        return reference.radau(rhs, np.zeros(2 * n_seg), t_end).y[:n_seg, -1]

    return final


def lift_final(as_floats, t_end, thermal):
    def final(p):
        f = as_floats(p)
        if thermal:
            rhs, y0 = reference.lift_thermal_rhs(f), [0.0, 0.0, f["T_amb"]]
        else:
            rhs, y0 = reference.lift_rhs(f), [0.0, 0.0]
        return reference.radau(rhs, y0, t_end).y[:1, -1]

    return final


def bound_ratios(model, base, values, t_end, final, dtype, dt=None):
    """(true error / estimate, true error, estimate) of the final coordinates, per
    design, one batched run with the estimate."""
    traj = caterjax.simulate_batch(
        model,
        base.replace(**values),
        t_end,
        dt,
        save_every=10,
        dtype=dtype,
        estimate_error=True,
    )
    assert np.all(np.asarray(traj.ok))
    q = np.asarray(traj.q[:, -1, :], dtype=float)
    n = len(q)
    refs = [
        final(base.replace(**{k: float(v[i]) for k, v in values.items()})) for i in range(n)
    ]
    true = np.array([np.max(np.abs(q[i] - refs[i])) for i in range(n)])
    est = np.asarray(traj.err_est, dtype=float)
    return true / est, true, est


# name: (model, designs(n, seed), count, horizon (s), reference(as_floats))
CASES = {
    "crawl, 2 segments": (
        CrawlModel(), lambda n, s: crawl_designs(n, s), 18, 2.0,
        lambda af: crawl_final(af, 2, 2.0),
    ),
    "crawl, 3 segments": (
        CrawlModel(n_segments=3), lambda n, s: crawl_designs(n, s), 10, 3.0,
        lambda af: crawl_final(af, 3, 3.0),
    ),
    "lift, instant": (
        LiftModel(), lambda n, s: lift_designs(n, s, False), 14, 1.0,
        lambda af: lift_final(af, 1.0, False),
    ),
    "lift, thermal": (
        LiftModel(activation="thermal"), lambda n, s: lift_designs(n, s, True), 10, 4.4,
        lambda af: lift_final(af, 4.4, True),
    ),
}  # fmt: skip


def test_fast_crawl_reference_is_the_reference(as_floats):
    rng = np.random.default_rng(0)
    for n in (2, 3):
        p = as_floats(CrawlParams(k_E_hot=13.0, mu_off=0.17))
        fast, slow = fast_crawl_rhs(p, n), reference.crawl_rhs(p, n)
        for _ in range(50):
            t, y = rng.uniform(0, 6), rng.normal(size=2 * n) * 0.05
            np.testing.assert_allclose(fast(t, y), slow(t, y), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("case", list(CASES))
def test_error_estimate_bounds_the_true_error(case, as_floats):
    """Measured (2026-12-13, float64, default steps, 52 designs in all): docs/model.md
    "Numerics", "Error estimate"."""
    model, make, count, t_end, ref = CASES[case]
    seed = list(CASES).index(case) + 1
    ratio, true, est = bound_ratios(
        model,
        CrawlParams() if "crawl" in case else LiftParams(),
        make(count, seed),
        t_end,
        ref(as_floats),
        jnp.float64,
    )
    print(
        f"{case}: true/estimate max {ratio.max():.3f}, median {np.median(ratio):.3f};"
        f" true max {true.max():.2e}, estimate max {est.max():.2e}"
    )
    assert np.all(true <= est), f"not bounded on {np.sum(true > est)} designs: {ratio}"
