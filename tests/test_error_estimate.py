"""The step-doubling error estimate (Trajectory.err_est) bounds the true error.

On random designs across the documented ranges (docs/model.md "Numerics"), the
estimate of the final coordinates' error is compared with the error against the
independent scipy reference (tests/reference.py, ODEPACK's LSODA at rtol 1e-10, which
agrees with Radau to 6e-10 m, far below the errors compared): it must bound it on every
design. Short horizons keep the references to a fraction of a second each; each is
computed in the test run (once per process, shared by both schemes' tests), nothing is
stored.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest
import reference

import caterjax
from caterjax import CrawlModel, CrawlParams, LiftModel, LiftParams
from caterjax.solvers import SCHEMES


def crawl_designs(n, seed):
    rng = np.random.default_rng(seed)
    return {
        "k_E_hot": rng.uniform(5, 20, n),
        "k_C_hot": rng.uniform(5, 20, n),
        "delta_E": rng.uniform(0.05, 0.15, n),
        "mu_off": rng.uniform(0.05, 0.2, n),
    }


def crawl_thermal_designs(n, seed):
    """The thermal crawl's box: the supply, friction and phase length, and the
    expander's wire and both strokes (the prototype's 10 mm up to 5 cm). Hotter
    supplies (V up to 10 V with R_s 0.25 Ohm) take elements past 400 degC, which the
    run flags as not physical."""
    rng = np.random.default_rng(seed)
    return {
        "V": rng.uniform(8.0, 10.0, n),
        "R_s": rng.uniform(0.5, 2.0, n),
        "mu_off": rng.uniform(0.05, 0.2, n),
        "t_phase": rng.uniform(1.0, 2.0, n),
        "E_d": rng.uniform(0.75e-3, 2e-3, n),
        "delta_E": rng.uniform(0.01, 0.05, n),
        "delta_C": rng.uniform(-0.05, -0.01, n),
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


# References already computed in this process, by (model, horizon, parameters, sample
# times): each design's reference is shared by the tests of both schemes.
_REFERENCES: dict = {}


def _memo(key, compute):
    if key not in _REFERENCES:
        _REFERENCES[key] = compute()
    return _REFERENCES[key]


def _key(f: dict, t) -> tuple:
    return tuple((k, np.asarray(v).tobytes()) for k, v in sorted(f.items())), t.tobytes()


def crawl_final(as_floats, n_seg, t_end, thermal=False):
    """Function: (params, sample times) -> reference positions (samples, n_seg)."""

    def final(p, t):
        f = as_floats(p)
        if thermal:  # the elements start at ambient temperature
            rhs = reference.crawl_thermal_rhs(f, n_seg)
            y0 = np.r_[np.zeros(2 * n_seg), np.full(2 * (n_seg - 1), f["T_amb"])]
        else:
            rhs, y0 = reference.crawl_rhs_fast(f, n_seg), np.zeros(2 * n_seg)
        ref = lambda: reference.samples(rhs, y0, t)[:, :n_seg]  # noqa: E731
        return _memo(("crawl", thermal, n_seg, t_end, *_key(f, t)), ref)

    return final


def lift_final(as_floats, t_end, thermal):
    """Function: (params, sample times) -> reference angles (samples, 1)."""

    def final(p, t):
        f = as_floats(p)
        if thermal:
            rhs, y0 = reference.lift_thermal_rhs(f), [0.0, 0.0, f["T_amb"]]
        else:
            rhs, y0 = reference.lift_rhs(f), [0.0, 0.0]
        ref = lambda: reference.samples(rhs, y0, t)[:, :1]  # noqa: E731
        return _memo(("lift", thermal, t_end, *_key(f, t)), ref)

    return final


def bound_ratios(
    model, base, values, t_end, final, dtype, dt=None, scheme=None, flagged=()
):
    """(true error / estimate, true error, estimate) per design, one batched run with
    the estimate; the true error is the max over the coordinates and saved samples
    (every 20 ms) against the reference. Every run is ok but for the checks named in
    flagged (Trajectory.checks), which may flag some; their estimates are compared
    too."""
    dt = dt or model.default_dt
    traj = caterjax.simulate_batch(
        model,
        base.replace(**values),
        t_end,
        dt,
        save_every=round(0.02 / dt),
        dtype=dtype,
        estimate_error=True,
        scheme=scheme,
    )
    for check, passed in traj.checks.items():
        assert check in flagged or np.all(np.asarray(passed)), check
    q, t = np.asarray(traj.q, dtype=float), np.asarray(traj.t[0], dtype=float)
    true = []
    for i in range(len(q)):
        p = base.replace(**{k: float(v[i]) for k, v in values.items()})
        true.append(np.max(np.abs(q[i] - final(p, t))))
    true = np.array(true)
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
    "crawl, thermal, 2 segments": (
        CrawlModel(activation="thermal"), crawl_thermal_designs, 14, 6.0,
        lambda af: crawl_final(af, 2, 6.0, thermal=True),
    ),
    "crawl, thermal, 3 segments": (
        CrawlModel(n_segments=3, activation="thermal"), crawl_thermal_designs, 10, 6.0,
        lambda af: crawl_final(af, 3, 6.0, thermal=True),
    ),
}  # fmt: skip


def test_fast_crawl_reference_is_the_reference(as_floats):
    rng = np.random.default_rng(0)
    # the second: stops at +-3 cm, which links extended by ~0.1 m engage
    for params in (
        CrawlParams(k_E_hot=13.0, mu_off=0.17),
        CrawlParams(e_max=0.03, e_min=-0.03),
    ):
        for n in (2, 3):
            p = as_floats(params)
            fast, slow = reference.crawl_rhs_fast(p, n), reference.crawl_rhs(p, n)
            for _ in range(50):
                t, y = rng.uniform(0, 6), rng.normal(size=2 * n) * 0.05
                np.testing.assert_allclose(fast(t, y), slow(t, y), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("scheme", ["ars222", "exact_flow"])
@pytest.mark.parametrize("case", list(CASES))
def test_error_estimate_bounds_the_true_error(case, scheme, as_floats):
    """ars222 (the default) at the default steps: measured 2026-12-13, float64, 52
    designs in all: docs/model.md "Numerics", "Error estimate". exact_flow with the crawl
    at its step of 2e-3 s (the lift at its default): measured 2026-12-18, float64,
    true / estimate at most 0.18, 0.14, 0.10 and 0.47 for the four cases (medians
    0.09-0.12); on the 200 designs of the 6 s benchmark crawl (samples every 0.1 s) at
    most 0.25, 0.33 and 0.67 at 2e-3, 1e-3 and 5e-4 s (docs/model.md 8.6). The thermal
    crawl (6 s, measured 2026-12-24, float64): at most 0.22 and 0.21 (ars222) and 0.22
    and 0.29 (exact_flow), with 2 and 3 segments; on 40 more designs of each, docs/model.md
    8.5."""
    model, make, count, t_end, ref = CASES[case]
    seed = list(CASES).index(case) + 1
    flow = scheme == "exact_flow" and "crawl" in case
    ratio, true, est = bound_ratios(
        model,
        CrawlParams() if "crawl" in case else LiftParams(),
        make(count, seed),
        t_end,
        ref(as_floats),
        jnp.float64,
        dt=2e-3 if flow else None,
        scheme=SCHEMES[scheme],
        # The step check (a mode's growth bounded from the stiffest spring) flags the
        # thermal crawl's stiffer cold expanders (up to 3.5e3 N/m with the 2 mm wire)
        # over 6 s at these steps; the estimate is reported for them as for any run.
        flagged=("step",) if "thermal" in case and "crawl" in case else (),
    )
    print(
        f"{case}, {scheme}: true/estimate max {ratio.max():.3f}, median"
        f" {np.median(ratio):.3f}; true max {true.max():.2e}, estimate max {est.max():.2e}"
    )
    assert np.all(true <= est), f"not bounded on {np.sum(true > est)} designs: {ratio}"


@pytest.mark.parametrize(("thermal", "count", "t_end"), [(False, 14, 3.0), (True, 10, 8.0)])
def test_the_lift_estimate_holds_past_its_landing(thermal, count, t_end, as_floats):
    """Past the landing at phi = pi, an impact (the cases above stop before it), the
    estimate at the samples still bounds the error: the planar body's impacts needed
    a comparison at every step (docs/planar.md 8), the lift's do not. Measured
    2026-12-24 (seed 7, float64, the default step): true errors up to 5.8e-2 rad
    (instant) and 7.8e-3 rad (thermal), true / estimate at most 0.35 and 0.25."""
    model = LiftModel(activation="thermal" if thermal else "instant")
    ratio, true, est = bound_ratios(
        model,
        LiftParams(),
        lift_designs(count, 7, thermal),
        t_end,
        lift_final(as_floats, t_end, thermal),
        jnp.float64,
    )
    assert true.max() > 1e-3  # the landing's error is in the comparison
    assert np.all(true <= est), f"not bounded on {np.sum(true > est)} designs: {ratio}"


def test_a_tolerance_holds_on_six_second_crawls(as_floats):
    """The benchmark's case: 6 s crawls, 30 random designs, tol = 1e-4 m from a start
    step of 2e-3 s. Every design reported as meeting tol is within it of the reference
    at every saved sample, and its estimate bounds its error. Measured (2026-12-17,
    float64): 29 met, the worst true error 6.5e-5 m, true / estimate at most 0.80; one
    flagged after the 4 halvings allowed (2e-3 -> 1.25e-4 s); float32 the same. The
    horizon matters: on 200 such designs one estimate at a fixed 1e-3 s fell short of
    its error by a factor 1.06 (docs/model.md 8.5), which the 2-4 s cases above do not
    see; that design's estimate was far above any useful tol, so it was re-run."""
    designs = crawl_designs(30, 11)
    traj = caterjax.simulate_batch_to_tol(
        CrawlModel(), CrawlParams().replace(**designs), 6.0, 2e-3, tol=1e-4, save_every=50
    )
    final = crawl_final(as_floats, 2, 6.0)
    q, t = np.asarray(traj.q, dtype=float), np.asarray(traj.t[0], dtype=float)
    true = []
    for i in range(len(q)):
        p = CrawlParams().replace(**{k: float(v[i]) for k, v in designs.items()})
        true.append(np.max(np.abs(q[i] - final(p, t))))
    true = np.array(true)
    met = np.asarray(traj.checks["tol"])
    est = np.asarray(traj.err_est)
    assert met.sum() >= 25, f"only {met.sum()} of 30 met tol"
    assert np.all(true[met] <= 1e-4), true[met].max()
    assert np.all(true[met] <= est[met]), np.max(true[met] / est[met])
    assert np.all(np.asarray(traj.ok)[~met] == 0)  # a flagged design is not ok


