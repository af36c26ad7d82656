"""Design optimisation: it improves on the starting design, does at least as well as a
dense sweep of the same run, reports what it found, and rejects bad specs with exit 2."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from caterjax.cli.main import main
from caterjax.design import metrics
from caterjax.design.optimize import optimize
from caterjax.design.optimize_spec import load_optimize_spec, parse_optimize_spec
from caterjax.design.spec import parse_spec
from caterjax.design.sweep import run_sweep
from caterjax.errors import InputError
from caterjax.io.recipe import load_recipe

ROOT = Path(__file__).resolve().parents[1]
RUN = {"model": "crawl", "t_end": 3.0, "dt": 1e-2}


def test_optimum_beats_its_start_and_a_dense_sweep_of_the_same_run():
    """Crawl speed against t_phase peaks near 0.39 s (the gait pumps the link's
    oscillation, about 0.63 s period); the landscape has ripples, so several starts."""
    # dt 2.5e-3 s: near the peak the links touch their stroke stops (k_s = 1e3 N/m), which
    # dt = 1e-2 s does not resolve (the step check flags those runs as not ok)
    run = dict(RUN, dt=2.5e-3)
    spec = parse_optimize_spec(
        {
            "sweep": run,
            "optimize": {"objective": "mean_speed", "starts": 3, "max_iter": 20},
            "design": {"t_phase": {"init": 0.5, "lower": 0.25, "upper": 0.7}},
        }
    )
    result = optimize(spec)
    inits = [s["init"]["t_phase"] for s in result.starts]
    assert inits[0] == 0.5  # the first start is init
    # one sweep (one compiled program; two took 2-3 s more): the dense grid, the
    # starts and the best design, each value once, as specs ask
    grid_values = np.linspace(0.25, 0.7, 46).tolist()
    points = [result.best["t_phase"], *inits]
    values = list(dict.fromkeys([*grid_values, *points]))
    table = run_sweep(
        parse_spec({"sweep": run, "vary": {"t_phase": {"values": values}}}), progress=False
    ).table
    check = dict(zip(values, table["mean_speed"], strict=True))
    grid = {"mean_speed": np.array([check[v] for v in grid_values])}
    np.testing.assert_allclose(result.start_value, check[0.5], rtol=1e-10)
    np.testing.assert_allclose(result.best_value, check[result.best["t_phase"]], rtol=1e-10)
    assert result.best_value >= np.max(grid["mean_speed"]) - 1e-3  # m/s, 0.25 % of the peak
    assert result.improvement == pytest.approx(result.best_value - result.start_value)
    assert result.improvement > 0.15  # m/s: 0.235 at the start, about 0.43 at the peak
    for s in result.starts:
        assert s["status"] in ("converged", "max_iter")
        # L-BFGS never ends below its start
        assert s["objective"] >= check[s["init"]["t_phase"]] - 1e-12
        assert 0.25 < s["final"]["t_phase"] < 0.7
    # the step's error of the start's speed, against the run at dt / 64: within 15 %
    # (measured 4 %; at the best design, where the links touch their stroke stops, the
    # estimate was 10x too small, and its err_est of 0.02 m says the step is too large)
    start = result.accuracy["start"]
    assert start["dt_used"] == 2.5e-3 and start["err_est"] > 0
    model, base = spec.setup.model(2), spec.setup.base_params().replace(t_phase=0.5)
    fine = metrics.evaluate(model, base, 3.0, 2.5e-3 / 64, spec.setup.metric_dt)[0]
    actual = float(fine["mean_speed"]) - result.start_value
    assert start["metric_error"]["mean_speed"] == pytest.approx(actual, rel=0.15)
    assert result.tol is None and result.tol_met


@pytest.mark.parametrize(("tol", "met"), [(1e-4, True), (1e-9, False)])
def test_a_tol_refines_the_step_at_the_best_design(tol, met):
    """With [sweep] tol the search is redone from the best design at the step whose
    err_est meets it (1e-4 m: 3 halvings at the start design, err_est 1.5e-5 m; 1e-9 m:
    met by none of the 4 halvings, which is said), and the start is evaluated again at
    that step."""
    spec = parse_optimize_spec(
        {
            "sweep": {"model": "crawl", "t_end": 1.0, "dt": 2.5e-3, "tol": tol},
            "optimize": {"objective": "mean_speed", "starts": 1, "max_iter": 3},
            "design": {"t_phase": {"init": 0.5, "lower": 0.25, "upper": 0.7}},
        }
    )
    result = optimize(spec)
    best = result.accuracy["best"]
    halvings = np.log2(2.5e-3 / best["dt_used"])
    assert halvings == pytest.approx(round(halvings), abs=1e-9) and 1 <= halvings <= 4
    assert result.tol == tol and result.tol_met is met and (best["err_est"] <= tol) is met
    missed = [n for n in result.notes if n.startswith("the best design's err_est")]
    assert len(missed) == (0 if met else 1) and (met or halvings == 4)
    # each redone search is recorded with why; max_iter = 3 stops the last one, said
    assert result.refits and all(
        r["reason"].startswith("tol: err_est ") for r in result.refits
    )
    last = result.refits[-1]
    assert last["reason"].endswith(f"dt {best['dt_used']:.4g} s")
    assert last["objective"] == pytest.approx(result.best_value, rel=1e-9)
    redone = [n for n in result.notes if n.startswith("the search redone at the refined")]
    assert len(redone) == (last["status"] != "converged")
    assert last["status"] == "max_iter" and last["iterations"] == 3
    # a start stopped by max_iter is said, with what lets it go on
    stopped = sum(s["status"] == "max_iter" for s in result.starts)
    said = [n for n in result.notes if "stopped at max_iter = 3 before converging" in n]
    assert stopped == 1 and len(said) == 1
    assert all("a larger max_iter in the spec's [optimize]" in n for n in said)
    model, base = spec.setup.model(2), spec.setup.base_params().replace(t_phase=0.5)
    at_step = metrics.evaluate(model, base, 1.0, best["dt_used"], spec.setup.metric_dt)[0]
    assert result.start_value == pytest.approx(float(at_step["mean_speed"]), rel=1e-9)


def test_minimising_t90_drives_the_moment_to_its_bound(tmp_path, capsys):
    spec = tmp_path / "opt.toml"
    spec.write_text(
        """
        [sweep]
        model = "lift"
        t_end = 3.0
        [optimize]
        objective = "t_90"
        starts = 1
        max_iter = 10
        [design.M_max]
        init = 1.9
        lower = 1.6
        upper = 2.5
        """
    )
    assert main(["optimize", str(spec), "--out", str(tmp_path / "out")]) == 0
    doc = json.loads((tmp_path / "out" / "optimize.json").read_text())
    assert doc["maximize"] is False and doc["objective"] == "t_90"
    assert doc["best"]["M_max"] == pytest.approx(2.5, abs=1e-3)  # t_90 falls with M_max
    assert doc["start_value"] == pytest.approx(0.9508, abs=1e-3)  # s, at M_max = 1.9 N m
    assert doc["improvement"] == pytest.approx(doc["start_value"] - doc["best_value"])
    assert doc["improvement"] > 0.3  # s
    out, err = capsys.readouterr()
    assert "improvement" in out
    # the design table and the starts in their units (found 2026-12-25: none was shown,
    # "M_max  1.9  2.5", "start 0: t_90 = 0.61, converged")
    lines = out.splitlines()
    assert lines[1].split() == ["parameter", "start", "best", "unit"]
    assert lines[2].split()[0] == "M_max" and lines[2].split()[-2:] == ["N", "m"]
    best = doc["starts"][0]["objective"]
    assert f"  start 0: t_90 = {best:.6g} s, " in out
    # the progress lines' "best loss" is said before them (found 2026-12-25: a bare
    # "best loss 0.64" for a t_90 of 0.61 s)
    start = doc["start_value"]
    assert err.splitlines()[0] == (
        f"  optimize: loss = t_90 / {start:.6g} s (the start design's |t_90|)"
    )
    assert "best loss" in err.splitlines()[1]


# the prototype lift's t_90 with its heat input bounded on one side (`side`)
HEAT_LIMITED_LIFT = """
[sweep]
model = "lift"
preset = "prototype"
t_end = 6.0
[optimize]
objective = "t_90"
maximize = {maximize}
starts = 1
max_iter = {max_iter}
[design.V]
init = {init}
lower = 8.0
upper = 14.0
[constraint.heat_input]
{side} = 100.0
"""


@pytest.mark.parametrize(
    ("maximize", "side", "init"), [(False, "upper", 9.0), (True, "lower", 12.0)]
)
def test_an_active_constraint_is_met_on_its_bound_by_the_multipliers(
    tmp_path, capsys, maximize, side, init
):
    """The prototype lift's heat input grows as V^2 and its t_90 falls with V, so the
    fastest lift within 100 J of heat (and the slowest with at least 100 J) lies where
    heat_input = 100 J: V* = 10 (100 / heat(10 V))^(1/2). The quadratic penalty alone
    ends past the bound (measured 0.28 % for the fastest, more than ctol = 1e-3); the
    updated multiplier's next search ends on it. From the command line, which prints
    the bound's sensitivity: in both problems d t_90* / d bound = t_90'(V*) V* / (2 E)."""
    from caterjax.design.constraints import RHO
    from caterjax.design.optimize_spec import CTOL

    path = tmp_path / "opt.toml"
    path.write_text(
        HEAT_LIMITED_LIFT.format(
            maximize=str(maximize).lower(), max_iter=40, init=init, side=side
        )
    )
    spec = load_optimize_spec(path)
    assert spec.ctol == CTOL == 1e-3
    assert main(["optimize", str(path), "--out", str(tmp_path / "out")]) == 0
    result = SimpleNamespace(**json.loads((tmp_path / "out" / "optimize.json").read_text()))
    (start,) = result.starts
    index, other = (1, "lower") if side == "upper" else (0, "upper")
    assert start["status"] == "converged" and start["passes"] >= 2
    assert start["multipliers"][1 - index] == 0.0  # the other side: no bound
    assert start["multipliers"][index] / RHO > CTOL  # the first search ended past ctol
    model, base = spec.setup.model(1), spec.setup.base_params()
    at_10 = metrics.evaluate(
        model, base.replace(V=10.0), 6.0, spec.setup.dt, spec.setup.metric_dt
    )[0]
    best = result.best["V"]
    # heat_input / V^2 is the same at 10 V and at the best design: V* follows from it
    ratio = float(at_10["heat_input"]) / 100.0
    assert result.best_metrics["heat_input"] / best**2 == pytest.approx(ratio, rel=1e-9)
    assert best == pytest.approx(10.0 / ratio**0.5, rel=CTOL / 2)
    (held,) = result.constraints
    assert held["holds"] and 100.0 * (1 - CTOL) <= held["value"] <= 100.0 * (1 + CTOL)
    assert abs(result.improvement) > 0.3 and not result.notes  # s of t_90
    # the multiplier's d t_90 / d bound against the chain rule: t_90*(E) = t_90(V*(E)),
    # dV*/dE = V* / (2 E), t_90'(V*) by central differences with step 1e-3 V* (at
    # 1e-2 and 3e-3 V* the same to 2.2e-4 relative; measured agreement 1e-5)
    v_star, step = 10.0 / ratio**0.5, 1e-3 * 10.0 / ratio**0.5

    def t90(v):
        args = (base.replace(V=v), 6.0, spec.setup.dt, spec.setup.metric_dt)
        return float(metrics.evaluate(model, *args)[0]["t_90"])

    slope = (t90(v_star + step) - t90(v_star - step)) / (2 * step)
    assert held["sensitivity"][other] is None  # s per J
    assert held["sensitivity"][side] == pytest.approx(slope * v_star / 200.0, rel=1e-3)
    shown = f"d t_90 / d {side} bound {held['sensitivity'][side]:+.3g} s per J"
    printed = capsys.readouterr().out
    assert shown in printed
    assert f": {held['value']:.6g} J (holds" in printed  # the value in its unit


def test_an_infeasible_bound_stops_the_multiplier_passes_and_is_reported():
    """No V in [8, 14] V keeps the prototype lift within 10 J (55 J at 8 V): the
    multiplier's update does not halve the excess, so the passes stop after the
    second, and the result says the bound is violated and that no start met it."""
    spec = parse_optimize_spec(
        {
            "sweep": {"model": "lift", "preset": "prototype", "t_end": 6.0},
            "optimize": {"objective": "t_90", "starts": 1, "max_iter": 10},
            "design": {"V": {"init": 9.0, "lower": 8.0, "upper": 14.0}},
            "constraint": {"heat_input": {"upper": 10.0}},
        }
    )
    result = optimize(spec)
    (start,) = result.starts
    assert start["passes"] == 2 and not start["feasible"]
    assert result.best["V"] == pytest.approx(8.0, abs=0.05)  # pushed to its bound
    assert not result.constraints[0]["holds"] and result.best_metrics["heat_input"] > 50
    assert "no start found a design that meets every constraint" in result.notes
    # the improvement is measured from a start that breaks the bound too: said so
    (broken,) = [n for n in result.notes if n.startswith("the start breaks")]
    assert "heat_input <= 10" in broken and "heat_input = " in broken


def test_a_failed_start_is_not_reported_as_violating_a_constraint(
    tmp_path, capsys, monkeypatch
):
    """A start whose run failed (objective NaN) is not feasible, but the printed report
    says it failed, not that it violates a constraint (the spec has none)."""
    from caterjax.design import optimize as optimize_module
    from caterjax.design.optimize import OptimizeResult

    start = {"init": {"b": 0.5}, "final": {"b": 0.4}, "passes": 1, "iterations": 3}
    failed = dict(start, objective=float("nan"), feasible=False, status="failed: x")
    kept = dict(start, objective=1.0, feasible=True, status="converged")
    step = {"dt_used": 0.01, "err_est": 1e-5, "metric_error": {"mean_speed": 0.0}}
    fake = OptimizeResult(
        "mean_speed", True, {"b": 0.5}, 0.9, {}, {"b": 0.4}, 1.0, {}, 0.1, 0.11,
        [kept, failed], accuracy={"start": step, "best": step},
    )  # fmt: skip
    monkeypatch.setattr(optimize_module, "optimize", lambda spec: fake)
    path = tmp_path / "opt.toml"
    path.write_text('[sweep]\nmodel = "crawl"\nt_end = 1.0\n[design.b]\nupper = 1.0\n')
    assert main(["optimize", str(path), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "start 1: mean_speed = nan, failed: x, 3 iterations\n" in out
    assert "violates" not in out


BAD = [
    (
        "[design.k_E_hot]\ninit = 10.0\nlower = 20.0\nupper = 5.0",
        "design.k_E_hot.lower = 20.0 and design.k_E_hot.upper = 5.0 are reversed",
    ),
    (
        "[design.k_E_hot]\ninit = 60.0\nlower = 1.0\nupper = 50.0",
        "design.k_E_hot.init = 60.0 is not allowed: it must lie strictly between"
        " design.k_E_hot.lower = 1.0 and design.k_E_hot.upper = 50.0",
    ),
    ("[design.k_E_hto]\ninit = 1.0", "unknown parameter 'k_E_hto'"),
    (  # found 2026-12-25: "n_segments is a static option of crawl and planar only"
        "[design.n_segments]\nlower = 2.0\nupper = 4.0",
        "design.n_segments: 'n_segments' is not allowed: it is a static option of crawl,"
        " not a parameter; allowed: sweep.n_segments in [sweep]",
    ),
    (
        "[design.k_E_hot]\nlower = -5.0",
        "design.k_E_hot.lower = -5.0 is not allowed: k_E_hot must be >= 0 (finite) in"
        " N/m, so its bounds must lie within [0, inf]",
    ),
    ("[design.delta_C]\ninit = -0.1\nupper = 0.1", "design.delta_C.upper = 0.1 is not"),
    (
        "[design.m]\nlower = -1.0",
        "design.m.lower = -1.0 is not allowed: m must be > 0 (finite) in kg, so its"
        " bounds must lie within [0, inf]",
    ),
    (  # a relation at a default bound: names the field to add
        'activation = "thermal"\n[design.E_D_o]\ninit = 0.01\nupper = 0.03',
        "design.E_D_o needs a lower bound: at the default design.E_D_o.lower = 0.0,"
        " E_D_o = 0.0 m is not allowed: the outer coil diameter must exceed the wire"
        " diameter E_d = 0.002 m",
    ),
    (
        'activation = "thermal"\n[design.E_D_o]\ninit = 0.01\nlower = 0.0',
        "design.E_D_o: E_D_o = 0.0 m is not allowed: the outer coil diameter",
    ),
    (  # a wire diameter's default upper bound inf breaks D_o > d (was accepted)
        'activation = "thermal"\n[design.E_d]\ninit = 1e-3\nlower = 1e-4',
        "design.E_d needs an upper bound: at the default design.E_d.upper = inf,"
        " E_D_o = 0.0115 m is not allowed: the outer coil diameter must exceed the wire"
        " diameter E_d = inf m",
    ),
    (  # the failing value, not the largest (until 2026-12-24: E_D_o = 0.03 m)
        'activation = "thermal"\n[design.E_D_o]\ninit = 1e-3\nlower = 1e-4\nupper = 3e-2',
        "design.E_D_o: E_D_o = 0.001 m is not allowed: the outer coil diameter must"
        " exceed the wire diameter E_d = 0.002 m",
    ),
    ('preset = "papr"\n[design.b]\nupper = 1.0', "sweep.preset = 'papr' is not allowed"),
    ("dt = 2.0\n[design.b]\nupper = 1.0", "sweep.dt = 2.0 s is not allowed: it must"),
    (
        '[optimize]\nobjective = "t_90"\n[design.b]\nupper = 1.0',
        "optimize.objective = 't_90'",
    ),
    ("", "no [design.NAME] parameter given"),
    ("n_segments = 3.0\n[design.b]\nupper = 1.0", "sweep.n_segments = 3.0 is not"),
    ("tol = -1.0\n[design.b]\nupper = 1.0", "sweep.tol = -1.0 is not allowed"),
    ("[optimize]\nctol = 1.5\n[design.b]\nupper = 1.0", "optimize.ctol = 1.5 is not"),
    (  # found 2026-12-24: an Adam-only setting L-BFGS ignores was taken silently
        "[optimize]\nlearning_rate = 0.1\n[design.b]\nupper = 1.0",
        "optimize.learning_rate = 0.1 is not allowed: optimize.optimizer = 'lbfgs'"
        " ignores it; allowed: only with optimizer = 'adam'",
    ),
    (
        "[sweep.set]\nk_E_hot = 5.0\n[design.k_E_hot]\nupper = 50.0",
        "design.k_E_hot is also fixed in sweep.set; allowed: one of the two",
    ),
]


@pytest.mark.parametrize(("tables", "expected"), BAD)
def test_bad_optimize_specs_exit_2_with_one_line(tmp_path, capsys, tables, expected):
    spec = tmp_path / "opt.toml"
    spec.write_text(f'[sweep]\nmodel = "crawl"\nt_end = 1.0\n{tables}\n')
    assert main(["optimize", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("name", "table", "bounds"),
    [
        ("m", {"init": 0.2, "upper": 1.0}, (0.0, 1.0)),  # the default lower bound 0
        ("m", {"init": 0.2, "lower": 0.0}, (0.0, float("inf"))),  # written, as in fits
        ("E_d", {"init": 1e-3, "upper": 5e-3}, (0.0, 5e-3)),  # D_o > d holds at d = 0
    ],
)
def test_a_positive_parameters_bound_may_be_zero_as_in_fits(name, table, bounds):
    """A design never reaches a bound (the transform is open), so a parameter that must
    be > 0 takes lower = 0, written or by default, as a fit's [free.NAME] does. Until
    2026-12-24 [design.m] without a lower was refused: 'design.m.lower = 0.0 is not
    allowed: it must be > 0 (finite) in kg'."""
    run = dict(RUN, activation="thermal") if name == "E_d" else RUN
    spec = parse_optimize_spec({"sweep": run, "design": {name: table}})
    (free,) = spec.free
    assert (free.lower, free.upper) == bounds


