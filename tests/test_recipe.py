"""Recipes: the shipped ones load and match the paper's numbers; every recipe or trace
error gives exit status 2, one line naming the problem, and no output."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from recipes import GOOD_TRACE, LIFT_RECIPE

from caterjax.cli.main import main
from caterjax.inference.measurements import EventTime, PointValue, TraceMeasurement
from caterjax.io.recipe import load_recipe

ROOT = Path(__file__).resolve().parents[1]
RECIPES = sorted((ROOT / "fit").glob("*.toml"))


def test_every_shipped_recipe_loads():
    assert len(RECIPES) >= 6
    for path in RECIPES:
        problem, settings, _ = load_recipe(path)
        assert problem.free and problem.measurements, path


def test_recipe_targets_are_the_papers_numbers():
    """The recipes' targets equal data/paper_results.json (spec section 5)."""
    results = {r["id"]: r["value"] for r in _paper_results()}
    expected = {
        ("paper_crawl", "x1"): results["crawl_x1_6s"],
        ("paper_crawl", "x2"): results["crawl_x2_6s"],
        ("paper_crawl", "v1"): results["crawl_v1_1s"],
        ("paper_crawl", "v2"): results["crawl_v2_1s"],
        ("paper_lift", "phi"): results["lift_t90_simulation"],
        ("prototype_lift", "phi"): results["lift_t90_prototype"],
    }
    for (recipe, column), value in expected.items():
        problem, _, _ = load_recipe(ROOT / "fit" / f"{recipe}.toml")
        (meas,) = [m for m in problem.measurements if m.column == column]
        assert meas.value == value
        if isinstance(meas, EventTime):
            assert meas.level == pytest.approx(math.pi / 2, rel=1e-15)
    joint, _, _ = load_recipe(ROOT / "fit" / "joint_lift.toml")
    assert sorted(m.value for m in joint.measurements) == sorted(
        [results["lift_t90_simulation"], results["lift_t90_prototype"]]
    )


def _paper_results():
    doc = json.loads((ROOT / "data" / "paper_results.json").read_text())
    return doc["results"] if isinstance(doc, dict) else doc


def test_measurement_kinds_are_built(tmp_path):
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    recipe = tmp_path / "r.toml"
    recipe.write_text(
        LIFT_RECIPE
        + '[[measurement]]\ntype = "point"\ncolumn = "omega"\ntime = 1.0\nvalue = 1.0\n'
        + "sigma = 0.1\n"
    )
    problem, _, _ = load_recipe(recipe)
    kinds = [type(m) for m in problem.measurements]
    assert kinds == [TraceMeasurement, PointValue]


def test_a_recipe_read_without_its_data_keeps_its_parameters(tmp_path):
    """data=False (predict's): no trace file is read, not even one that is gone; the
    free parameters, the trace's time offset among them, and the point are the same as
    with the data."""
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    recipe = tmp_path / "r.toml"
    recipe.write_text(
        LIFT_RECIPE.replace('columns = ["phi"]\n', "")
        + 'columns = ["phi"]\ntime_offset = { lower = -0.1, upper = 0.1 }\n'
        + '[[measurement]]\ntype = "point"\ncolumn = "omega"\ntime = 1.0\nvalue = 1.0\n'
        + "sigma = 0.1\n"
    )
    full, _, _ = load_recipe(recipe)
    (tmp_path / "trace.csv").unlink()
    bare, _, _ = load_recipe(recipe, data=False)
    assert bare.free == full.free and bare.names[-1] == "time_offset.e"
    assert repr(bare.experiments) == repr(full.experiments)  # (params hold arrays)
    assert [type(m) for m in bare.measurements] == [PointValue]
    with pytest.raises(Exception, match="trace.csv"):
        load_recipe(recipe)


