"""`caterjax compare` (AIC/BIC of two recipes on the same data) and `caterjax predict`
(a fit's prediction with a band from its parameter uncertainty)."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

import caterjax as cj
from caterjax.cli.main import main
from caterjax.models.lift import lift_params

ROOT = Path(__file__).resolve().parents[1]
TRACE = ROOT / "data" / "traces" / "synthetic_lift_thermal.csv"


def _thermal_recipes(tmp_path):
    """The shipped synthetic thermal-lift recipe (one start) and an instant copy."""
    text = (ROOT / "fit" / "synthetic_lift_thermal.toml").read_text()
    text = text.replace("../data/traces/synthetic_lift_thermal.csv", str(TRACE))
    text = text.replace("starts = 4", "starts = 1\nprofile = false")
    text = text.replace("screen = 256\n", "")  # (screening needs >= 2 starts)
    thermal = tmp_path / "thermal.toml"
    thermal.write_text(text)
    head, rest = text.split("[free.R_s]")
    rest = rest.split("[free.M_max]")[1]
    instant = head + "[free.M_max]" + rest
    instant = instant.replace(
        'preset = "prototype"', 'preset = "prototype"\nactivation = "instant"'
    )
    (tmp_path / "instant.toml").write_text(instant)
    return thermal, tmp_path / "instant.toml"


def test_compare_prefers_the_thermal_model_on_a_thermal_trace(tmp_path, capsys):
    thermal, instant = _thermal_recipes(tmp_path)
    out = tmp_path / "cmp"
    assert main(["compare", str(instant), str(thermal), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    doc = json.loads((out / "compare.json").read_text())
    a, b = doc["a"], doc["b"]
    assert a["n"] == b["n"] == 61 and (a["k"], b["k"]) == (1, 2)
    # D = chi^2 + sum 2 ln sigma over the trace's points (its sigma_phi column)
    sigma = cj.load_trace(TRACE).sigma["phi"]
    term = float(np.sum(2 * np.log(sigma[np.isfinite(sigma)])))
    assert a["aic"] == pytest.approx(a["chi2"] + term + 2)
    assert b["bic"] == pytest.approx(b["chi2"] + term + 2 * np.log(61))
    assert doc["delta_aic"] == pytest.approx(b["aic"] - a["aic"])
    assert doc["delta_aic"] < -2 and doc["preferred"] == "b"
    # the file says what D is: the sigma term is in it (the note said it was dropped)
    assert "D = chi^2 + sum 2 ln sigma_k over the points" in doc["note"]
    assert "sigmas is dropped" not in doc["note"]
    assert "the data prefer B" in text and "AIC" in text
    # the values each fit's numbers are at, in their units (found 2026-12-25: compare
    # printed none)
    lines = text.splitlines()
    shown = lines[lines.index("A fitted:") : lines.index("A fitted:") + 5]
    assert shown == [
        "A fitted:",
        f"    M_max = {a['params']['M_max']:.6g} +- {a['stderr']['M_max']:.3g} N m",
        "B fitted:",
        f"    R_s = {b['params']['R_s']:.6g} +- {b['stderr']['R_s']:.3g} Ohm",
        f"    M_max = {b['params']['M_max']:.6g} +- {b['stderr']['M_max']:.3g} N m",
    ]
    assert b["units"] == {"R_s": "Ohm", "M_max": "N m"} and a["units"] == {"M_max": "N m"}


def test_compare_counts_the_sigmas_two_recipes_state(tmp_path):
    """The same model and data, sigma 0.02 rad against 0.024 (1.2x): the same optimum,
    chi^2 1.44x smaller, and the likelihood's 2 n ln 1.2 in dAIC (found 2026-12-24: it
    was left out, which holds only for equal sigmas)."""
    _, instant = _thermal_recipes(tmp_path)
    text = instant.read_text().replace(
        'columns = ["phi"]', 'columns = ["phi"]\nsigma = 0.02'
    )
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text(text)
    b.write_text(text.replace("sigma = 0.02", "sigma = 0.024"))
    out = tmp_path / "cmp"
    assert main(["compare", str(a), str(b), "--out", str(out)]) == 0
    doc = json.loads((out / "compare.json").read_text())
    chi2_a, chi2_b = doc["a"]["chi2"], doc["b"]["chi2"]
    assert chi2_b == pytest.approx(chi2_a / 1.44, rel=1e-6)
    assert doc["delta_aic"] == pytest.approx(
        chi2_b - chi2_a + 61 * 2 * np.log(1.2), rel=1e-6
    )


def _compare_with(tmp_path, recipe_a, text_b) -> dict:
    """compare.json of `caterjax compare recipe_a B --out`, B a recipe of text_b."""
    recipe_b = tmp_path / "b_variant.toml"
    recipe_b.write_text(text_b)
    out = tmp_path / "cmp"
    assert main(["compare", str(recipe_a), str(recipe_b), "--out", str(out)]) == 0
    return json.loads((out / "compare.json").read_text())


def test_compare_json_has_the_fitted_sigma_its_k_and_deviance_count(tmp_path):
    """Found 2026-12-25: with sigma = "fit", compare.json's k counted the fitted sigma
    and its deviance used it, but the file did not hold it (k = 2 beside 1 param)."""
    _, instant = _thermal_recipes(tmp_path)
    fitted = instant.read_text().replace(
        'columns = ["phi"]', 'columns = ["phi"]\nsigma = "fit"'
    )
    doc = _compare_with(tmp_path, instant, fitted)
    a, b = doc["a"], doc["b"]
    assert a["noise_sigma"] == {}
    (name,) = b["noise_sigma"]
    sigma = b["noise_sigma"][name]
    assert name.startswith("sigma_phi.") and sigma["unit"] == "rad"
    assert b["k"] == len(b["params"]) + 1
    # the maximum-likelihood sigma makes chi^2 = n, and D = n + 2 n ln sigma
    assert b["chi2"] == pytest.approx(b["n"], rel=1e-9)
    assert b["deviance"] == pytest.approx(
        b["n"] * (1 + 2 * np.log(sigma["value"])), rel=1e-9
    )


def test_compare_of_a_recipe_with_itself_is_not_distinguishable(tmp_path, capsys):
    _, instant = _thermal_recipes(tmp_path)
    assert main(["compare", str(instant), str(instant)]) == 0
    assert "not distinguishable" in capsys.readouterr().out


def test_compare_says_when_a_fit_did_not_converge(tmp_path, capsys):
    """B's fit stopped after one iteration, far above its optimum: the verdict on it
    must say so (it read 'the data prefer A' as if both were fitted)."""
    thermal, _ = _thermal_recipes(tmp_path)
    stopped = thermal.read_text().replace("starts = 1", "starts = 1\nmax_iter = 1")
    doc = _compare_with(tmp_path, thermal, stopped)
    text = capsys.readouterr().out
    assert doc["a"]["converged"] and not doc["b"]["converged"]
    assert "the fit of B did NOT converge" in doc["verdict"]
    assert "the verdict cannot be trusted" in text


def test_compare_refuses_different_data(tmp_path, capsys):
    thermal, _ = _thermal_recipes(tmp_path)
    other = ROOT / "fit" / "prototype_lift.toml"
    out = tmp_path / "cmp"
    assert main(["compare", str(thermal), str(other), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "other data" in err and not out.exists()


def test_compare_refuses_the_same_values_at_other_times(tmp_path, capsys):
    """Found 2026-12-24: only the sorted values were compared, so a point of phi at 1 s
    and one at 2 s, both 0.5 rad, counted as the same data."""
    recipe = (
        "[free.M_max]\ninit = 1.9\nlower = 1.6\nupper = 5.0\n"
        '[[experiment]]\nname = "e"\nmodel = "lift"\nt_end = 2.0\n'
        '[[measurement]]\ntype = "point"\ncolumn = "phi"\ntime = TIME\nvalue = 0.5\n'
        "sigma = 0.01\n"
    )
    for name, time in (("a", "1.0"), ("b", "2.0")):
        (tmp_path / f"{name}.toml").write_text(recipe.replace("TIME", time))
    args = ["compare", str(tmp_path / "a.toml"), str(tmp_path / "b.toml")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "fits other data than RECIPE_A" in err
    assert (
        "the first that differs: B's point 'phi' at t = 2 s, value 0.5 where A has"
        " point 'phi' at t = 1 s, value 0.5" in err
    )


def test_compare_names_whose_point_differs_and_an_event_by_its_level(tmp_path, capsys):
    """Found 2026-12-25: the message named B's point alone, an event's level as if a
    time ("event 'phi' at 1.5708"), and nothing where B's points were A's first ones."""
    head = (
        "[free.M_max]\ninit = 1.9\nlower = 1.6\nupper = 5.0\n"
        '[[experiment]]\nname = "e"\nmodel = "lift"\nt_end = 2.0\n'
    )
    point = (
        '[[measurement]]\ntype = "point"\ncolumn = "phi"\ntime = 1.0\nvalue = 0.5\n'
        "sigma = 0.01\n"
    )
    event = (
        '[[measurement]]\ntype = "event"\ncolumn = "phi"\nlevel = 1.5\nvalue = 0.9\n'
        "sigma = 0.05\n"
    )
    for name, text in (("a", head + event + point), ("b", head + event)):
        (tmp_path / f"{name}.toml").write_text(text)
    for first, second, said in (
        ("a", "b", "A's point 'phi' at t = 1 s, value 0.5, which B lacks"),
        ("b", "a", "B's point 'phi' at t = 1 s, value 0.5, which A lacks"),
    ):
        args = [
            "compare",
            str(tmp_path / f"{first}.toml"),
            str(tmp_path / f"{second}.toml"),
        ]
        assert main(args) == 2
        assert f"the first that differs: {said})" in capsys.readouterr().err
    (tmp_path / "c.toml").write_text(head + event.replace("1.5", "1.2"))
    assert main(["compare", str(tmp_path / "b.toml"), str(tmp_path / "c.toml")]) == 2
    assert (
        "B's event 'phi' at level 1.2, value 0.9 where A has event 'phi' at level 1.5"
        in capsys.readouterr().err
    )


# -------------------------------------------------------------------------- predict


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """A fit of M_max (instant lift) to a noisy synthetic trace: its result.json."""
    tmp = tmp_path_factory.mktemp("fit")
    traj = cj.simulate(cj.LiftModel(), cj.LiftParams(M_max=2.1), 1.0)
    t = np.asarray(traj.t)[::10]
    phi = np.asarray(traj.q[::10, 0]) + 0.02 * np.random.default_rng(2).normal(size=t.size)
    rows = "\n".join(f"{float(a)!r},{float(b)!r},0.02" for a, b in zip(t, phi, strict=True))
    (tmp / "trace.csv").write_text("t [s],phi [rad],sigma_phi [rad]\n" + rows + "\n")
    (tmp / "r.toml").write_text(
        "[fit]\nstarts = 1\nprofile = false\n[free.M_max]\ninit = 1.9\nlower = 1.6\n"
        'upper = 5.0\n[[experiment]]\nname = "e"\nmodel = "lift"\nt_end = 1.0\n'
        '[[measurement]]\ntype = "trace"\nfile = "trace.csv"\n'
    )
    assert main(["fit", str(tmp / "r.toml"), "--out", str(tmp / "fit")]) == 0
    return tmp / "fit" / "result.json"


def _band(out):
    lines = (out / "prediction.csv").read_text().splitlines()
    header = lines[0].split(",")
    data = np.loadtxt(out / "prediction.csv", delimiter=",", skiprows=1)
    col = {h: data[:, j] for j, h in enumerate(header)}
    return header, col


def test_predict_band_contains_median_and_widens_with_stderr(fitted, tmp_path, capsys):
    doc = json.loads(fitted.read_text())
    assert doc["covariance"]["names"] == ["M_max"]
    out = tmp_path / "p1"
    argv = ["predict", str(fitted), "--samples", "40", "--t-end", "1.5", "--set", "I=0.13"]
    assert main([*argv, "--out", str(out)]) == 0
    # the line (and the figure's title) names what --set changed
    assert "predicting e, I = 0.13 to 1.5 s from 40 draws" in capsys.readouterr().out
    header, col = _band(out)
    assert header[:4] == ["t [s]", "phi_median [rad]", "phi_p2.5 [rad]", "phi_p97.5 [rad]"]
    assert col["t [s]"][-1] == pytest.approx(1.5)
    lo, mid, hi = col["phi_p2.5 [rad]"], col["phi_median [rad]"], col["phi_p97.5 [rad]"]
    assert np.all(lo <= mid) and np.all(mid <= hi) and np.max(hi - lo) > 0
    assert (out / "prediction.png").read_bytes()[:4] == b"\x89PNG"
    # ten times the standard error: a wider band
    doc["stderr"]["M_max"] *= 10
    doc["covariance"]["matrix"] = [[doc["covariance"]["matrix"][0][0] * 100]]
    wide = tmp_path / "wide.json"
    wide.write_text(json.dumps(doc))
    out2 = tmp_path / "p2"
    assert (
        main(
            [
                "predict",
                str(wide),
                "--samples",
                "40",
                "--t-end",
                "1.5",
                "--set",
                "I=0.13",
                "--out",
                str(out2),
            ]
        )
        == 0
    )
    _, col2 = _band(out2)
    width = np.max(col["phi_p97.5 [rad]"] - col["phi_p2.5 [rad]"])
    width2 = np.max(col2["phi_p97.5 [rad]"] - col2["phi_p2.5 [rad]"])
    assert width2 > 3 * width


def test_predict_refuses_a_parameter_the_fitted_model_ignores(fitted, tmp_path, capsys):
    """The supply voltage of an instant lift changes nothing: refused, not ignored."""
    out = tmp_path / "p"
    assert main(["predict", str(fitted), "--set", "V=8", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "caterjax: error: --set V is not allowed: it has no effect on this run"
        " (activation = 'instant'); allowed: a parameter the model uses (`caterjax"
        " params lift` marks the ones an activation ignores)"
    )
    assert not out.exists()


def test_predict_says_when_draws_did_not_run_ok(fitted, tmp_path, capsys):
    """Draws that diverge are left out of the bands, and the user is told: with
    M_max = 1.7e308 N m (allowed) every draw diverges, and the bands had been NaN
    with numpy's warning and nothing else."""
    argv = ["predict", str(fitted), "--samples", "20", "--t-end", "0.5"]
    assert main([*argv, "--out", str(tmp_path / "fine")]) == 0
    assert "warning" not in capsys.readouterr().out
    out = tmp_path / "diverged"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # numpy's, on NaN percentiles
        assert main([*argv, "--set", "M_max=1.7e308", "--out", str(out)]) == 0
    assert "warning: 20 of 20 draws did not run ok" in capsys.readouterr().out
    _, col = _band(out)
    assert np.all(np.isnan(col["phi_median [rad]"]))


