"""The fit's terminal report (caterjax/report/fit_report.py): the residual table and the
step's error."""

from __future__ import annotations

import json
import types
from pathlib import Path

import numpy as np
import short_phases

from caterjax.inference.identify import residual_table
from caterjax.inference.numerical_error import ExperimentError, NumericalError
from caterjax.io.recipe import load_recipe
from caterjax.report.fit_report import (
    numerics_lines,
    parameter_lines,
    posterior_lines,
    residual_lines,
    search_hint,
)


def _result(*rows):
    return types.SimpleNamespace(residuals=list(rows), downweighted=[], chi2=1.0, dof=1)


def _point(z):
    return {
        "label": "p",
        "unit": "m",
        "data": [0.5],
        "model": [0.6],
        "sigma": [0.01],
        "normalized": [z],
    }


def test_residuals_fixed_point_then_exponent_in_seven_characters():
    """Until 2026-12-22 a z of 1.8e90 printed as a 91-digit fixed-point number."""
    lines = residual_lines(_result(_point(-3.14159), _point(1.7858e90)))
    assert lines[1].endswith("  -3.14") and lines[2].endswith("1.8e+90")
    assert len(lines[1]) == len(lines[2])


def test_trace_rms_skips_missing_cells_and_does_not_overflow():
    trace = {"label": "trace", "unit": "m", "normalized": np.array([3.0, np.nan, -4.0])}
    assert residual_lines(_result(trace))[1].endswith("rms 3.54")  # sqrt(25 / 2)
    trace["normalized"] = np.array([1e200, -1e200])
    assert residual_lines(_result(trace))[1].endswith("rms 1.0e+200")


def _numerics(bias_se, err_est=1e-3, tol=None):
    row = ExperimentError("lift", 5e-3, err_est, "rad", tol, 0.25, "phi")
    bias = {n: 2e-3 * r for n, r in bias_se.items()}
    return types.SimpleNamespace(numerics=NumericalError((row,), bias, bias_se))


def test_numerics_state_the_step_and_warn_of_a_bias_above_a_tenth_of_an_error():
    lines = numerics_lines(_numerics({"M_max": 0.05, "b_r": -0.2}))
    assert lines[1] == "  lift: dt 0.005 s, err_est 0.001 rad"
    assert lines[2] == "    at half the step its predictions move by up to 0.25 sigma (phi)"
    assert (
        lines[3] == "  the step's bias in the fitted values: M_max +0.0001 (+0.05 s.e.),"
        " b_r -0.0004 (-0.2 s.e.)"
    )
    assert lines[4].startswith("WARNING: the integration step biases b_r by more than 0.1")
    assert len(lines) == 5
    unknown = numerics_lines(_numerics({"M_max": 0.05, "b_r": float("nan")}))
    assert unknown[3].endswith("(+0.05 s.e.), b_r (not identifiable)") and len(unknown) == 4


def test_numerics_say_a_tol_that_was_not_met():
    met = numerics_lines(_numerics({"M_max": 0.0}, tol=2e-3))
    assert met[1].endswith("(tol 0.002, met)") and len(met) == 4
    missed = numerics_lines(_numerics({"M_max": 0.0}, err_est=3e-3, tol=2e-3))
    assert missed[1].endswith("(tol 0.002, NOT met)")
    assert missed[4].startswith(
        "WARNING: experiment lift's err_est 0.003 rad is above its tol"
    )


def test_a_bias_without_a_standard_error_is_shown_without_one():
    row = ExperimentError("lift", 5e-3, 1e-3, "rad", None, 0.25, "phi")
    result = types.SimpleNamespace(
        numerics=NumericalError((row,), {"M_max": 1e-3}, {"M_max": float("nan")})
    )
    assert numerics_lines(result)[3].endswith("M_max +0.001 (no standard error)")