def test_an_experiment_runs_with_the_scheme_it_names(tmp_path):
    """`scheme` in [[experiment]] is the integrator of that experiment's runs (fits,
    profiles, figures); without it, the default."""
    import numpy as np

    from caterjax import ExactFlow, simulate

    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    recipe = tmp_path / "r.toml"
    recipe.write_text(
        LIFT_RECIPE.replace("t_end = 2.0", 't_end = 2.0\nscheme = "exact_flow"')
    )
    problem, _, _ = load_recipe(recipe)
    (exp,) = problem.experiments
    assert exp.scheme == ExactFlow()
    got = exp.run({"M_max": 2.5}).q
    want = simulate(exp.model, exp.params.replace(M_max=2.5), 2.0, scheme=ExactFlow()).q
    np.testing.assert_array_equal(got, want)
    default = simulate(exp.model, exp.params.replace(M_max=2.5), 2.0).q
    assert np.max(np.abs(np.asarray(got) - np.asarray(default))) > 1e-6  # not the default


def test_an_experiment_keeps_the_tol_it_names(tmp_path):
    """`tol` in [[experiment]] (m or rad, as `caterjax simulate --tol`); without it None."""
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    recipe = tmp_path / "r.toml"
    recipe.write_text(LIFT_RECIPE.replace("t_end = 2.0", "t_end = 2.0\ntol = 1e-3"))
    assert load_recipe(recipe)[0].experiments[0].tol == 1e-3
    recipe.write_text(LIFT_RECIPE)
    assert load_recipe(recipe)[0].experiments[0].tol is None


