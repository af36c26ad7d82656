"""Real measured traces: missing values, jittered times, a fitted time offset, fitted
noise levels, robust losses for glitches, and simulate's trajectory.csv as a trace.

Every trace is synthetic: caterjax.simulate at a stated truth plus numpy noise."""

from __future__ import annotations

import json

import numpy as np
import pytest
from recipes import LIFT_RECIPE

import caterjax as cj
from caterjax.cli.main import main
from caterjax.inference.identify import identify
from caterjax.io.recipe import load_recipe

TRUE_M = 2.1  # N m, the instant lift's M_max behind every trace here
SIGMA = 0.01  # rad


def _truth(times, offset=0.0):
    """The instant lift's phi at data times (model time = data time - offset)."""
    traj = cj.simulate(cj.LiftModel(), cj.LiftParams(M_max=TRUE_M), 2.0)
    return np.interp(
        np.asarray(times) - offset, np.asarray(traj.t), np.asarray(traj.q[:, 0])
    )


def _write(tmp_path, times, phi, sigma=None, name="trace.csv"):
    lines = ["t [s],phi [rad]" + (",sigma_phi [rad]" if sigma is not None else "")]
    for t, y in zip(times, phi, strict=True):
        cell = "" if np.isnan(y) else repr(float(y))
        extra = "" if sigma is None else ("," if np.isnan(y) else f",{sigma!r}")
        lines.append(f"{float(t)!r},{cell}{extra}")
    (tmp_path / name).write_text("\n".join(lines) + "\n")


def _recipe(tmp_path, measurement, t_end=1.5, name="recipe.toml"):
    """The shared lift recipe (one start, no profiles) with `measurement` lines added to
    its trace measurement."""
    text = (
        LIFT_RECIPE.replace(
            "[free.M_max]", "[fit]\nstarts = 1\nprofile = false\n[free.M_max]"
        ).replace("t_end = 2.0", f"t_end = {t_end}")
        + measurement
        + "\n"
    )
    path = tmp_path / name
    path.write_text(text)
    return path


def _jittered(rng, n=61, t_end=1.5):
    step = t_end / (n - 1)
    t = np.arange(n) * step + rng.uniform(-0.3, 0.3, n) * step
    t[0] = 0.0
    return np.minimum(t, t_end)


def _fit(path):
    problem, settings, _ = load_recipe(path)
    import dataclasses

    return problem, identify(problem, dataclasses.replace(settings, progress=False))


def test_time_offset_is_fitted_on_jittered_times(tmp_path):
    """The data end at 1.2 s (model time 0.9 s), before the lift meets the floor at
    phi = pi (about 1.0 s): there the loss varies steeply with M_max at the default
    step (adjacent M_max 5e-4 N m apart differ by up to 0.014 rad after the impact),
    and which local minimum a fit reaches turned on rounding (2026-12-22: the same
    data to 1.5 s gave 0.2985 or 0.3059 s, loss 25.4 or 21.4, after an exactly
    rounding change of the bounds transform)."""
    rng = np.random.default_rng(5)
    times = _jittered(rng, t_end=1.2)
    assert np.all(np.diff(times) > 0) and np.ptp(np.diff(times)) > 0.005  # irregular
    phi = _truth(times, offset=0.3) + SIGMA * rng.normal(size=times.size)
    _write(tmp_path, times, phi, SIGMA)
    path = _recipe(
        tmp_path, "time_offset = { init = 0.0, lower = -0.5, upper = 0.5 }", t_end=2.0
    )
    problem, result = _fit(path)
    assert problem.names == ("M_max", "time_offset.e")
    for name, truth in (("time_offset.e", 0.3), ("M_max", TRUE_M)):
        se = result.stderr[name]
        assert se is not None and se > 0
        assert abs(result.params[name] - truth) < 2 * se, (name, result.params[name], se)
    assert result.identifiability.covariance.shape == (2, 2)


def test_the_offsets_jacobian_is_the_models_rate(tmp_path):
    """d residual / d offset = -omega(t - offset) / sigma. The model was read at the
    moved times by linear interpolation, whose slope in the offset is the secant of the
    step around each time, discontinuous at every step: at the 5 ms step up to 0.63 %
    of the largest value off a run at a tenth of the step; now 0.013 % (central
    differences would see the same function; the rate is the independent value)."""
    rng = np.random.default_rng(6)
    times = _jittered(rng, t_end=1.2)
    _write(tmp_path, times, _truth(times, offset=0.3), SIGMA)
    path = _recipe(
        tmp_path, "time_offset = { init = 0.0, lower = -0.5, upper = 0.5 }", t_end=2.0
    )
    problem, _, _ = load_recipe(path)
    assert problem.unit("time_offset.e") == "s" and problem.unit("M_max") == "N m"
    offset = 0.3
    _, J = problem.jacobian(np.array([TRUE_M, offset]))
    fine = cj.simulate(cj.LiftModel(), cj.LiftParams(M_max=TRUE_M), 2.0, dt=5e-4)
    model_t = times - offset
    omega = np.interp(model_t, np.asarray(fine.t), np.asarray(fine.v[:, 0]))
    expected = np.where(model_t > 0, -omega / SIGMA, 0.0)
    scale = np.max(np.abs(expected))
    np.testing.assert_allclose(np.asarray(J)[:, 1], expected, rtol=0, atol=2e-3 * scale)


def test_time_offset_needs_a_long_enough_run(tmp_path):
    times = np.linspace(0, 1.5, 16)
    _write(tmp_path, times, _truth(times), SIGMA)
    path = _recipe(tmp_path, "time_offset = { lower = -0.5, upper = 0.5 }", t_end=1.5)
    with pytest.raises(cj.InputError, match="time_offset.lower"):
        load_recipe(path)