def test_a_planar_fit_draws_its_angle_and_height_columns(tmp_path):
    """Found 2026-12-24: fit.png knew only the crawl's and the lift's column letters,
    so a fit on a planar body's z or theta column ended in a KeyError traceback."""
    from caterjax.cli.main import main

    recipe = tmp_path / "r.toml"
    recipe.write_text(
        "[fit]\nstarts = 1\nprofile = false\nmax_iter = 3\n"
        "[free.F_mag]\ninit = 17.0\nlower = 1.0\nupper = 50.0\n"
        '[[experiment]]\nname = "w"\nmodel = "planar"\nt_end = 0.2\n'
        '[[measurement]]\ntype = "point"\ncolumn = "z2"\ntime = 0.2\nvalue = 0.009\n'
        "sigma = 0.001\n"
        '[[measurement]]\ntype = "point"\ncolumn = "theta1"\ntime = 0.2\nvalue = 0.0\n'
        "sigma = 0.01\n"
    )
    out = tmp_path / "o"
    out.mkdir()
    (out / "posterior.png").write_text("an earlier fit's, with a [posterior] table")
    assert main(["fit", str(recipe), "--out", str(out)]) == 0
    assert (out / "fit.png").read_bytes()[:4] == b"\x89PNG"
    # this fit samples no posterior, so the earlier figure is not left beside its own
    assert not (out / "posterior.png").exists()


def test_a_fit_notes_a_phase_too_short_at_the_fitted_values(tmp_path, capsys):
    """The model's notes on each experiment's run at the fitted values (a planar phase
    shorter than 5.9 w, docs/planar.md section 4) are printed as `note: ...` and listed
    in result.json's `notes`, as `simulate` does."""
    from caterjax.cli.main import main

    (tmp_path / "flick.toml").write_text(short_phases.PROGRAMME)
    recipe = tmp_path / "r.toml"
    recipe.write_text(
        "[fit]\nstarts = 1\nprofile = false\nmax_iter = 2\n"
        "[free.F_mag]\ninit = 17.0\nlower = 1.0\nupper = 50.0\n"
        '[[experiment]]\nname = "w"\nmodel = "planar"\nprogramme = "flick.toml"\n'
        "t_end = 0.02\n"
        '[[measurement]]\ntype = "point"\ncolumn = "z2"\ntime = 0.02\nvalue = 0.009\n'
        "sigma = 0.001\n"
    )
    out = tmp_path / "o"
    assert main(["fit", str(recipe), "--out", str(out)]) == 0
    doc = json.loads((out / "result.json").read_text())
    assert doc["notes"] == [
        "experiment 'w': phase 1 ('flick') lasts 0.03 s, less than 5.9 w = 0.118 s"
        " (w = 0.02 s, the width of the smoothed signals): what it alone switches on or"
        " off reaches 36 % of full at most; lengthen it (phase_k, t_phase) or give a"
        " smaller w"
    ]
    assert f"note: {doc['notes'][0]}" in capsys.readouterr().out.splitlines()


def test_a_misfit_without_screening_hints_at_a_local_minimum():
    """A thermal lift with a 1.3 s clock offset fitted from offset 1.0 ended, every start
    converged, at chi^2 = 4.4e4 (38.6 with screen = 256): the report said only that the
    model does not fit."""
    misfit = types.SimpleNamespace(misfit=True)
    result = types.SimpleNamespace(misfit=misfit, starts=[{}] * 4)
    (line,) = search_hint(result, types.SimpleNamespace(screen=0))
    assert "local minimum that all 4 start(s) ended in" in line
    assert "[fit] screen = 256" in line
    assert search_hint(result, types.SimpleNamespace(screen=64)) == []
    fits = types.SimpleNamespace(misfit=types.SimpleNamespace(misfit=False), starts=[{}])
    assert search_hint(fits, types.SimpleNamespace(screen=0)) == []


def test_the_fitted_values_are_shown_in_their_units():
    """Found 2026-12-25: 'R_s = 1.62118 +- 0.0148  95% profile [1.592, 1.65]' named no
    unit (the figures' axes did)."""
    recipe = Path(__file__).resolve().parents[1] / "fit" / "prototype_lift.toml"
    problem, _, _ = load_recipe(recipe)
    result = types.SimpleNamespace(
        misfit=None,
        trajectories={},
        problem=problem,
        names=("R_s",),
        params={"R_s": 1.62118},
        stderr={"R_s": 0.0148},
        profile={"R_s": (1.592, 1.65)},
        identifiability=types.SimpleNamespace(verdicts={"R_s": "well"}, directions=[]),
        noise={},
    )
    lines = parameter_lines(result)
    assert lines[0] == "       R_s = 1.62118 +- 0.0148 Ohm  95% profile [1.592, 1.65] Ohm"
    result.stderr, result.profile = {"R_s": None}, {}
    assert parameter_lines(result)[0] == "       R_s = 1.62118 Ohm (not identifiable)"
    assert problem.unit("R_s") == "Ohm" and problem.unit("nope") == ""