def test_predict_uses_posterior_draws(fitted, tmp_path):
    doc = json.loads(fitted.read_text())
    doc["posterior"] = {"names": ["M_max"], "draws": [[2.0], [2.0], [2.0]]}
    path = tmp_path / "post.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "p"
    assert main(["predict", str(path), "--samples", "5", "--out", str(out)]) == 0
    _, col = _band(out)
    np.testing.assert_allclose(col["phi_p2.5 [rad]"], col["phi_p97.5 [rad]"])


def test_predict_runs_at_the_step_the_fit_used(fitted, tmp_path):
    """A tol may refine an experiment's step in the fit: result.json's experiments.NAME.dt
    is the step predict runs at (the recipe's when it is null)."""
    doc = json.loads(fitted.read_text())
    assert doc["experiments"]["e"]["dt"] == 5e-3  # the recipe's (the lift's default)
    times = {}
    for dt in (5e-3 / 4, None):
        doc["experiments"]["e"]["dt"] = dt
        path = tmp_path / f"r{dt}.json"
        path.write_text(json.dumps(doc))
        out = tmp_path / f"p{dt}"
        assert main(["predict", str(path), "--samples", "2", "--out", str(out)]) == 0
        times[dt] = _band(out)[1]["t [s]"]
    assert times[5e-3 / 4][1] == pytest.approx(5e-3 / 4) and times[None][1] == 5e-3
    doc["experiments"]["e"]["dt"] = "fine"
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    assert main(["predict", str(tmp_path / "bad.json"), "--out", str(tmp_path / "o")]) == 2