def test_sigma_fit_recovers_the_noise_and_missing_cells_are_skipped(tmp_path, capsys):
    rng = np.random.default_rng(7)
    times = np.linspace(0, 1.5, 121)
    true_sigma = 0.02
    phi = _truth(times) + true_sigma * rng.normal(size=times.size)
    gone = rng.choice(np.arange(1, 120), 9, replace=False)
    phi[gone] = np.nan
    _write(tmp_path, times, phi)  # no sigma column: sigma = "fit"
    path = _recipe(tmp_path, 'sigma = "fit"')
    out = tmp_path / "out"
    assert main(["fit", str(path), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    doc = json.loads((out / "result.json").read_text())
    noise = doc["noise_sigma"]["sigma_phi.e"]
    assert noise["n"] == 112 and doc["n_data"] == 112 and doc["missing"] == 9
    assert abs(noise["value"] - true_sigma) < 2 * noise["stderr"]
    assert noise["stderr"] == pytest.approx(noise["value"] / np.sqrt(2 * 112))
    assert abs(doc["params"]["M_max"] - TRUE_M) < 2 * doc["stderr"]["M_max"]
    assert doc["chi2"] == pytest.approx(112, rel=1e-6)  # sigma at its ML value
    assert "9 missing value(s)" in text and "sigma_phi.e" in text
    assert len(doc["residuals"][0]["data"]) == 112
    # the step's error, in the fitted sigma (inference.numerical_error)
    step = doc["numerics"]["experiments"]["e"]
    assert step["dt"] == 5e-3 and step["unit"] == "rad" and step["tol"] is None
    assert step["tol_met"] and step["err_est"] > 0 and step["largest_z_change"] >= 0
    assert set(doc["numerics"]["bias_se"]) == {"M_max"} and "step error" in text


def test_huber_removes_glitches_that_bias_least_squares(tmp_path, capsys):
    rng = np.random.default_rng(11)
    times = np.linspace(0, 1.5, 101)
    phi = _truth(times) + SIGMA * rng.normal(size=times.size)
    glitch = rng.choice(np.arange(30, 101), 5, replace=False)  # 5 %, on the rise
    phi[glitch] -= 0.5  # 50 sigma each, all one way
    _write(tmp_path, times, phi, SIGMA)
    _, plain = _fit(_recipe(tmp_path, "", name="plain.toml"))
    se = plain.stderr["M_max"]
    assert abs(plain.params["M_max"] - TRUE_M) > 2 * se
    path = _recipe(tmp_path, 'loss = "huber"', name="huber.toml")
    out = tmp_path / "out"
    assert main(["fit", str(path), "--out", str(out)]) == 0
    doc = json.loads((out / "result.json").read_text())
    assert abs(doc["params"]["M_max"] - TRUE_M) < 2 * doc["stderr"]["M_max"]
    flagged = sorted(round(d["time"], 6) for d in doc["downweighted"])
    assert set(np.round(times[glitch], 6)) <= set(flagged)
    assert len(flagged) <= len(glitch) + 3  # a few ordinary points at most
    assert "down-weighted by the robust loss" in capsys.readouterr().out


def test_student_t_also_resists_glitches(tmp_path):
    rng = np.random.default_rng(11)
    times = np.linspace(0, 1.5, 101)
    phi = _truth(times) + SIGMA * rng.normal(size=times.size)
    glitch = rng.choice(np.arange(30, 101), 5, replace=False)
    phi[glitch] -= 0.5
    _write(tmp_path, times, phi, SIGMA)
    # redescending: far from the optimum every point looks like an outlier, so a
    # student_t fit starts near a solution (here: as a huber fit would end)
    path = _recipe(tmp_path, 'loss = "student_t"\nnu = 4.0')
    path.write_text(path.read_text().replace("init = 1.9", "init = 2.08"))
    _, result = _fit(path)
    assert abs(result.params["M_max"] - TRUE_M) < 2 * result.stderr["M_max"]
    assert len(result.downweighted) >= len(glitch)


@pytest.mark.parametrize(
    ("measurement", "words"),
    [
        ('loss = "cauchy"', ["loss", "'cauchy'", "huber"]),
        ('loss = "huber"\nhuber_k = -1.0', ["huber_k", "> 0"]),
        ("nu = 3.0", ["nu", "student_t"]),
        ('sigma = "fitt"', ["sigma", "'fitt'", '"fit"']),
        ("time_offset = { init = 2.0, lower = -0.5, upper = 0.5 }", ["strictly between"]),
        ("time_offset = { lower = -0.5 }", ["upper"]),
    ],
)
def test_bad_trace_options_exit_2(tmp_path, capsys, measurement, words):
    times = np.linspace(0, 1.5, 16)
    _write(tmp_path, times, _truth(times), SIGMA)
    path = _recipe(tmp_path, measurement, t_end=2.0)
    out = tmp_path / "out"
    assert main(["fit", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    for word in words:
        assert word in err, err
    assert not out.exists()


def test_simulate_trajectory_is_a_trace_file(tmp_path):
    run = tmp_path / "run"
    argv = ["simulate", "lift", "--set", f"M_max={TRUE_M}", "--t-end", "1.5"]
    assert main([*argv, "--out", str(run)]) == 0
    recipe = tmp_path / "rt.toml"
    recipe.write_text(
        _recipe(tmp_path, "sigma = 0.01")
        .read_text()
        .replace("trace.csv", "run/trajectory.csv")
    )
    problem, result = _fit(recipe)
    assert result.params["M_max"] == pytest.approx(TRUE_M, rel=1e-6)
    assert len(problem.measurements[0].times) == 301