def test_the_residual_table_names_each_measurement_unit():
    """Found 2026-12-25: the table's data, model and sigma columns named no unit (a
    time to 90 deg in s beside a trace in rad and one in degC). The rows (result.json's
    residuals) carry it, and so do the fitted noise levels."""
    root = Path(__file__).resolve().parents[1] / "fit"
    problem, _, _ = load_recipe(root / "joint_lift.toml")
    rows, _ = residual_table(problem, np.array([f.init for f in problem.free]))
    assert [row["unit"] for row in rows] == ["s", "s"]
    lines = residual_lines(_result(*rows))
    assert lines[0].split()[1:] == ["data", "model", "sigma", "unit", "z"]
    assert all(line.split()[-2] == "s" for line in lines[1:3])
    problem, _, _ = load_recipe(root / "synthetic_lift_thermal.toml")
    rows, _ = residual_table(problem, np.array([f.init for f in problem.free]))
    assert [row["unit"] for row in rows] == ["rad"]
    assert residual_lines(_result(*rows))[1].split()[-3:-2] == ["rad"]


def test_the_posterior_table_names_each_parameter_unit():
    """Found 2026-12-25: the posterior's mean, sd and quantiles named no unit."""
    problem, _, _ = load_recipe(
        Path(__file__).resolve().parents[1] / "fit" / "prototype_lift.toml"
    )
    q = {"mean": 1.62, "sd": 0.015, "q2.5": 1.59, "q50": 1.62, "q97.5": 1.65}
    post = types.SimpleNamespace(
        settings=types.SimpleNamespace(method="nuts", chains=4, samples=100, warmup=50),
        divergences=0,
        seconds=1.0,
        names=("R_s",),
        summary={"R_s": {**q, "rhat": 1.0, "ess_bulk": 400.0}},
        sigma_scale=1.0,
        comparison={"R_s": {"note": "agree"}},
    )
    lines = posterior_lines(post, problem)
    assert lines[1].split()[-1] == "unit" and lines[2].split()[-1] == "Ohm"
    assert lines[0].startswith("posterior (nuts, 4 chains x 100 draws after 50 warmup")
    post.settings.chains = 1  # "1 chains x 100 draws" until 2026-12-25
    assert posterior_lines(post)[0].startswith("posterior (nuts, 1 chain x 100 draws")


def test_correlation_labels_contrast_with_their_cells(tmp_path, monkeypatch):
    """Found 2026-12-25: every label of correlation.png was black, so "+1.00" on the
    diagonal's dark red (and -0.95 on dark blue) had a contrast of 1.6:1; each label
    now has at least WCAG's 4.5:1 against its cell, grey "n/a" cells included."""
    import matplotlib.colors

    import caterjax.report.fit_figures as fit_figures

    def level(colour):
        rgb = np.asarray(matplotlib.colors.to_rgb(colour))
        lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
        return float(lin @ [0.2126, 0.7152, 0.0722])

    ratios = []

    def check(fig, path, rect=None):
        ax = fig.axes[0]
        image = ax.images[0]
        cells = np.ma.filled(image.get_array(), np.nan)
        for label in ax.texts:
            j, i = (round(v) for v in label.get_position())
            cell = image.cmap(image.norm(cells[i, j]))[:3]  # NaN: the "bad" grey
            pair = sorted([level(cell), level(label.get_color())])
            ratios.append((pair[1] + 0.05) / (pair[0] + 0.05))
        fit_figures.plt.close(fig)

    monkeypatch.setattr(fit_figures, "save", check)
    corr = np.array([[1.0, -0.95, 0.5], [-0.95, 1.0, np.nan], [0.5, np.nan, 1.0]])
    result = types.SimpleNamespace(
        names=("a", "b", "c"),
        identifiability=types.SimpleNamespace(correlation=corr),
    )
    fit_figures.plot_correlation(result, tmp_path / "correlation.png")
    assert len(ratios) == 9 and min(ratios) >= 4.5, ratios