def _run(tmp_path, capsys, recipe_text, trace_text=GOOD_TRACE):
    (tmp_path / "trace.csv").write_text(trace_text)
    recipe = tmp_path / "r.toml"
    recipe.write_text(recipe_text)
    out = tmp_path / "out"
    status = main(["fit", str(recipe), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    assert not out.exists()  # nothing written
    return err


SHIFTED_TRACE = (
    '[[measurement]]\ntype = "trace"\nfile = "trace.csv"\ncolumns = ["phi"]\n'
    "time_offset = { lower = -0.1, upper = 0.1 }\n"
)


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (("[free.M_max]", "[free.M_maxx]"), ["M_maxx", "did you mean 'M_max'"]),
        (("lower = 1.6\nupper = 5.0", "lower = 5.0\nupper = 1.6"), ["reversed", "lower"]),
        (  # until 2026-12-25 without what to do for no bound
            ("lower = 1.6\nupper = 5.0", "lower = 1.6\nupper = inf"),
            ["free.M_max.upper = inf", "finite; leave the field out for its default"],
        ),
        (("init = 1.9", "init = 9.0"), ["init", "strictly between"]),
        (  # named as the recipe's field (it was the trace file's requirement)
            ('columns = ["phi"]', 'columns = ["omega"]'),
            [
                "measurement[0].columns lists 'omega', which is missing from trace"
                " trace.csv; allowed: its value columns (phi)"
            ],
        ),
        (  # found 2026-12-24: "t" passed the name check and raised KeyError
            ('columns = ["phi"]', 'columns = ["t"]'),
            ["measurement[0].columns lists 't', the time", "value columns"],
        ),
        (  # named as the recipe's field, not as the trace file's requirement
            ('columns = ["phi"]', 'columns = ["phii"]'),
            ["measurement[0].columns lists 'phii'", "did you mean 'phi'"],
        ),
        (
            ('columns = ["phi"]', 'columns = ["x0"]'),
            ["'x0'", "indices start at 1: did you mean 'x1'"],
        ),
        (('model = "lift"', 'model = "lifts"'), ["model", "crawl, lift"]),
        (('type = "trace"', 'type = "curve"'), ["type", "curve"]),
        (("t_end = 2.0", "t_end = -2.0"), ["experiment[0].t_end = -2.0 s", "> 0"]),
        (("t_end = 2.0", "t_end = nan"), ["experiment[0].t_end = nan", "finite"]),
        (("t_end = 2.0", 't_end = "2"'), ["experiment[0].t_end = '2'", "a number"]),
        (("t_end = 2.0", "t_end = 2.0\ndt = nan"), ["experiment[0].dt = nan", "finite"]),
        (
            ("t_end = 2.0", 't_end = 2.0\nscheme = "exact"'),
            ["experiment[0].scheme = 'exact'", "did you mean 'exact_flow'"],
        ),
        (
            ('name = "e"', 'name = "e"\nset = { m = -1.0 }'),
            ["experiment[0].set.m = -1.0 is not allowed: it must be > 0 (finite) in kg"],
        ),
        (  # the supply voltage of an instant lift: refused, not silently ignored
            ('name = "e"', 'name = "e"\nset = { V = 9.0 }'),
            ["experiment[0].set.V is not allowed: it has no effect", "'instant'"],
        ),
        (  # a coil an instant lift has not: refused for that, not for L_D_o > L_d
            ('name = "e"', 'name = "e"\nset = { L_d = 0.02 }'),
            ["experiment[0].set.L_d is not allowed: it has no effect", "'instant'"],
        ),
        (  # found 2026-12-24: fitted, and reported only as "not identifiable"
            ("[free.M_max]\ninit = 1.9\nlower = 1.6\nupper = 5.0", "[free.V]"),
            ["free.V is not allowed: it has no effect on this run", "'instant'"],
        ),
        (("t_end = 2.0", "t_end = 2.0\ntol = 0.0"), ["experiment[0].tol = 0.0", "> 0"]),
        (("t_end = 2.0", "t_end = 2.0\ntol = nan"), ["experiment[0].tol = nan", "finite"]),
        (("t_end = 2.0", 't_end = 2.0\ntol = "1e-3"'), ["tol", "number"]),
        (  # 6.7e7 steps, 1.3e8 at the half step the step's error runs
            ("t_end = 2.0", "t_end = 2.0\ndt = 3e-8"),
            [
                "a fit also runs experiment[0] at half its step",
                "experiment[0].t_end = 2.0 s with experiment[0].dt / 2 = 1.5e-08 s",
                "1.33e+08 steps",
            ],
        ),
        (  # 4e6 steps; a tol may ask for 16x that, the step's error for 32x: 1.28e8
            ("t_end = 2.0", "t_end = 2.0\ndt = 5e-7\ntol = 1e-3"),
            [
                "with experiment[0].tol, a fit may run experiment[0] at dt / 32",
                "experiment[0].dt / 32 = 1.5625e-08 s",
                "1.28e+08 steps",
            ],
        ),
        (  # found 2026-12-24: fitted to the never-reached event's surrogate time,
            # R_s "well determined" from a run that ends before the event
            (
                'columns = ["phi"]',
                'columns = ["phi"]\n[[measurement]]\ntype = "event"\ncolumn = "phi"\n'
                "level_deg = 90.0\nvalue = 4.64\nsigma = 0.05",
            ),
            [
                "measurement[1].value = 4.64 s is outside the run of experiment[0]",
                "0 to experiment[0].t_end = 2.0 s",
            ],
        ),
        (  # found 2026-12-25: level = 90 (meant as degrees) was never crossed
            (
                'columns = ["phi"]',
                'columns = ["phi"]\n[[measurement]]\ntype = "event"\ncolumn = "phi"\n'
                "level = 90.0\nvalue = 1.5\nsigma = 0.05",
            ),
            [
                "measurement[1].level = 90.0 rad is more than a full turn",
                "allowed: |measurement[1].level| <= 2 pi, or level_deg = 90.0 for degrees",
            ],
        ),
        (  # found 2026-12-25: a level the coordinate starts above was fitted, and
            # reported "not reached" with a negative model time
            (
                'columns = ["phi"]',
                'columns = ["phi"]\n[[measurement]]\ntype = "event"\ncolumn = "phi"\n'
                "level_deg = -10.0\nvalue = 1.5\nsigma = 0.05",
            ),
            [
                "measurement[1].level_deg = -10.0 deg (-0.174533 rad) is not allowed: phi"
                " starts at 0 rad (at rest, at the experiment's values), at or above the"
                " level, and an event time is the first upward crossing of it; allowed: a"
                " level above 0 rad (time a falling coordinate by a point or trace"
                " measurement)"
            ],
        ),
        (
            (
                'columns = ["phi"]',
                'columns = ["phi"]\n[[measurement]]\ntype = "event"\ncolumn = "phi"\n'
                "level = 0.0\nvalue = 1.5\nsigma = 0.05",
            ),
            ["measurement[1].level = 0.0 rad is not allowed: phi starts at 0 rad"],
        ),
        (  # the recipe was named twice ("recipe r.toml: recipe r.toml: ...")
            ('model = "lift"', 'model = "crawl"\nn_segments = 2.5'),
            ["experiment[0].n_segments = 2.5 is not allowed: an integer"],
        ),
        (
            ('model = "lift"', 'model = "crawl"\nn_segments = 0'),
            ["experiment[0].n_segments = 0 is not allowed", "an integer >= 2"],
        ),
        (  # a default init outside the bounds: the message said init = 1.9, a value
            # the recipe does not hold, without saying where it came from
            ("init = 1.9\nlower = 1.6", "lower = 2.0"),
            [
                "free.M_max.init = 1.9 is not allowed",
                "free.M_max.init is not given: its default is M_max of experiment 'e'",
            ],
        ),
        (  # the default init 0 outside the offset's bounds: said where it came from
            (
                'columns = ["phi"]',
                'columns = ["phi"]\ntime_offset = { lower = 0.1, upper = 0.5 }',
            ),
            [
                "measurement[0].time_offset.init = 0.0 is not allowed",
                "(measurement[0].time_offset.init is not given: its default is 0;",
            ],
        ),
        (("title", "titel"), ["titel", "did you mean 'title'"]),
        (
            ('title = "test"', 'title = "test"\n[fit]\nscreen = -5'),
            ["screen", "-5", "0 (no"],
        ),
        (
            ('title = "test"', 'title = "test"\n[fit]\nstarts = 1\nscreen = 9'),
            ["with fit.starts >= 2", "max(1, fit.starts - 1)"],
        ),
        (
            ('title = "test"', 'title = "test"\n[fit]\nstarts = 8\nscreen = 3'),
            ["screen", "7"],
        ),
        # found 2026-12-24: a trace without time_offset beside one with it, on the same
        # experiment, was run unshifted, on another clock than its neighbour's
        (
            ('columns = ["phi"]', 'columns = ["phi"]\n' + SHIFTED_TRACE),
            [
                "measurement[0] has no time_offset, but measurement[1], a trace of the"
                " same experiment 'e', has one; allowed: the same time_offset table on"
                " every trace of one experiment (they share its clock)"
            ],
        ),
        (
            ("[[measurement]]", SHIFTED_TRACE + "[[measurement]]"),
            ["measurement[1] has no time_offset, but measurement[0], a trace"],
        ),
        (  # found 2026-12-25: "missing field 'measurement[0].experiment'", no choices
            (
                "[[measurement]]",
                '[[experiment]]\nname = "f"\nmodel = "lift"\nt_end = 2.0\n[[measurement]]',
            ),
            [
                "missing field 'measurement[0].experiment': a recipe with 2 experiments"
                " names the measurement's; allowed: e, f"
            ],
        ),
    ],
)
def test_recipe_errors(tmp_path, capsys, change, expected):
    err = _run(tmp_path, capsys, LIFT_RECIPE.replace(*change))
    for word in expected:
        assert word in err, err
    assert err.count("r.toml") <= 1, err  # the recipe is named once at most