# --- the tolerance: only the designs that need it are refined ---------------------------

TOL_SPEC = {
    "sweep": {"model": "crawl", "t_end": 2.0, "dt": 4e-3, "method": "random", "n": 6},
    "vary": {
        "k_E_hot": {"lower": 5.0, "upper": 20.0},
        "delta_E": {"lower": 0.05, "upper": 0.15},
    },
}


@pytest.mark.compiled_as_users  # bitwise equal runs (tests/conftest.py)
def test_sweep_tol_refines_only_the_designs_above_it(monkeypatch):
    import caterjax.design.sweep as sweep_module
    from caterjax.design.spec import parse_spec
    from caterjax.design.sweep import run_sweep

    real, built = sweep_module._program, []

    def recording(spec, model, devices):
        program = real(spec, model, devices)

        def run(varied, coarse, substeps):
            built.append((substeps, coarse is not None))
            return program(varied, coarse, substeps)

        return run

    monkeypatch.setattr(sweep_module, "_program", recording)

    plain = run_sweep(parse_spec(TOL_SPEC)).table
    est = plain["err_est"]
    assert np.all(np.isfinite(est)) and np.all(plain["tol_met"] == 1)
    assert np.all(plain["dt_used"] == 4e-3)
    tol = float(np.median(est))
    doc = {**TOL_SPEC, "sweep": {**TOL_SPEC["sweep"], "tol": tol}}
    table = run_sweep(parse_spec(doc)).table
    above = est > tol
    assert above.any() and not above.all()
    # designs within tol at dt are not re-run: the same row
    np.testing.assert_array_equal(table["dt_used"][~above], 4e-3)
    np.testing.assert_array_equal(table["err_est"][~above], est[~above])
    assert np.all(table["dt_used"][above] <= 2e-3)
    met = table["tol_met"] == 1
    assert np.all(table["err_est"][met] <= tol)
    assert np.all(table["ok"][~met] == 0)
    # a design refined by one level reuses its first run as the estimate's run at 2h:
    # the estimate its own run at 2h gives (the samples keep their 4 ms spacing)
    once = table["dt_used"] == 2e-3
    assert once.any()
    p = CrawlParams().replace(**{k: table[k][once] for k in ("k_E_hot", "delta_E")})
    own = caterjax.simulate_batch(
        CrawlModel(), p, 2.0, 2e-3, save_every=2, estimate_error=True
    ).err_est
    np.testing.assert_allclose(table["err_est"][once], own, rtol=1e-9, atol=0)
    # (dt 4e-3 s split in 2: the run at 2e-3 s)
    assert (2, True) in built and (2, False) not in built