def test_the_corner_plot_names_a_truth_only_where_it_draws_one(tmp_path, monkeypatch):
    """Found 2026-12-25: posterior.png's title read "red: fit optimum, black: truth"
    for every recipe, also where no trace lists a truth (fit/prototype_lift.toml), and
    did not say what its dotted lines are (the 95 % interval)."""
    import caterjax.report.fit_figures as fit_figures

    titles = []

    def check(fig, path, rect=None):
        titles.append(fig.get_suptitle().splitlines()[1])
        fit_figures.plt.close(fig)

    monkeypatch.setattr(fit_figures, "save", check)
    draws = np.random.default_rng(0).normal(1.6, 0.01, size=(200, 1))
    post = types.SimpleNamespace(
        names=("R_s",),
        thinned=lambda n: draws,
        summary={"R_s": {"q2.5": 1.58, "q97.5": 1.62}},
        settings=types.SimpleNamespace(chains=2, samples=100),
        divergences=0,
    )
    problem = types.SimpleNamespace(unit=lambda name: "Ohm")
    result = types.SimpleNamespace(params={"R_s": 1.6})
    for truth in (None, {"M_max": 1.9}, {"R_s": 1.62}):
        fit_figures.plot_corner(problem, result, post, tmp_path / "p.png", truth=truth)
    assert titles == [
        "red: fit optimum, dotted: 95 % interval",
        "red: fit optimum, dotted: 95 % interval",
        "red: fit optimum, black: truth, dotted: 95 % interval",
    ]


def test_the_residual_legends_cover_no_residual(tmp_path, monkeypatch):
    """Found 2026-12-25: residuals.png's legends were inside their panels ("best"),
    and a trace fit's residuals fill the panel (fit/synthetic_crawl_instant.toml's 242),
    so the legend hid some of them; they now stand beside the panels."""
    import caterjax.report.fit_figures as fit_figures

    covered = []

    def check(fig, path, rect=None):
        fig.tight_layout(rect=rect)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        for ax in fig.axes:
            box = ax.get_legend().get_window_extent(renderer)
            for line in (ln for ln in ax.lines if ln.get_marker() in (".", "o")):
                xy = ax.transData.transform(line.get_xydata())
                covered.append(int(sum(box.contains(*p) for p in xy)))
        fit_figures.plt.close(fig)

    monkeypatch.setattr(fit_figures, "save", check)
    rng = np.random.default_rng(1)
    times = np.linspace(0.0, 6.0, 121)
    trace = [
        {"column": c, "label": f"positions: {c}", "times": times, "normalized": z}
        for c, z in (("x1", rng.normal(size=121)), ("x2", rng.normal(size=121)))
    ]
    events = [{"label": f"event {k}", "normalized": [z]} for k, z in enumerate([0.3, -1])]
    result = types.SimpleNamespace(residuals=trace + events)
    fit_figures.plot_residuals(result, tmp_path / "residuals.png")
    assert len(covered) == 3 and sum(covered) == 0, covered


def test_a_label_cut_to_fit_says_so(tmp_path, monkeypatch):
    """Found 2026-12-25: residuals.png cut fit/joint_lift.toml's label "paper model
    time to 90 deg [Section 4, Fig. 10]" to 45 characters bare, "... [Section 4, Fig.
    1", another figure of the paper; the residual table cuts at 58 likewise. A cut
    label now ends in "…"; one that fits is left whole."""
    import caterjax.report.fit_figures as fit_figures

    long = "paper model time to 90 deg [Section 4, Fig. 10]"
    ticks = []

    def check(fig, path, rect=None):
        ticks.extend(t.get_text() for t in fig.axes[0].get_yticklabels())
        fit_figures.plt.close(fig)

    monkeypatch.setattr(fit_figures, "save", check)
    rows = [dict(_point(0.5), label=long), dict(_point(1.0), label="short")]
    fit_figures.plot_residuals(_result(*rows), tmp_path / "residuals.png")
    assert ticks == ["paper model time to 90 deg [Section 4, Fig. …", "short"]
    table = residual_lines(_result(dict(_point(0.5), label=long + " (13 more chars)")))
    assert table[1].startswith(long + " (13 more … ")