def test_a_phase_beyond_the_programme_is_not_a_design_parameter(tmp_path, capsys):
    """optimize refuses a planar phase_k beyond the programme's phases (it has no
    effect) by the rule --set and sweeps follow."""
    programme = ROOT / "programmes" / "crawl_lift_roll.toml"  # six phases
    spec = tmp_path / "opt.toml"
    spec.write_text(
        f'[sweep]\nmodel = "planar"\nprogramme = "{programme}"\nt_end = 0.1\n'
        "[design.phase_7]\ninit = 0.5\nlower = 0.1\nupper = 1.0\n"
    )
    assert main(["optimize", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert (
        "design.phase_7 is not allowed: it has no effect on this run (the programme"
        " has 6 phase(s): phase_1 .. phase_6)" in err
    ), err
    assert not (tmp_path / "out").exists()


def test_a_phase_without_init_starts_at_the_programmes_duration(tmp_path):
    """phase_k's stored default 0 means "the programme's duration_k": a [design.phase_3]
    without init starts there (1.5 s in the shipped programme); until 2026-12-24 it was
    refused as "init = 0.0 is not allowed", an init the spec never gave. A fit's
    [free.phase_3] alike."""
    programme = ROOT / "programmes" / "crawl_lift_roll.toml"
    run = {"model": "planar", "programme": str(programme), "t_end": 0.1}
    spec = parse_optimize_spec(
        {"sweep": run, "design": {"phase_3": {"lower": 0.5, "upper": 3.0}}}
    )
    (free,) = spec.free
    assert (free.init, free.lower, free.upper) == (1.5, 0.5, 3.0)
    given = parse_optimize_spec(
        {"sweep": run, "design": {"phase_3": {"init": 2.0, "lower": 0.5, "upper": 3.0}}}
    )
    assert given.free[0].init == 2.0
    (tmp_path / "trace.csv").write_text("t [s],x1 [m]\n0.0,0.0\n0.05,0.0\n0.1,0.0\n")
    recipe = tmp_path / "r.toml"
    recipe.write_text(
        "[free.phase_3]\nlower = 0.5\nupper = 3.0\n[[experiment]]\nname = 'e'\n"
        f"model = 'planar'\nprogramme = '{programme}'\nt_end = 0.1\n"
        "[[measurement]]\ntype = 'trace'\nfile = 'trace.csv'\nsigma = 0.01\n"
    )
    problem, _, _ = load_recipe(recipe)
    assert problem.free[0].init == 1.5


def test_the_best_design_gets_the_models_notes(tmp_path):
    """A planar phase shorter than 5.9 w (docs/planar.md section 4) at the best design
    is among the result's notes (optimize.json `notes`, printed as `note: ...`): here
    every design in the bounds is, phase_1 at most 0.1 s < 0.118 s."""
    programme = tmp_path / "flick.toml"
    programme.write_text(
        "n_segments = 2\n[[block]]\n  [[block.phase]]\n  name = 'flick'\n"
        "  duration = 0.03\n  expanders = [1]\n  [[block.phase]]\n  duration = 0.5\n"
        "  magnets = [1, 2]\n"
    )
    spec = parse_optimize_spec(
        {
            "sweep": {"model": "planar", "programme": str(programme), "t_end": 0.02},
            # Adam: the notes do not depend on the optimiser, and its loop compiles
            # one copy of the planar run's loss fewer than L-BFGS's line search
            # (the test 16.4-20.5 -> 11.2-15.7 s of CPU, 2026-12-25)
            "optimize": {
                "objective": "displacement",
                "optimizer": "adam",
                "starts": 1,
                "max_iter": 1,
            },
            "design": {"phase_1": {"init": 0.05, "lower": 0.03, "upper": 0.1}},
        }
    )
    result = optimize(spec)
    best = result.best["phase_1"]
    noted = [n for n in result.notes if n.startswith("the best design: phase 1")]
    assert noted == [
        f"the best design: phase 1 ('flick') lasts {best:.3g} s, less than 5.9 w ="
        " 0.118 s (w = 0.02 s, the width of the smoothed signals): what it alone"
        f" switches on or off reaches {100 * np.tanh(best / 0.08):.0f} % of full at"
        " most; lengthen it (phase_k, t_phase) or give a smaller w"
    ]


def test_two_segment_counts_are_refused_and_the_shipped_spec_loads():
    doc = {"sweep": {**RUN, "n_segments": [2, 3]}, "design": {"b": {"upper": 1.0}}}
    with pytest.raises(InputError, match="optimize takes one value"):
        parse_optimize_spec(doc)
    spec = load_optimize_spec(ROOT / "sweeps" / "optimize_crawl.toml")
    assert spec.names == ("delta_E", "k_E_hot", "k_C_hot", "t_phase") and spec.maximize


def test_constraints_are_read_enforced_and_reported():
    from caterjax.design.constraints import Constraint, feasible, penalty

    c = Constraint("slip_1", upper=0.01)
    assert float(penalty((c,), {"slip_1": 0.011})) == pytest.approx(100 * 0.1**2)
    assert float(penalty((c,), {"slip_1": 0.005})) == 0.0
    assert bool(feasible((c,), {"slip_1": 0.005})) and not bool(c.holds(float("nan")))
    doc = {
        "sweep": RUN,
        "optimize": {"objective": "mean_speed", "starts": 1, "max_iter": 10},
        "design": {"t_phase": {"init": 1.0, "lower": 0.3, "upper": 3.0}},
        "constraint": {"slip_2": {"upper": 0.02}},
    }
    spec = parse_optimize_spec(doc)
    assert spec.constraints == (Constraint("slip_2", upper=0.02),)
    result = optimize(spec)
    assert result.constraints[0]["holds"] == (result.best_metrics["slip_2"] <= 0.02)
    with pytest.raises(InputError, match="constraint.slip_9: 'slip_9' is not a metric"):
        parse_optimize_spec(dict(doc, constraint={"slip_9": {"upper": 1.0}}))
    with pytest.raises(InputError, match="slip_1.lower = 1.0 > constraint.slip_1.upper"):
        parse_optimize_spec(dict(doc, constraint={"slip_1": {"lower": 1.0, "upper": 0.0}}))


def test_every_top_level_export_has_a_docstring():
    """Found 2026-12-24 (an API pass): help(caterjax.load_optimize_spec) had none."""
    import inspect

    import caterjax

    missing = [n for n in caterjax.__all__ if not inspect.getdoc(getattr(caterjax, n))]
    assert missing == []


def test_a_start_whose_run_is_not_ok_is_refused_naming_why(tmp_path, capsys):
    """Found 2026-12-24 (a thermal crawl optimisation at dt = 2e-3 s): the start's run
    failed the step check, but the error said "not finite or the run is not ok
    (diverged, ran away, never reached)", none of which it was. It now names the
    check, as a sweep row's status does."""
    spec = tmp_path / "opt.toml"
    spec.write_text(
        '[sweep]\nmodel = "crawl"\npreset = "prototype"\nt_end = 4.0\ndt = 2e-3\n'
        '[optimize]\nobjective = "cost_of_transport"\nstarts = 1\nmax_iter = 1\n'
        "[design.V]\nlower = 4.0\nupper = 15.0\n"
    )
    assert main(["optimize", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "at the starting design {'V': 9.0}" in err
    assert "(step too large for the stiffest spring" in err, err
    assert "diverged, ran away" not in err
    assert not (tmp_path / "out").exists()


def test_a_dimensionless_objective_is_printed_without_a_blank_unit(tmp_path, capsys):
    """Found 2026-12-24 (a thermal crawl's cost_of_transport, unit ''): the summary read
    "start 592914 , best 61577.5 ; improvement +531336  (+89.6 %)" and the constraint's
    "d cost_of_transport / d lower bound +2.25e+11  per m/s"."""
    spec = tmp_path / "opt.toml"
    spec.write_text(
        '[sweep]\nmodel = "crawl"\npreset = "prototype"\nt_end = 4.0\ndt = 1e-3\n'
        # Adam: what is printed does not depend on the optimiser, and its loop
        # compiles fewer copies of the run than L-BFGS's line search
        '[optimize]\nobjective = "cost_of_transport"\noptimizer = "adam"\nstarts = 1\n'
        "max_iter = 2\n[design.V]\nlower = 4.0\nupper = 15.0\n"
        "[constraint.mean_speed]\nlower = 0.001\n"
    )
    assert main(["optimize", str(spec), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    summary = next(line for line in out.splitlines() if line.startswith("cost_of_"))
    assert " ," not in summary and " ;" not in summary and "  " not in summary, summary
    shadow = next(line for line in out.splitlines() if "constraint mean_speed" in line)
    assert "d cost_of_transport / d lower bound" in shadow and "  per" not in shadow
    assert "  (its error" not in out


def test_optimize_given_a_path_is_refused_naming_what_it_takes():
    """Found 2026-12-25 (an API pass): optimize("sweeps/optimize_crawl.toml") failed
    with AttributeError ('str' object has no attribute 'free')."""
    with pytest.raises(
        InputError,
        match=r"^spec is of type str; allowed: an OptimizeSpec: load_optimize_spec",
    ):
        optimize("sweeps/optimize_crawl.toml")


def test_a_start_that_ended_above_a_loss_it_passed_is_noted():
    """Found 2026-12-25: Adam (learning_rate 0.1) on the crawl printed "best loss
    -2.32975" after 10 iterations (0.092 m/s) and reported its only start at 0.063 m/s
    after 30, with no word that it had passed a better design. Now optimize.json's start
    keeps the lowest loss of its last search and when, and a note says so."""
    spec = parse_optimize_spec(
        {
            "sweep": {"model": "crawl", "t_end": 2.0, "dt": 1e-2},
            "optimize": {
                "optimizer": "adam",
                "learning_rate": 0.1,
                "starts": 1,
                "max_iter": 30,
            },
            "design": {
                "delta_E": {"init": 0.1, "lower": 0.02, "upper": 0.3},
                "mu_off": {"init": 0.1, "lower": 0.0},
            },
            "constraint": {"slip_1": {"upper": 0.005}},
        }
    )
    result = optimize(spec)
    (start,) = result.starts
    assert start["status"] == "max_iter" and start["lowest_at"] == 10
    assert start["lowest_loss"] < start["final_loss"] - 0.5, start
    # the loss is -mean_speed / (the start's mean_speed) at the end, with no
    # constraint term there (slip_1 holds)
    assert start["final_loss"] == pytest.approx(
        -start["objective"] / result.start_value, rel=1e-9
    )
    note = (
        "1 of 1 starts ended at a loss above the lowest they passed (start 0:"
        f" {start['final_loss']:.6g} at its end, {start['lowest_loss']:.6g} after 10"
        " iterations): each start reports where it ended, not the best point it"
        ' passed; try a smaller learning_rate than 0.1, or optimizer = "lbfgs"'
    )
    assert note in result.notes


def test_sensitivities_of_a_search_stopped_at_max_iter_are_said_to_be_unconverged(
    tmp_path, capsys
):
    """Found 2026-12-25: a search stopped at max_iter printed a bound's sensitivity for
    a constraint inside its bound (heat_input 99.99 J of 100: the multipliers of where it
    stopped, not of the optimum's active bound) with nothing said. Now a note says so."""
    path = tmp_path / "opt.toml"
    path.write_text(
        HEAT_LIMITED_LIFT.format(maximize="false", max_iter=2, init=9.0, side="upper")
    )
    assert main(["optimize", str(path), "--out", str(tmp_path / "out")]) == 0
    doc = json.loads((tmp_path / "out" / "optimize.json").read_text())
    (start,) = doc["starts"]
    (held,) = doc["constraints"]
    assert start["status"] == "max_iter" and held["sensitivity"]["upper"]
    said = [n for n in doc["notes"] if "bound sensitivities printed (heat_input" in n]
    assert len(said) == 1 and "only as far as the search converged" in said[0]
    assert said[0] in capsys.readouterr().out