@pytest.mark.compiled_as_users  # bitwise equal runs (tests/conftest.py)
def test_error_estimate_is_nan_unless_asked_and_costs_no_change_to_the_run():
    a = caterjax.simulate(CrawlModel(), CrawlParams(), 1.0)
    b = caterjax.simulate(CrawlModel(), CrawlParams(), 1.0, estimate_error=True)
    assert math.isnan(float(a.err_est)) and float(b.err_est) > 0
    np.testing.assert_array_equal(a.q, b.q)


def test_simulate_cli_tol_halves_the_step_and_reports(tmp_path):
    import json

    from caterjax.cli.main import main

    out = tmp_path / "run"
    args = ["simulate", "crawl", "--t-end", "2", "--dt", "4e-3", "--out", str(out)]
    assert main(args) == 0
    loose = json.loads((out / "summary.json").read_text())
    assert loose["err_est"] > 0 and loose["tol"] is None and loose["tol_met"]
    tol = loose["err_est"] / 2
    assert main([*args, "--tol", repr(tol)]) == 0
    tight = json.loads((out / "summary.json").read_text())
    assert tight["dt"] <= 2e-3 and tight["tol"] == tol
    assert tight["tol_met"] == (tight["err_est"] <= tol)
    assert main([*args, "--tol", "-1"]) == 2