# found 2026-12-24: these named the table, then the bare field ("experiment[0]: t_end =
# -2.0 s ...", "experiment[0]: preset = ...", "measurement[0]: column 'x9' ...") or named
# a trace's time offset as a free parameter the recipe does not write
# ("free.time_offset.e.init = ...")
POINT = '[[measurement]]\ntype = "point"\ncolumn = "phi"\ntime = 1.0\nvalue = 0.5\n'


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (("t_end = 2.0", "t_end = 2.0\ndt = -1.0"), "experiment[0].dt = -1.0 s is not"),
        (
            ("t_end = 2.0", "t_end = 2.0\ndt = 5.0"),
            "experiment[0].dt = 5.0 s is not allowed: it must be <= experiment[0].t_end"
            " = 2.0 s",
        ),
        (
            ("t_end = 2.0", "t_end = 2.0\ndt = 1e-9"),
            "experiment[0].t_end = 2.0 s with experiment[0].dt = 1e-09 s would need",
        ),
        (
            ("t_end = 2.0", 't_end = 2.0\npreset = "papr"'),
            "experiment[0].preset = 'papr' is not allowed: choose one of paper",
        ),
        (
            ("t_end = 2.0", 't_end = 2.0\nactivation = "hot"'),
            "experiment[0].activation = 'hot' is not allowed: choose one of instant",
        ),
        (  # a relation between parameters: named by the table the values are in
            ("t_end = 2.0", 't_end = 2.0\nactivation = "thermal"\nset = { L_d = 7e-3 }'),
            "experiment[0].set: L_D_o = 0.0065 m is not allowed: the outer coil diameter",
        ),
        (
            ("t_end = 2.0", "t_end = 2.0\nset = { m = 1e300, R = 1e300 }"),
            "experiment[0].set: I = m R^2 = inf kg m^2",
        ),
        (
            ("[free.M_max]", "[free.M_maxx]"),
            "free.M_maxx: 'M_maxx' is not a parameter of any experiment's model",
        ),
        (
            ('columns = ["phi"]', 'columns = ["phi"]\nsigma = -1.0'),
            "measurement[0].sigma = -1.0 is not allowed: it must be > 0",
        ),
        (
            ('columns = ["phi"]', 'columns = ["phi"]\nsigma = 1e-300'),
            "measurement[0].sigma = 1e-300 is not allowed with phi = 0.0 at t = 0.0 s in"
            " trace.csv",
        ),
        (
            ("t_end = 2.0", "t_end = 0.8"),
            "measurement[0]: trace trace.csv has phi at t = 0.0 to 1.0 s, outside the run"
            " of experiment[0]; allowed: 0 to experiment[0].t_end = 0.8 s (or a"
            " measurement[0].time_offset)",
        ),
        (
            ('columns = ["phi"]', 'columns = ["phi"]\ntime_offset = { init = 1.0 }'),
            "missing field 'measurement[0].time_offset.lower'",
        ),
        (
            (
                'columns = ["phi"]',
                'columns = ["phi"]\ntime_offset = {init = 0.9, lower = -0.1, upper = 0.5}',
            ),
            "measurement[0].time_offset.init = 0.9 is not allowed: it must lie strictly"
            " between measurement[0].time_offset.lower = -0.1 and"
            " measurement[0].time_offset.upper = 0.5",
        ),
        (
            (
                'columns = ["phi"]',
                'columns = ["phi"]\ntime_offset = { lower = 0.5, upper = -0.5 }',
            ),
            "measurement[0].time_offset.lower = 0.5 and measurement[0].time_offset.upper"
            " = -0.5 are reversed",
        ),
        (
            (
                'columns = ["phi"]',
                'columns = ["phi"]\ntime_offset = { lower = -1.5, upper = 0.5 }',
            ),
            "measurement[0].time_offset.lower = -1.5 s puts the last sample t = 1.0 s at"
            " model time 2.5 s, past experiment[0].t_end = 2.0 s; allowed:"
            " experiment[0].t_end >= last data time - measurement[0].time_offset.lower",
        ),
        (
            (
                "[[measurement]]",
                POINT.replace('"phi"', '"x9"') + "sigma = 0.1\n[[measurement]]",
            ),
            "measurement[0].column = 'x9' is not a column of the lift model of"
            " experiment[0] (instant activation); allowed: phi, omega",
        ),
        (
            (
                "[[measurement]]",
                POINT.replace("1.0", "3.0") + "sigma = 0.1\n[[measurement]]",
            ),
            "measurement[0].time = 3.0 s is outside the run of experiment[0]; allowed: 0"
            " to experiment[0].t_end = 2.0 s",
        ),
        (
            (
                "[[measurement]]",
                '[[measurement]]\ntype = "event"\ncolumn = "omega"\nlevel = 1.0\n'
                "value = 1.0\nsigma = 0.1\n[[measurement]]",
            ),
            "measurement[0].column = 'omega' is not allowed for an event time; allowed:"
            " phi",
        ),
    ],
)
def test_recipe_messages_name_each_field_as_the_recipe_writes_it(
    tmp_path, capsys, change, expected
):
    err = _run(tmp_path, capsys, LIFT_RECIPE.replace(*change))
    assert expected in err, err
    assert err.count("r.toml") == 1, err


