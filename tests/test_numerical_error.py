"""The step's error of a fit (inference.numerical_error) and the experiments' tol."""

import dataclasses
import json

import numpy as np
import pytest
from recipes import LIFT_RECIPE

import caterjax as cj
from caterjax.cli.main import main
from caterjax.inference.identify import identify
from caterjax.inference.measurements import Experiment, PointValue, TraceMeasurement
from caterjax.inference.numerical_error import halved
from caterjax.inference.problem import Problem
from caterjax.io.recipe import load_recipe
from caterjax.optim.bounds import FreeParameter
from caterjax.optim.engine import Settings

T_END = 1.0  # s: the lift is still rising (phi 2.9 rad), so the run converges at order 2
TRUTH = {"M_max": 2.1, "b_r": 0.05}
SIGMA = 2e-3  # rad
FREE = (FreeParameter("M_max", 1.9, 1.6, 5.0), FreeParameter("b_r", 0.033, 0.0))
ONE = Settings(starts=1, profile=False, progress=False)


@pytest.fixture(scope="module")
def trace():
    """phi every 0.05 s from a run at 5e-3 / 64 s, with seeded noise of SIGMA."""
    ref = cj.simulate(
        cj.LiftModel(), cj.LiftParams(**TRUTH), T_END, 5e-3 / 64, save_every=640
    )
    times = np.asarray(ref.t)
    noise = SIGMA * np.random.default_rng(3).normal(size=times.size)
    data = np.asarray(ref.q[:, 0]) + noise
    return TraceMeasurement("lift", "phi", times, data, np.full(times.size, SIGMA), "phi")


def _fit(trace, dt, tol=None, extra=()):
    exp = Experiment("lift", cj.LiftModel(), cj.LiftParams(), T_END, dt, tol=tol)
    experiments = (exp, *(e for e, _ in extra))
    measurements = (trace, *(m for _, m in extra))
    return identify(Problem(experiments, measurements, FREE), ONE)


def test_halved_runs_exactly_twice_the_steps():
    exp = Experiment("lift", cj.LiftModel(), cj.LiftParams(), 1.0, 3e-3)  # 334 steps
    assert halved(exp).steps == 2 * exp.steps == 668


def test_the_estimated_bias_is_the_shift_of_the_fit_at_a_fine_step(trace):
    """At 1e-2 s the step biases both parameters by about half a standard error; the
    estimate (one half-step run and a Gauss-Newton step) must give the shift of the fit
    redone at 1e-2 / 32 s within 10 % (measured 2 %; the fine fit's own bias, 1/1024 of
    the coarse one's, is below it)."""
    coarse, fine = _fit(trace, 1e-2), _fit(trace, 1e-2 / 32)
    for name in coarse.params:
        shift = coarse.params[name] - fine.params[name]
        assert abs(coarse.numerics.bias_se[name]) > 0.3, name  # a bias worth stating
        assert coarse.numerics.bias[name] == pytest.approx(shift, rel=0.1), name
    row = coarse.numerics.experiments[0]
    assert row.dt == 1e-2 and row.unit == "rad" and row.tol is None and row.met
    # its predictions move by sigmas: the largest normalised change, read off directly
    assert 0.3 < row.largest_z < 3 and row.worst == "phi"


def test_a_parameter_the_data_do_not_see_leaves_the_others_bias_estimated(trace):
    """t_heat (the heater's end, 10 s) does not touch a 1 s lift: it is not
    identifiable, and has no bias; M_max and b_r keep theirs, the same as in the fit
    without it (its NaN covariance column once made every bias NaN, printed as "not
    identifiable" for all three)."""
    exp = Experiment("lift", cj.LiftModel(), cj.LiftParams(), T_END, 1e-2)
    free = (*FREE, FreeParameter("t_heat", 10.0, 5.0, 20.0))
    result = identify(Problem((exp,), (trace,), free), ONE)
    assert result.stderr["t_heat"] is None or not np.isfinite(result.stderr["t_heat"])
    assert np.isnan(result.numerics.bias["t_heat"])
    assert np.isnan(result.numerics.bias_se["t_heat"])
    alone = _fit(trace, 1e-2)
    for name in alone.params:
        assert abs(result.numerics.bias_se[name]) > 0.3, name
        assert result.numerics.bias[name] == pytest.approx(
            alone.numerics.bias[name], rel=1e-3
        ), name


def test_an_experiment_with_a_tol_is_refitted_at_the_step_that_meets_it(trace):
    """tol = 2e-4 rad: err_est at 1e-2 s is 3.8e-3 rad, so the step is divided (16x:
    next_level asks for 8x, whose 2.7e-4 is still above) and the fit redone; the other
    experiment, without a tol, keeps its step."""
    point = Experiment("short", cj.LiftModel(), cj.LiftParams(), 0.6, 1e-2)
    value = PointValue("short", "phi", 0.6, 0.6, 0.05, "phi at 0.6 s")
    result = _fit(trace, 1e-2, tol=2e-4, extra=((point, value),))
    lift, short = result.numerics.experiments
    assert lift.dt == pytest.approx(1e-2 / 16, rel=1e-12)
    assert lift.err_est <= 2e-4 and lift.met and result.numerics.met
    assert short.dt == 1e-2 and short.tol is None
    assert [e.dt for e in result.problem.experiments] == [lift.dt, 1e-2]
    # the refined fit is the fine one: its bias is below a hundredth of a standard error
    assert all(abs(r) < 0.01 for r in result.numerics.bias_se.values())
    # the two refits (8x, then 16x), each recorded with why; the result's convergence
    # is the last one's
    first, last = result.refits
    assert first["reason"].startswith("tol: experiment lift: err_est 0.0037")
    assert first["reason"].endswith("above tol 0.0002, dt 0.00125 s")
    assert last["reason"].endswith("above tol 0.0002, dt 0.000625 s")
    assert last["status"] == "converged" and result.converged