def test_predict_notes_the_draws_whose_phase_is_too_short(fitted, tmp_path, capsys):
    """A planar phase shorter than 5.9 w (docs/planar.md section 4) is noted for the
    draws in which it is (here the posterior's two, phase_1 = 0.05 s short, 0.2 s
    not), with how many of them; the lift's fit and prediction have no notes."""
    (tmp_path / "flick.toml").write_text(
        "n_segments = 2\n[[block]]\n  [[block.phase]]\n  name = 'flick'\n"
        "  duration = 0.03\n  expanders = [1]\n  [[block.phase]]\n  duration = 0.5\n"
        "  magnets = [1, 2]\n"
    )
    (tmp_path / "r.toml").write_text(
        "[free.phase_1]\ninit = 0.1\nlower = 0.01\nupper = 0.5\n"
        '[[experiment]]\nname = "w"\nmodel = "planar"\nprogramme = "flick.toml"\n'
        "t_end = 0.02\n"
        '[[measurement]]\ntype = "point"\ncolumn = "z2"\ntime = 0.02\nvalue = 0.009\n'
        "sigma = 0.001\n"
    )
    result = tmp_path / "result.json"
    result.write_text(
        json.dumps(
            {
                "recipe": "r.toml",
                "params": {"phase_1": 0.1},
                "stderr": {"phase_1": 0.05},
                "posterior": {"names": ["phase_1"], "draws": [[0.05], [0.2]]},
            }
        )
    )
    assert (
        main(["predict", str(result), "--samples", "2", "--out", str(tmp_path / "p")]) == 0
    )
    notes = [x for x in capsys.readouterr().out.splitlines() if x.startswith("note: ")]
    assert notes == [
        "note: phase 1 ('flick') lasts 0.05 s, less than 5.9 w = 0.118 s (w = 0.02 s,"
        " the width of the smoothed signals): what it alone switches on or off reaches"
        " 55 % of full at most; lengthen it (phase_k, t_phase) or give a smaller w"
        " (1 of 2 draws)"
    ]
    assert json.loads(fitted.read_text())["notes"] == []
    argv = ["predict", str(fitted), "--samples", "2", "--t-end", "0.1"]
    assert main([*argv, "--out", str(tmp_path / "lift")]) == 0
    assert "note:" not in capsys.readouterr().out