def test_simulate_cli_tol_past_the_step_limit_is_said_not_refused(tmp_path, monkeypatch):
    """A halving the estimate asks for beyond the run limits ends the refinement with a
    note, the run at the last step allowed written and not ok; until 2026-12-25 the
    command refused it (exit 2) after the run before, naming a dt never given. Here the
    step limit is lowered to 3,000 so that the lift's 6 s at 5e-3 s (1,200 steps) runs
    and dt / 16 (19,200 steps) does not."""
    import json

    from caterjax.cli.main import main
    from caterjax.solvers import run_limits

    monkeypatch.setattr(run_limits, "MAX_STEPS", 3000)
    out = tmp_path / "run"
    assert main(["simulate", "lift", "--tol", "1e-12", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["dt"] == 5e-3 and not summary["tol_met"] and not summary["ok"]
    (note,) = [n for n in summary["notes"] if n.startswith("--tol")]
    assert "not met" in note and "dt = 0.0003125 s" in note and "3e+03 steps" in note


def test_simulate_cli_tol_missed_says_by_how_much(tmp_path, capsys):
    """Found 2026-12-25: a --tol missed at the smallest step read "the error estimate
    exceeds tol at the smallest step tried (err_est, dt_used)", a sweep row's columns;
    summary.json has no dt_used. It now gives the estimate, the tol and the step."""
    import json

    from caterjax.cli.main import main

    out = tmp_path / "run"
    args = ["simulate", "lift", "--t-end", "0.5", "--tol", "1e-300", "--out", str(out)]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["ok"] and summary["dt"] == 5e-3 / 16
    missed = (
        f"the error estimate {summary['err_est']:.3g} rad exceeds --tol 1e-300 at the"
        " smallest step tried, dt = 0.0003125 s"
    )
    assert summary["not_ok"] == [missed]
    assert f"warning: the run is not ok: {missed}\n" in capsys.readouterr().out