def test_a_refit_that_does_not_converge_makes_the_fit_not_converged(trace, monkeypatch):
    """The multi-start search converges at 1e-2 s; the refit at the tol's step is
    cut to one iteration (its settings' max_iter), so the result is that refit's and
    is not converged, whatever the first search found."""
    from caterjax.inference import identify as module

    search, calls = module._fit, []

    def capped(problem, settings):
        if calls:  # every search after the first is a refit
            settings = dataclasses.replace(settings, max_iter=1)
        calls.append(settings)
        return search(problem, settings)

    monkeypatch.setattr(module, "_fit", capped)
    result = _fit(trace, 1e-2, tol=2e-4)
    assert result.starts[0]["status"] == "converged"
    assert result.refits and result.refits[-1]["iterations"] == 1
    assert result.refits[-1]["status"] == "max_iter" and not result.converged


def test_a_tol_no_halving_meets_is_reported_not_met(trace):
    result = _fit(trace, 1e-2, tol=1e-12)
    row = result.numerics.experiments[0]
    assert row.dt == pytest.approx(1e-2 / 16, rel=1e-12)  # MAX_REFINEMENTS halvings
    assert not row.met and not result.numerics.met and row.err_est > 1e-12


def test_past_the_lift_landing_the_step_is_flagged_and_a_tol_removes_its_bias(
    tmp_path, capsys
):
    """Data to 1.5 s with a time offset of 0.3 s: the lift meets the floor at phi = pi
    inside the data, which the default 5e-3 s does not resolve (docs/model.md 8.4). At
    the default step the report flags the step (err_est 0.12 rad; a bias of 0.44-0.63
    s.e. in both parameters, measured in two roundings of the same fit). Across the
    unresolved impact the estimate is a flag, not the shift: the coarse fit lay -1.0 and
    -0.13 s.e. (M_max) from the fit at 3.125e-4 s in those roundings, where the estimated
    bias said +0.26 and +0.52. With tol = 1e-3 rad the fit is refined to 3.125e-4 s
    and lands on the fine fit (measured within 0.01 s.e.)."""
    ref = cj.simulate(cj.LiftModel(), cj.LiftParams(M_max=2.1), 2.0, 5e-3 / 64)
    rng = np.random.default_rng(5)
    t = np.minimum(np.arange(61) * 0.025 + rng.uniform(-0.3, 0.3, 61) * 0.025, 1.5)
    t[0] = 0.0
    phi = np.interp(t - 0.3, np.asarray(ref.t), np.asarray(ref.q[:, 0]))
    phi += 0.01 * rng.normal(size=t.size)
    rows = "".join(f"{float(a)!r},{float(b)!r},0.01\n" for a, b in zip(t, phi, strict=True))
    (tmp_path / "trace.csv").write_text("t [s],phi [rad],sigma_phi [rad]\n" + rows)
    results = {}
    for extra in ("", "tol = 1e-3", "dt = 3.125e-4"):
        text = LIFT_RECIPE.replace(
            "[free.M_max]", "[fit]\nstarts = 1\nprofile = false\n[free.M_max]"
        ).replace("t_end = 2.0", "t_end = 2.0\n" + extra)
        path = tmp_path / "r.toml"
        path.write_text(text + "time_offset = { init = 0.0, lower = -0.5, upper = 0.5 }\n")
        if extra.startswith("tol"):  # as a user runs it
            out = tmp_path / "out"
            assert main(["fit", str(path), "--out", str(out)]) == 0
            results[extra] = json.loads((out / "result.json").read_text())
            continue
        problem, settings, _ = load_recipe(path)
        results[extra] = identify(problem, dataclasses.replace(settings, progress=False))
    coarse, refined, fine = results.values()
    assert coarse.numerics.experiments[0].err_est > 1e-2  # flagged
    assert all(abs(r) > 0.2 for r in coarse.numerics.bias_se.values())
    step = refined["numerics"]["experiments"]["e"]
    assert step["dt"] == pytest.approx(3.125e-4, rel=1e-12) and step["tol_met"]
    assert refined["experiments"]["e"]["dt"] == step["dt"]
    for name, se in fine.stderr.items():
        assert abs(refined["params"][name] - fine.params[name]) < 0.05 * se, name
    # the refits that took it there, each with its reason; converged is the last one's
    reasons = [r["reason"] for r in refined["refits"]]
    assert reasons and all(r.startswith("tol: experiment e: err_est ") for r in reasons)
    assert reasons[-1].endswith("dt 0.0003125 s") and refined["converged"]
    assert f"{len(reasons)} refit(s) from the best start" in capsys.readouterr().out