@pytest.mark.parametrize(
    ("content", "extra", "words"),
    [
        (None, [], ["no such file"]),
        ("{not json", [], ["not JSON"]),
        # a ValueError of int(), no JSONDecodeError: a traceback until 2026-12-25
        ('{"recipe": ' + "1" * 4301 + "}", [], ["an integer of more than 4300 digits"]),
        ('{"recipe": "r.toml"}', [], ["'params'"]),
        ("USE", ["--samples", "1"], ["--samples", "2 to"]),
        ("USE", ["--experiment", "nope"], ["'nope'", "allowed: e"]),
        ("USE", ["--set", "n_segments=3"], ["n_segments"]),
        # the option the user wrote, not the field (until 2026-12-25 "t_end = -1.0 s")
        ("USE", ["--t-end", "-1"], ["error: --t-end = -1.0 s is not allowed"]),
        ("USE", ["--t-end", "1e-4"], ["'experiments.e.dt') = 0.005 s", "<= --t-end ="]),
        (
            "USE",
            ["--t-end", "1e9"],
            ["error: --t-end = 1000000000.0 s with dt", "--t-end)"],
        ),
        # the draws' trajectories together: refused by simulate_batch after the
        # "predicting" line, in the library's words, until 2026-12-25
        (
            "USE",
            ["--samples", "100000", "--t-end", "10"],
            ["error: --t-end = 10.0 s with dt", "fewer --samples than 100000"],
        ),
    ],
)
def test_predict_bad_input_exits_2(fitted, tmp_path, capsys, content, extra, words):
    path = tmp_path / "bad.json"
    if content == "USE":
        path = fitted
    elif content is not None:
        path.write_text(content)
    out = tmp_path / "out"
    assert main(["predict", str(path), *extra, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert "\n" not in err and "predicting" not in captured.out
    for word in words:
        assert word in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        ({"params": {"M_max": "2.1"}}, ["field 'params.M_max' = '2.1'", "a number"]),
        ({"params": {"M_max": None}}, ["field 'params.M_max' = None", "a number"]),
        ({"params": {"M_max": [2.1]}}, ["field 'params.M_max' = [2.1]"]),
        ({"params": {"M_max": -3.0}}, ["'params.M_max' = -3.0", "bounds [1.6, 5.0]"]),
        ({"stderr": {"M_max": "0.1"}}, ["field 'stderr.M_max' = '0.1'", "or null"]),
        ({"stderr": {"M_max": -0.1}}, ["field 'stderr.M_max' = -0.1", ">= 0"]),
        (
            {"covariance": {"names": ["M_max"], "matrix": [["x"]]}},
            ["field 'covariance.matrix'", "1 rows of 1 numbers"],
        ),
        (
            {"covariance": {"names": ["M_max"], "matrix": [[1e-4, 0.0]]}},
            ["field 'covariance.matrix'"],
        ),
        (
            {"posterior": {"draws": {"M_max": [2.0, -1.0]}}},
            ["'posterior.draws' has M_max = -1.0", "bounds [1.6, 5.0]"],
        ),
        # until 2026-12-25 "the recipe ... has changed since this fit"
        ({"recipe_sha256": 5}, ["field 'recipe_sha256' = 5 is not allowed", "64 hex"]),
        # until 2026-12-25 clipped to 0: draws without spread, silently
        (
            {"covariance": {"names": ["M_max"], "matrix": [[-1e-4]]}},
            ["field 'covariance.matrix'", "an eigenvalue -0.0001 < 0"],
        ),
        # until 2026-12-25 read as the numbers 2.0, and 1.0 and 0.0
        (
            {"posterior": {"draws": {"M_max": ["2.0", 2.1]}}},
            ["field 'posterior.draws' is not allowed", "as numbers"],
        ),
        (
            {"posterior": {"names": ["M_max"], "draws": [[True], [2.0]]}},
            ["field 'posterior.draws' is not allowed", "as numbers"],
        ),
        # until 2026-12-25 taken as 1, silently
        ({"stderr_scale": "2"}, ["field 'stderr_scale' = '2' is not allowed"]),
        ({"stderr_scale": -1.0}, ["field 'stderr_scale' = -1.0 is not allowed"]),
        # until 2026-12-25 "no" passed as not false: no warning that it did not converge
        ({"converged": "no"}, ["field 'converged' = 'no' is not allowed", "true or false"]),
    ],
)
def test_predict_refuses_a_hand_edited_result(fitted, tmp_path, capsys, edit, words):
    """A result.json edited by hand (or from elsewhere) whose fitted values, standard
    errors, covariance or draws are not numbers in the recipe's bounds is refused in one
    line naming the field, before anything is written (they were tracebacks, or draws
    clipped silently onto a bound that all failed to run)."""
    doc = json.loads(fitted.read_text())
    doc.update(edit)
    path = fitted.parent / "edited.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "out"
    assert main(["predict", str(path), "--samples", "2", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert "\n" not in err and "Traceback" not in err and err.startswith("caterjax: error:")
    for word in words:
        assert word in err, err
    assert not out.exists() and "predicting" not in captured.out


def test_predict_draws_with_a_covariance_too_large_to_scale(fitted, tmp_path):
    """Found 2026-12-25: a hand-edited stderr_scale of 1e300 overflowed scale**2 (a
    traceback); the scaled covariance is not finite, and the draws follow the stated
    standard errors, as they do without a covariance."""
    doc = json.loads(fitted.read_text())
    bands = []
    for edit in ({"stderr_scale": 1e300}, {"covariance": None}):
        path = tmp_path / "edited.json"
        path.write_text(json.dumps({**doc, **edit}))
        out = tmp_path / f"p{len(bands)}"
        assert main(["predict", str(path), "--samples", "20", "--out", str(out)]) == 0
        bands.append(_band(out)[1]["phi_p97.5 [rad]"])
    assert np.all(np.isfinite(bands[0])) and np.array_equal(bands[0], bands[1])


def test_predict_title_stays_inside_the_figure(fitted, tmp_path, monkeypatch):
    """Found 2026-12-25: the title is one line that names every --set value, and four
    of them ran it past both edges of prediction.png; it is wrapped."""
    import caterjax.report.fit_figures as fit_figures

    inside, save = [], fit_figures.save

    def check(fig, path, rect=None):
        fig.tight_layout(rect=rect)
        fig.canvas.draw()
        box = fig.axes[0].title.get_window_extent(fig.canvas.get_renderer())
        inside.append(box.x0 >= 0 and box.x1 <= fig.bbox.x1)
        save(fig, path, rect)

    monkeypatch.setattr(fit_figures, "save", check)
    sets = ["b_r=0.04", "k_f=900", "c_f=25", "w=0.03", "phi_s=0.002"]
    argv = ["predict", str(fitted), "--samples", "2", "--t-end", "0.2"]
    for value in sets:
        argv += ["--set", value]
    assert main([*argv, "--out", str(tmp_path / "p")]) == 0
    assert inside == [True]


def test_predict_labels_its_axes_as_the_fit_figure_does(fitted, tmp_path, monkeypatch):
    """Found 2026-12-25: prediction.png labelled its axes `phi [rad]`, `t [s]`, where
    every other figure writes `angle φ (deg)`, `time t (s)` (fit_figures' labels:
    units in round brackets, angles in degrees). It now uses the same labels, and the
    curves are drawn in the unit the label names (prediction.csv stays in rad)."""
    import caterjax.report.fit_figures as fit_figures

    seen, save = [], fit_figures.save

    def check(fig, path, rect=None):
        for ax in fig.axes:
            (median,) = ax.lines
            seen.append((ax.get_ylabel(), ax.get_xlabel(), median.get_ydata()))
        save(fig, path, rect)

    monkeypatch.setattr(fit_figures, "save", check)
    out = tmp_path / "p"
    argv = ["predict", str(fitted), "--samples", "4", "--t-end", "0.5", "--out", str(out)]
    assert main(argv) == 0
    assert [(y, x) for y, x, _ in seen] == [
        ("angle φ (deg)", ""),
        ("angular rate ω (deg/s)", "time t (s)"),
    ]
    _, col = _band(out)
    np.testing.assert_allclose(seen[0][2], np.degrees(col["phi_median [rad]"]))
    np.testing.assert_allclose(seen[1][2], np.degrees(col["omega_median [rad/s]"]))


def test_the_prediction_legend_stands_beside_its_panel(fitted, tmp_path, monkeypatch):
    """Found 2026-12-25: the legend stood inside the first panel ("best"), which weighs
    the median's vertices but not the band, so it could cover the band; now beside the
    panel as fit.png's, inside the figure and over no panel."""
    import caterjax.report.fit_figures as fit_figures

    boxes, save = [], fit_figures.save

    def check(fig, path, rect=None):
        fig.tight_layout(rect=rect)
        fig.canvas.draw()
        (legend,) = [ax.get_legend() for ax in fig.axes if ax.get_legend()]
        boxes.append((legend.get_window_extent(), [ax.bbox for ax in fig.axes], fig.bbox))
        save(fig, path, rect)

    monkeypatch.setattr(fit_figures, "save", check)
    argv = ["predict", str(fitted), "--samples", "4", "--t-end", "0.5"]
    assert main([*argv, "--out", str(tmp_path / "p")]) == 0
    ((legend, panels, figure),) = boxes
    assert not any(legend.overlaps(panel) for panel in panels)
    assert figure.x0 <= legend.x0 and legend.x1 <= figure.x1


def test_predict_refuses_a_recipe_changed_since_the_fit(fitted, tmp_path, capsys):
    """Found 2026-12-24: predict re-reads the recipe, so one edited after the fit (here
    its t_end) ran silently under the fitted values; result.json records the recipe's
    sha256 and predict compares it. The same recipe, copied elsewhere, still runs."""
    doc = json.loads(fitted.read_text())
    fitted_recipe = Path(doc["recipe_path"])
    shutil.copy(fitted_recipe.parent / "trace.csv", tmp_path / "trace.csv")
    copy = tmp_path / "r.toml"
    copy.write_text(fitted_recipe.read_text())
    path = tmp_path / "result.json"
    path.write_text(json.dumps(dict(doc, recipe=str(copy), recipe_path=str(copy))))
    argv = ["predict", str(path), "--samples", "2", "--out", str(tmp_path / "a")]
    assert main(argv) == 0
    copy.write_text(fitted_recipe.read_text().replace("t_end = 1.0", "t_end = 0.8"))
    argv = ["predict", str(path), "--samples", "2", "--out", str(tmp_path / "b")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "has changed since this fit" in err
    assert not (tmp_path / "b").exists()


def test_predict_needs_the_recipe_not_the_data(fitted, tmp_path):
    """A result and its recipe shared without the trace file it was fitted to: predict
    ran load_recipe, which read the trace, and failed on the missing file. It needs
    neither the data nor their checks, and predicts the same, number for number."""
    doc = json.loads(fitted.read_text())
    copy = tmp_path / "r.toml"  # the same recipe, alone in its folder
    copy.write_text(Path(doc["recipe_path"]).read_text())
    path = tmp_path / "result.json"
    path.write_text(json.dumps(dict(doc, recipe=str(copy), recipe_path=str(copy))))
    assert not (tmp_path / "trace.csv").exists()
    for result, out in ((path, "alone"), (fitted, "beside")):
        argv = ["predict", str(result), "--samples", "8", "--out", str(tmp_path / out)]
        assert main(argv) == 0
    alone = (tmp_path / "alone" / "prediction.csv").read_text()
    assert alone == (tmp_path / "beside" / "prediction.csv").read_text()


def test_predict_reads_a_result_saved_with_a_byte_order_mark(fitted, tmp_path):
    """A result.json opened and saved in a Windows editor starts with a UTF-8
    byte-order mark; it is the same JSON (it was refused as 'not JSON')."""
    path = fitted.parent / "bom.json"
    path.write_bytes(b"\xef\xbb\xbf" + fitted.read_bytes())
    out = tmp_path / "out"
    assert main(["predict", str(path), "--samples", "2", "--out", str(out)]) == 0
    assert (out / "prediction.csv").is_file()


def test_predict_warns_that_the_fit_did_not_converge(fitted, tmp_path, capsys):
    """A result whose fit is NOT converged predicts as before, but says so (it said
    nothing, and its band looked like a fitted model's)."""
    doc = json.loads(fitted.read_text())
    assert doc["converged"]
    argv = ["predict", str(fitted), "--samples", "2", "--out", str(tmp_path / "a")]
    assert main(argv) == 0
    assert "did NOT converge" not in capsys.readouterr().out
    path = fitted.parent / "stopped.json"
    path.write_text(json.dumps(dict(doc, converged=False)))
    argv = ["predict", str(path), "--samples", "2", "--out", str(tmp_path / "b")]
    assert main(argv) == 0
    assert "warning: the fit in" in capsys.readouterr().out


def test_predict_changes_what_depends_on_a_set_value_as_the_fit_does(fitted, tmp_path):
    """--set m=0.3 on a lift: its inertia I = m R^2 follows, as in a fit's experiment
    and in simulate (predict replaced m alone and kept the preset's I: t_90 moved the
    other way). The fitted M_max without a standard error: every draw is the same."""
    doc = json.loads(fitted.read_text())
    doc["stderr"] = {"M_max": None}
    doc.pop("covariance")
    path = fitted.parent / "exact.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "out"
    argv = ["predict", str(path), "--samples", "2", "--set", "m=0.3", "--out", str(out)]
    assert main(argv) == 0
    header, col = _band(out)
    params = lift_params(cj.LiftParams(M_max=doc["params"]["M_max"]), m=0.3)
    inertia = float(params.I)
    assert inertia == pytest.approx(0.3 * 0.77**2)
    dt = doc["experiments"]["e"]["dt"]
    ref = cj.simulate(cj.LiftModel(), params, 1.0, dt)
    np.testing.assert_allclose(
        col["phi_median [rad]"], np.asarray(ref.q[:, 0]), rtol=1e-8, atol=1e-8
    )


def test_predict_refuses_a_per_segment_list_in_one_line(tmp_path, capsys):
    """--set m=0.2,0.3 (one mass per crawl segment) is allowed by simulate; predict's
    batched run takes one value per parameter, and the list was a TypeError traceback."""
    result = tmp_path / "result.json"
    (tmp_path / "r.toml").write_text(
        "[free.k_E_hot]\ninit = 10.0\nlower = 0.5\nupper = 100.0\n[[experiment]]\n"
        'name = "c"\nmodel = "crawl"\nt_end = 1.0\n[[measurement]]\ntype = "point"\n'
        'column = "x1"\ntime = 1.0\nvalue = 0.05\nsigma = 0.01\n'
    )
    result.write_text(
        json.dumps({"recipe": "r.toml", "params": {"k_E_hot": 8.0}, "stderr": {}})
    )
    out = tmp_path / "out"
    argv = ["predict", str(result), "--set", "m=0.2,0.3", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--set m=... with one value per segment" in err, err
    assert not out.exists()