@pytest.mark.parametrize(
    ("experiment", "expected"),
    [
        (
            "n_segments = 1",
            "experiment[0].n_segments = 1 is not allowed: it must be an integer >= 2",
        ),
        (
            'programme = "prog.toml"\nn_segments = 3',
            "experiment[0].programme = 'prog.toml' is for 2 segments; allowed: one for"
            " experiment[0].n_segments = 3",
        ),
    ],
)
def test_a_recipes_static_options_are_named_with_their_table(
    tmp_path, capsys, experiment, expected
):
    (tmp_path / "prog.toml").write_text(
        (ROOT / "programmes" / "crawl_lift_roll.toml").read_text()
    )
    text = (
        '[free.k_E_hot]\ninit = 10.0\n[[experiment]]\nname = "e"\nmodel = "planar"\n'
        f"t_end = 2.0\n{experiment}\n{POINT.replace('phi', 'x1')}sigma = 0.1\n"
    )
    err = _run(tmp_path, capsys, text)
    assert expected in err, err


@pytest.mark.parametrize(
    ("sigma", "expected"),
    [
        ("0.0", "measurement[0].sigma = 0.0 is not allowed: it must be > 0"),
        (
            "1e-300",
            "measurement[0].sigma = 1e-300 is not allowed with measurement[0].value = 0.5:"
            " the normalised residual (model - value) / sigma would overflow",
        ),
    ],
)
@pytest.mark.parametrize("label", ["", 'label = "angle"\n'])
def test_a_point_measurements_sigma_is_named_as_its_field(
    tmp_path, capsys, sigma, expected, label
):
    """The error names the field as the recipe writes it, with or without a label (until
    2026-12-24 'measurement[0] (point): sigma = 0.0 ...', or 'measurement[0]: angle:
    sigma = ...'), and shows sigma as a number."""
    point = (
        '[[measurement]]\ntype = "point"\ncolumn = "phi"\ntime = 1.0\nvalue = 0.5\n'
        f"sigma = {sigma}\n{label}"
    )
    text = LIFT_RECIPE[: LIFT_RECIPE.index("[[measurement]]")] + point
    err = _run(tmp_path, capsys, text)
    assert expected in err and "(point)" not in err and "angle" not in err, err
    assert "np.float64" not in err


@pytest.mark.parametrize(
    ("trace", "expected"),
    [
        ("", ["empty"]),
        ("t [s],phi [rad]\n0.0,0.0\n0.5,0.3\n0.4,0.5\n", ["increasing", "row"]),
        ("t [s],phi [rad]\n0.0,0.0\n0.5,nan\n1.0,0.5\n", ["phi", "NaN"]),
        ("t [s],phi [deg]\n0.0,0.0\n0.5,10\n1.0,50\n", ["deg", "rad"]),
        ("t [s],phii [rad]\n0.0,0.0\n0.5,0.3\n", ["phii", "phi"]),
        # found 2026-12-18: a residual (model - value) / sigma that overflows made
        # z = -inf and a "converged" fit with chi^2 = inf
        (
            "t [s],phi [rad],sigma_phi [rad]\n0.0,0.0,0.01\n0.5,0.3,1e-300\n",
            [
                "measurement[0]: at t = 0.5 s in trace.csv, sigma_phi = 1e-300 is not"
                " allowed with phi = 0.3",
                "would overflow",
                "sigma >= 1e-100",
            ],
        ),
        (
            "t [s],phi [rad],sigma_phi [rad]\n0.0,0.0,0.01\n0.5,1e300,0.01\n",
            [
                "sigma_phi = 0.01 is not allowed with phi = 1e+300",
                "|value| <= 1e+100 sigma",
            ],
        ),
    ],
)
def test_trace_errors_through_the_cli(tmp_path, capsys, trace, expected):
    err = _run(tmp_path, capsys, LIFT_RECIPE, trace)
    for word in expected:
        assert word.lower() in err.lower(), err


def test_a_trace_files_error_names_the_recipe_and_its_measurement(tmp_path, capsys):
    """Found 2026-12-25 (a lab's recipe with two traces): a missing or bad trace file
    was "/abs/path.csv: trace file does not exist", without the recipe or which
    measurement's file (relative to the recipe, not the working directory)."""
    text = LIFT_RECIPE.replace('file = "trace.csv"', 'file = "data/run1.csv"')
    assert 'file = "data/run1.csv"' in text
    err = _run(tmp_path, capsys, text)
    missing = tmp_path / "data" / "run1.csv"
    assert err == (
        f"caterjax: error: recipe {tmp_path / 'r.toml'}: measurement[0].file ="
        f" 'data/run1.csv': {missing}: trace file does not exist"
    )
    err = _run(tmp_path, capsys, LIFT_RECIPE, "t (s),phi (rad)\n0,0\n1,1\n")
    assert err.startswith(
        f"caterjax: error: recipe {tmp_path / 'r.toml'}: measurement[0].file ="
        f" 'trace.csv': {tmp_path / 'trace.csv'}: header column 1 't (s)'"
    ), err


def test_missing_recipe_and_invalid_toml(tmp_path, capsys):
    assert main(["fit", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[fit\n")
    assert main(["fit", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "not valid TOML" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["fit", "sweep"])
def test_an_integer_too_long_to_read_is_one_line(tmp_path, capsys, command):
    """Found 2026-12-25: tomllib reads an integer with int(), which refuses more than
    4300 digits with a ValueError (not a TOMLDecodeError): a traceback for a recipe or
    spec with `init = 111...1`."""
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    text = LIFT_RECIPE if command == "fit" else '[sweep]\nmodel = "lift"\nt_end = 1.0\n'
    path = tmp_path / "long.toml"
    path.write_text(text + "# a digit too many\nx = " + "1" * 4301 + "\n")
    line = text.count("\n") + 2
    out = tmp_path / "o"
    assert main([command, str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"caterjax: error: {'recipe' if command == 'fit' else 'spec'} {path} is not"
        f" allowed: an integer of more than 4300 digits on line {line}; allowed:"
        " numbers a float holds, e.g. 1e300"
    )
    assert not out.exists()


def test_a_recipe_saved_with_a_byte_order_mark_loads(tmp_path):
    """Windows editors (Notepad) save UTF-8 with a byte-order mark; the recipe is read
    as UTF-8 text without it, as a trace file is (it was 'not valid TOML: Invalid
    statement (at line 1, column 1)'), and a non-ASCII title is read as written."""
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    recipe = tmp_path / "r.toml"
    text = LIFT_RECIPE.replace(
        'title = "test"', 'title = "lift, \u03c3 = 0.01 rad, 20 \u00b0C"'
    )
    recipe.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode("utf-8"))
    problem, _, doc = load_recipe(recipe)
    assert problem.names == ("M_max",)
    assert doc["title"] == "lift, \u03c3 = 0.01 rad, 20 \u00b0C"


@pytest.mark.parametrize(("text", "screen"), [("screen = 0", 0), ("screen = 64", 64)])
def test_screen_zero_is_off_and_a_count_is_kept(tmp_path, text, screen):
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    recipe = tmp_path / "r.toml"
    recipe.write_text(
        LIFT_RECIPE.replace('title = "test"', f'title = "test"\n[fit]\n{text}')
    )
    _, settings, _ = load_recipe(recipe)
    assert settings.screen == screen


@pytest.mark.parametrize("fixed_I", [None, 0.004])
def test_a_free_mass_of_a_lift_moves_its_inertia_unless_the_recipe_sets_it(
    tmp_path, fixed_I
):
    """The lift's I = m R^2 (docs/model.md) follows a free m as it follows --set m and a
    sweep's m; a recipe's `set I` stays as given. Until 2026-12-24 a fit's experiment
    kept the preset's I whatever m (t_90 1.1528 s against 1.2028 s at m = 0.22 kg)."""
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    text = LIFT_RECIPE.replace("[free.M_max]\ninit = 1.9", "[free.m]\ninit = 0.2")
    text = text.replace("lower = 1.6\nupper = 5.0", "lower = 0.1\nupper = 0.4")
    if fixed_I is not None:
        text = text.replace('name = "e"', f'name = "e"\nset = {{ I = {fixed_I} }}')
    recipe = tmp_path / "r.toml"
    recipe.write_text(text)
    (exp,) = load_recipe(recipe)[0].experiments
    params = exp.with_values({"m": 0.22})
    assert params.m == 0.22
    want = 0.22 * exp.params.R**2 if fixed_I is None else fixed_I
    assert float(params.I) == pytest.approx(want, rel=1e-15)


COIL = LIFT_RECIPE.replace(
    "[free.M_max]\ninit = 1.9\nlower = 1.6\nupper = 5.0", "[free.NAME]\nBOUNDS"
).replace('model = "lift"', 'model = "lift"\npreset = "prototype"')


@pytest.mark.parametrize(
    ("name", "bounds", "expected"),
    [
        (
            "L_D_o",
            "init = 5e-4\nlower = 1e-4\nupper = 1e-2",
            "free.L_D_o.init = 0.0005: L_D_o = 0.0005 m is not allowed: the outer coil"
            " diameter must exceed the wire diameter L_d = 0.00075 m",
        ),
        (
            "L_D_o",
            "init = 5e-3\nlower = 5e-4\nupper = 1e-2",
            "free.L_D_o.lower = 0.0005: L_D_o = 0.0005 m is not allowed",
        ),
        (
            "L_D_o",
            "init = 5e-3\nupper = 1e-2",
            "free.L_D_o needs a lower bound: at the default free.L_D_o.lower = 0.0,"
            " L_D_o = 0.0 m is not allowed",
        ),
        (
            "L_d",
            "init = 5e-4\nlower = 1e-4",
            "free.L_d needs an upper bound: at the default free.L_d.upper = inf, L_D_o",
        ),
    ],
)
def test_a_free_coil_diameter_keeps_the_coil_possible(
    tmp_path, capsys, name, bounds, expected
):
    """The start and both bounds keep D_o > d (a fit searches between the bounds);
    before 2026-12-24 each of these was fitted."""
    err = _run(tmp_path, capsys, COIL.replace("NAME", name).replace("BOUNDS", bounds))
    assert expected in err, err


def test_a_free_coil_diameter_within_the_relation_loads(tmp_path):
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    recipe = tmp_path / "r.toml"
    recipe.write_text(
        COIL.replace("NAME", "L_D_o").replace("BOUNDS", "init = 5e-3\nlower = 1e-3")
    )
    problem = load_recipe(recipe)[0]
    assert [p.name for p in problem.free] == ["L_D_o"]


def test_an_experiment_shorter_than_the_default_step_runs_two_steps(tmp_path):
    """Found 2026-12-25: an experiment with t_end below its model's default step and no
    dt was refused ('dt = 0.005 s ... must be <= t_end'), where `caterjax.simulate`
    ran it; now its step is t_end / 2 (`run_limits.default_step`)."""
    trace = "t [s],phi [rad],sigma_phi [rad]\n0.0,0.0,0.01\n0.001,0.0,0.01\n"
    (tmp_path / "trace.csv").write_text(trace)
    recipe = tmp_path / "r.toml"
    recipe.write_text(LIFT_RECIPE.replace("t_end = 2.0", "t_end = 0.002"))
    assert load_recipe(recipe)[0].experiments[0].dt == 0.001
