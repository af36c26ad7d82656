"""No traceback, ever, for anything a user can type or point at: one line on stderr
naming the field, the value and what is allowed, exit status 2 (130 for Ctrl-C),
nothing written, no previous result destroyed."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import jax
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from recipes import GOOD_TRACE, LIFT_RECIPE, SMALL_SWEEP

import caterjax as cj
from caterjax.cli.main import main
from caterjax.design import sweep as sweep_module
from caterjax.errors import InputError
from caterjax.io.traces import load_trace
from caterjax.models.parameters import NONNEG, NONPOS, POSITIVE

OPTIMIZE_SPEC = """
[sweep]
model = "lift"
t_end = 2.0
[optimize]
objective = "t_90"
[design.M_max]
init = 2.0
lower = 1.7
upper = 4.0
"""


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    return err


def _refused(capsys, args, out, *expected) -> str:
    """main(args) exits 2 with one line holding every expected text; out not made."""
    assert main(args) == 2
    err = _one_line(capsys)
    for text in expected:
        assert text in err, err
    assert not Path(out).exists() or not any(Path(out).iterdir())
    return err


def _snapshot(folder: Path) -> dict:
    return {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


# -- --set: per-segment lists --------------------------------------------------------


def test_per_segment_masses_from_a_comma_list_run_and_reach_the_summary(tmp_path):
    out = tmp_path / "o"
    assert (
        main(["simulate", "crawl", "--set", "m=0.2,0.3", "--t-end", "1", "--out", str(out)])
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["params"]["m"] == [0.2, 0.3]


@pytest.mark.parametrize("setting", ["crawl b=0.1,0.2", "lift M_max=1,2", "crawl w=1,2"])
def test_a_comma_list_for_a_scalar_parameter_exits_2(tmp_path, capsys, setting):
    model, item = setting.split()
    out = tmp_path / "o"
    args = ["simulate", model, "--set", item, "--out", str(out)]
    _refused(capsys, args, out, "takes one number")


# (model, --set item, what is said of the value: the bad part of a comma list)
NOT_NUMBERS = [
    ("crawl", "k_E_hot=abc", "it is not a number"),
    ("crawl", "n_segments=three", "it is not a number"),
    ("crawl", "m=0.2,", "'' is not a number"),
    ("planar", "m=0.2,x", "'x' is not a number"),
]


@pytest.mark.parametrize(("model", "item", "said"), NOT_NUMBERS)
def test_a_set_value_that_is_no_number_names_the_set_and_what_is_allowed(
    tmp_path, capsys, model, item, said
):
    """Found 2026-12-25: `--set k_E_hot=abc` said "k_E_hot = 'abc' is not a number" and
    `--set m=0.2,` "m = '' is not a number": neither --set nor what is allowed."""
    out = tmp_path / "o"
    name, _, text = item.partition("=")
    allowed = "a finite number" + (
        ", or a comma list of them, one per segment" if name == "m" else ""
    )
    err = _refused(capsys, ["simulate", model, "--set", item, "--out", str(out)], out)
    assert err == (
        f"caterjax: error: --set {name} = {text!r} is not allowed: {said}; allowed:"
        f" {allowed}"
    )


@pytest.mark.parametrize(
    ("model", "items"),
    [
        ("crawl", ["k_E_hot=5", "k_E_hot=20"]),
        ("crawl", ["n_segments=3", "n_segments=4"]),  # a static option too
        ("crawl", ["m=0.2", " m =0.3"]),  # the same name, spaced otherwise
    ],
)
def test_a_parameter_set_twice_exits_2(tmp_path, capsys, model, items):
    # until 2026-12-24 the last one silently won: a typo ran with a value not meant
    out = tmp_path / "o"
    args = ["simulate", model, *(x for item in items for x in ("--set", item))]
    name = items[0].split("=")[0]
    err = _refused(capsys, [*args, "--out", str(out)], out, f"--set {name} is given twice")
    assert all(item.split("=")[1] in err for item in items), err


@pytest.mark.parametrize("item", ["V=abc", "V=1_0", "m=0.2,0_3", "n_segments=1_0"])
def test_a_set_value_that_is_no_number_says_what_is_allowed(tmp_path, capsys, item):
    """Found 2026-12-25: "V = 'abc' is not a number" said only what was wrong, and
    float() read Python's "1_0" as 10 (a typo of 1.0 ran at ten times the voltage; a
    trace file refuses it)."""
    out = tmp_path / "o"
    model = "lift" if item.startswith("V") else "crawl"
    args = ["simulate", model, "--preset", "prototype", "--set", item, "--out", str(out)]
    name, text = item.split("=")
    value = text.split(",")[-1]
    said = "it is" if value == text else f"{value!r} is"
    _refused(capsys, args, out, f"--set {name} = {text!r} is not allowed: {said} not a")


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["simulate", "lift", "--t-end", "1_0"], "argument --t-end: '1_0' is not allowed"),
        (["simulate", "lift", "--dt", "abc"], "argument --dt: 'abc' is not allowed"),
        (["simulate", "lift", "--tol", "1_0"], "argument --tol: '1_0' is not allowed"),
        (["sweep", "s.toml", "--memory-mb", "1_0"], "argument --memory-mb: '1_0' is"),
        (["predict", "r.json", "--samples", "2_0"], "argument --samples: '2_0' is not"),
        (["predict", "r.json", "--seed", "x"], "argument --seed: 'x' is not allowed"),
    ],
)
def test_a_numeric_option_that_is_no_plain_number_says_what_is_allowed(
    tmp_path, capsys, args, expected
):
    """Found 2026-12-25: float() and int() read Python's "1_0" as 10 (--t-end 1_0 ran
    ten times a typo of 1.0), and argparse's refusal of 'abc' ("invalid float value")
    did not say what is allowed."""
    out = tmp_path / "o"
    err = _refused(capsys, [*args, "--out", str(out)], out, expected)
    assert err.endswith(("a number, e.g. 6, 0.5 or 1e-3", "an integer, e.g. 200"))


def test_n_segments_other_than_the_programmes_names_both(tmp_path, capsys):
    # until 2026-12-24: "programme is for 2 segments; allowed: one for n_segments = 3",
    # naming neither the file nor --set
    out = tmp_path / "o"
    prog = Path(__file__).parent.parent / "programmes" / "crawl_lift_roll.toml"
    args = ["simulate", "planar", "--programme", str(prog), "--set", "n_segments=3"]
    _refused(
        capsys,
        [*args, "--out", str(out)],
        out,
        "--set n_segments = 3 is not allowed with --programme",
        "crawl_lift_roll.toml",
        "for 2 segments",
        "allowed: n_segments = 2",
    )


def test_set_programme_points_to_the_option(tmp_path, capsys):
    out = tmp_path / "o"
    args = ["simulate", "planar", "--set", "programme=p.toml", "--out", str(out)]
    _refused(capsys, args, out, "--set programme is not allowed", "--programme FILE")


SHIPPED = Path(__file__).parent.parent
RUNS_WITH = {
    "fit/paper_lift.toml": ("'fit'", "a fit recipe", "caterjax fit RECIPE --out DIR"),
    "sweeps/lift_power.toml": ("'vary'", "a sweep spec", "caterjax sweep SPEC"),
    "sweeps/optimize_crawl.toml": (
        "'optimize'",
        "an optimisation spec",
        "caterjax optimize SPEC",
    ),
    "programmes/crawl_lift_roll.toml": (
        "'block'",
        "a programme",
        "caterjax simulate planar --programme FILE",
    ),
}


@pytest.mark.parametrize(
    ("command", "given", "reads"),
    [
        (["optimize", "{f}"], "fit/paper_lift.toml", "spec"),
        (["sweep", "{f}"], "programmes/crawl_lift_roll.toml", "spec"),
        (["fit", "{f}"], "sweeps/lift_power.toml", "recipe"),
        (["fit", "{f}"], "programmes/crawl_lift_roll.toml", "recipe"),
        (["compare", "{f}", "{f}"], "sweeps/optimize_crawl.toml", "recipe"),
        (["simulate", "planar", "--programme", "{f}"], "fit/paper_lift.toml", "programme"),
    ],
)
def test_a_file_given_to_the_wrong_command_names_the_command_that_runs_it(
    tmp_path, capsys, command, given, reads
):
    """Found 2026-12-25: `caterjax optimize fit/paper_lift.toml` said "unknown field
    'fit' (did you mean 'title'?)", `caterjax fit` of a sweep spec "unknown field
    'vary'", a recipe given as a programme "unknown field 'fit'": only a sweep and an
    optimisation spec given to each other's command said what they were. Now every
    kind of input file does."""
    out = tmp_path / "o"
    path = str(SHIPPED / given)
    args = [a.format(f=path) for a in command]
    if command[0] != "compare":
        args += ["--out", str(out)]
    table, what, runs = RUNS_WITH[given]
    err = _refused(
        capsys,
        args,
        out,
        f"{reads} {path}: unknown field {table}: it is a table of {what}",
        f"(run it with `{runs}",
    )
    assert "did you mean" not in err


@pytest.mark.parametrize(
    "args",
    [
        ["lift", "--set", "V=8"],  # the supply voltage of an instant lift
        ["crawl", "--preset", "prototype", "--set", "k_E_hot=5"],  # thermal stiffness
        ["planar", "--activation", "thermal", "--set", "k_L_hot=1"],
        ["planar", "--set", "phase_12=2"],  # beyond the default programme's phases
        # a coil an instant crawl has not: refused for that, not for E_D_o > E_d
        # (until 2026-12-24 its relation was checked first)
        ["crawl", "--set", "E_d=0.02"],
    ],
)
def test_a_parameter_the_run_ignores_exits_2(tmp_path, capsys, args):
    """A --set the run would silently ignore is refused, naming it and the activation."""
    out = tmp_path / "o"
    name = args[-1].split("=")[0]
    _refused(
        capsys, ["simulate", *args, "--out", str(out)], out, f"--set {name}", "no effect"
    )


# -- run sizes -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["crawl", "--t-end", "1e7"], "would need 1e+10 steps"),
        (["crawl", "--dt", "1e-9"], "would need 6e+09 steps"),
        (["crawl", "--t-end", "1e308"], "steps; allowed: at most 1e+08 steps"),
        (["crawl", "--dt", "1e-300"], "steps; allowed: at most 1e+08 steps"),
        (["lift", "--t-end", "1e9"], "would need 2e+11 steps"),
        (["crawl", "--t-end", "1e5"], "GB for the saved trajectory; allowed: at most 4 GB"),
    ],
)
def test_run_sizes_are_checked_before_anything_runs(tmp_path, capsys, args, expected):
    out = tmp_path / "o"
    _refused(capsys, ["simulate", *args, "--out", str(out)], out, expected)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["lift", "--t-end", "0"], "--t-end = 0.0 s is not allowed: it must be > 0"),
        (["lift", "--dt", "-1"], "--dt = -1.0 s is not allowed: it must be > 0"),
        (
            ["lift", "--dt", "2", "--t-end", "1"],
            "--dt = 2.0 s is not allowed: it must be <= --t-end = 1.0 s",
        ),
        (
            ["lift", "--dt", "7"],
            "--dt = 7.0 s is not allowed: it must be <= t_end (the default) = 6.0 s",
        ),
        (
            ["lift", "--t-end", "1e9", "--dt", "1"],
            "--t-end = 1000000000.0 s with --dt ="
            " 1.0 s would need 1e+09 steps; allowed: at most 1e+08 steps per run (a larger"
            " --dt or a shorter --t-end)",
        ),
        (
            ["crawl", "--t-end", "1e5"],
            "--t-end = 100000.0 s with dt (the crawl model's"
            " default) = 0.001 s (saving every 1 steps) would need 8 GB for the saved"
            " trajectory; allowed: at most 4 GB (a larger --dt or a shorter --t-end)",
        ),
    ],
)
def test_simulate_names_the_options_the_user_wrote(tmp_path, capsys, args, expected):
    """Found 2026-12-25: `simulate lift --t-end -1` said "t_end = -1.0 s is not
    allowed", a field the user never wrote; a message names --t-end and --dt where
    the value came from them, and says whose default it is otherwise."""
    out = tmp_path / "o"
    _refused(capsys, ["simulate", *args, "--out", str(out)], out, f"error: {expected}")


def test_a_run_shorter_than_the_default_step_takes_two_steps_as_in_python(tmp_path):
    """Found 2026-12-25: `simulate lift --t-end 1e-3` was refused, blaming "dt (the lift
    model's default) = 0.005 s", and so was a programme played once at t_phase = 1e-7
    (1.4e-6 s long), where `caterjax.simulate` ran it; now the command line does as the
    library does: two steps, whose error is estimated (a given step: still refused)."""
    out = tmp_path / "o"
    assert main(["simulate", "lift", "--t-end", "1e-3", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["dt"] == 5e-4 and math.isfinite(summary["err_est"])
    assert len((out / "trajectory.csv").read_text().splitlines()) == 4  # header, 3
    programme = Path(__file__).parent.parent / "programmes" / "crawl_lift_roll.toml"
    args = ["simulate", "planar", "--programme", str(programme), "--set", "t_phase=1e-7"]
    assert main([*args, "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["t_end"] < 0.0005
    assert (
        main(["simulate", "lift", "--t-end", "1e-3", "--dt", "0.005", "--out", str(out)])
        == 2
    )


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["crawl", "--scheme", "rk45"], "--scheme = 'rk45' is not allowed: choose one of"),
        (["planar", "--scheme", "exact_flow"], "model 'planar' has no exact stiff flow"),
    ],
)
def test_a_bad_scheme_is_refused_before_anything_runs(tmp_path, capsys, args, expected):
    out = tmp_path / "o"
    _refused(capsys, ["simulate", *args, "--out", str(out)], out, expected)


def test_simulate_with_the_exact_flow_reports_its_scheme(tmp_path):
    out = tmp_path / "o"
    args = ["simulate", "crawl", "--scheme", "exact_flow", "--dt", "2e-3", "--t-end", "1"]
    assert main([*args, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scheme"] == "exact_flow" and summary["dt"] == 2e-3


def test_a_recipe_run_too_long_is_refused_while_loading(tmp_path, capsys):
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    recipe = tmp_path / "r.toml"
    recipe.write_text(LIFT_RECIPE.replace("t_end = 2.0", "t_end = 2.0e9"))
    out = tmp_path / "o"
    _refused(capsys, ["fit", str(recipe), "--out", str(out)], out, "steps", "at most 1e+08")


@pytest.mark.parametrize(
    ("vary", "expected"),
    [
        (
            'method = "grid"\n[vary.M_max]\nlower = 1.0\nupper = 3.0\nnum = 100000\n'
            "[vary.b_r]\nlower = 0.0\nupper = 1.0\nnum = 100000",
            "grid of 100000 x 100000 = 1e+10 designs is not allowed: at most 1e+07",
        ),
        (
            'method = "lhs"\nn = 1000000000000\n[vary.M_max]\nlower = 1.0\nupper = 3.0',
            "lhs of sweep.n = 1000000000000 = 1e+12 designs is not allowed",
        ),
        (
            'method = "grid"\n[vary.M_max]\nlower = 1.0\nupper = 3.0\nnum = 1000000000000',
            "vary.M_max.num = 1000000000000 is not allowed: at most 1e+07",
        ),
    ],
)
def test_a_huge_sweep_is_refused_while_parsing(tmp_path, capsys, vary, expected):
    spec = tmp_path / "s.toml"
    spec.write_text(f'[sweep]\nmodel = "lift"\nt_end = 1.0\n{vary}\n')
    out = tmp_path / "o"
    _refused(capsys, ["sweep", str(spec), "--out", str(out)], out, expected)


def test_a_sweep_metric_step_longer_than_the_run_is_refused(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(SMALL_SWEEP.replace("dt = 1e-2", "dt = 1e-2\nmetric_dt = 2.0"))
    out = tmp_path / "o"
    _refused(
        capsys, ["sweep", str(spec), "--out", str(out)], out, "metric_dt = 2.0 s", "<="
    )


@pytest.mark.parametrize("budget", ["1e9", "inf", "-1"])
def test_a_memory_budget_beyond_the_limit_is_refused(tmp_path, capsys, budget):
    spec = tmp_path / "s.toml"
    spec.write_text(SMALL_SWEEP)
    out = tmp_path / "o"
    args = ["sweep", str(spec), "--out", str(out), "--memory-mb", budget]
    _refused(capsys, args, out, "--memory-mb", "<= 3814")


# -- recipes and optimiser settings --------------------------------------------------


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (('columns = ["phi"]', "columns = [1]"), "a list of column names"),
        (('columns = ["phi"]', "columns = []"), "a non-empty list"),
        (('columns = ["phi"]', 'columns = ["phi", "phi"]'), "repeats a column"),
        (
            ('columns = ["phi"]', 'columns = ["sigma_phi"]\nsigma = 0.1'),
            "'sigma_phi', a standard-deviation column",
        ),
        (("lower = 1.6", "lower = -5.0"), "free.M_max.lower = -5.0 is not allowed"),
        (
            ("t_end = 2.0", "t_end = 2.0\nset = { M_max = 2.0 }"),
            "M_max is both fixed (experiment[0].set.M_max) and free",
        ),
        (("title", "fit = { learning_rate = -0.1 }\ntitle"), "learning_rate = -0.1"),
        (("title", "fit = { gtol = -1e-6 }\ntitle"), "fit.gtol = -1e-06 is not allowed"),
        (("title", "fit = { ftol = -1.0 }\ntitle"), "fit.ftol = -1.0 is not allowed"),
        (("title", "fit = { starts = 100000 }\ntitle"), "at most 1000"),
        (("title", "fit = { max_iter = 0 }\ntitle"), "fit.max_iter = 0"),
        (('model = "lift"', "model = 1"), "experiment[0].model = 1 is not allowed"),
    ],
)
def test_recipe_holes_exit_2_with_one_line(tmp_path, capsys, change, expected):
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    recipe = tmp_path / "r.toml"
    recipe.write_text(LIFT_RECIPE.replace(*change, 1))
    out = tmp_path / "o"
    err = _refused(capsys, ["fit", str(recipe), "--out", str(out)], out, expected)
    assert err.count(str(recipe)) <= 1, err  # named once, not once per layer


@pytest.mark.parametrize(
    ("field", "expected"),
    [
        ("learning_rate = -1.0", "optimize.learning_rate = -1.0 is not allowed"),
        ("gtol = -1.0", "optimize.gtol = -1.0 is not allowed"),
        ("ftol = -1.0", "optimize.ftol = -1.0 is not allowed"),
        ("starts = 5000", "optimize.starts = 5000 is not allowed"),
        ('optimizer = "sgd"', "optimize.optimizer = 'sgd'"),
    ],
)
def test_optimize_spec_optimiser_fields_are_checked(tmp_path, capsys, field, expected):
    spec = tmp_path / "o.toml"
    spec.write_text(
        OPTIMIZE_SPEC.replace('objective = "t_90"', f'objective = "t_90"\n{field}')
    )
    out = tmp_path / "o"
    _refused(capsys, ["optimize", str(spec), "--out", str(out)], out, expected)


# -- files the operating system refuses ----------------------------------------------


def test_an_unreadable_trace_file_is_one_line(tmp_path, capsys, monkeypatch):
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    recipe = tmp_path / "r.toml"
    recipe.write_text(LIFT_RECIPE)
    real = Path.read_bytes  # the loader reads bytes (to say where a non-UTF-8 one is)

    def denied(self, *args, **kwargs):
        if self.name == "trace.csv":
            raise PermissionError(13, "Permission denied", str(self))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_bytes", denied)
    out = tmp_path / "o"
    _refused(
        capsys,
        ["fit", str(recipe), "--out", str(out)],
        out,
        "cannot be read",
        "Permission denied",
    )
    with pytest.raises(InputError, match="cannot be read"):
        load_trace(tmp_path / "trace.csv")


def test_a_trace_path_that_is_a_folder_is_one_line(tmp_path, capsys):
    (tmp_path / "trace.csv").mkdir()
    recipe = tmp_path / "r.toml"
    recipe.write_text(LIFT_RECIPE)
    out = tmp_path / "o"
    _refused(capsys, ["fit", str(recipe), "--out", str(out)], out, "is not a file")


def test_out_naming_an_existing_file_is_refused_and_the_file_kept(tmp_path, capsys):
    out = tmp_path / "taken"
    out.write_text("keep me")
    assert main(["simulate", "lift", "--out", str(out)]) == 2
    assert "is an existing file" in _one_line(capsys)
    assert out.read_text() == "keep me"


@pytest.mark.parametrize("where", ["under_a_file", "proc"])
def test_out_that_cannot_be_created_is_refused_before_running(tmp_path, capsys, where):
    if where == "proc":
        if not Path("/proc/self").exists():
            pytest.skip("no /proc")
        out = "/proc/caterjax-test/x"
    else:
        (tmp_path / "file").write_text("")
        out = str(tmp_path / "file" / "sub")
    assert main(["simulate", "lift", "--out", out]) == 2
    assert "cannot create or write the folder" in _one_line(capsys)


def test_an_empty_out_is_refused(tmp_path, capsys, monkeypatch):
    """--out '' would be the current folder: refused, nothing written there."""
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "lift", "--t-end", "0.1", "--out", ""]) == 2
    assert "--out = '' is not allowed" in _one_line(capsys)
    assert not list(tmp_path.iterdir())


def test_an_unwritable_out_is_refused_before_running(tmp_path, capsys, monkeypatch):
    import caterjax.cli.common as common

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    ran = []
    monkeypatch.setattr(common.tempfile, "mkstemp", denied)
    monkeypatch.setattr("caterjax.cli.simulate.simulate", lambda *a, **k: ran.append(1))
    out = tmp_path / "new" / "o"
    assert main(["simulate", "lift", "--out", str(out)]) == 2
    assert "Permission denied" in _one_line(capsys)
    assert not ran  # nothing computed
    assert not (tmp_path / "new").exists()  # the folders it made are removed again


def test_an_os_error_while_writing_is_one_line_and_keeps_the_previous_files(
    tmp_path, capsys, monkeypatch
):
    out = tmp_path / "o"
    assert main(["simulate", "lift", "--t-end", "1", "--out", str(out)]) == 0
    before = _snapshot(out)

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device", str(out / "summary.json"))

    monkeypatch.setattr("caterjax.io.files.write_json", full)
    capsys.readouterr()
    assert (
        main(["simulate", "lift", "--t-end", "1", "--set", "M_max=2.5", "--out", str(out)])
        == 2
    )
    assert "No space left on device" in _one_line(capsys)
    assert _snapshot(out) == before  # trajectory.csv, written first, is the old one too


def test_a_failing_rerun_leaves_the_previous_outputs_intact(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["simulate", "lift", "--t-end", "1", "--out", str(out)]) == 0
    before = _snapshot(out)
    for bad in (["--set", "M_max=-1"], ["--t-end", "1e9"], ["--dt", "nan"]):
        assert main(["simulate", "lift", *bad, "--out", str(out)]) == 2
        assert _snapshot(out) == before


# -- Ctrl-C --------------------------------------------------------------------------


def test_ctrl_c_is_one_line_and_status_130(tmp_path, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("caterjax.cli.simulate.simulate", interrupted)
    assert main(["simulate", "lift", "--out", str(tmp_path / "o")]) == 130
    assert _one_line(capsys) == "caterjax: interrupted"


def test_sigterm_is_one_line_and_status_143_and_leaves_no_partial_files(
    tmp_path, capsys, monkeypatch
):
    """SIGTERM (kill, a batch system's time limit) stops a command as Ctrl-C does: one
    line, status 143 (until 2026-12-25 the process died at once, status -15, with no
    message and a temporary file left where it was writing), the previous outputs kept;
    the handler is the caller's again afterwards."""
    out = tmp_path / "o"
    args = ["simulate", "lift", "--t-end", "1", "--plot"]
    assert main([*args, "--out", str(out)]) == 0
    before = _snapshot(out)

    def terminated(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr("caterjax.report.figures.plot_run", terminated)
    capsys.readouterr()

    def callers(signum, frame):  # reached only if main did not handle SIGTERM itself
        raise RuntimeError("SIGTERM reached the caller's handler")

    previous = signal.signal(signal.SIGTERM, callers)
    try:
        assert main([*args, "--set", "M_max=2.5", "--out", str(out)]) == 143
        assert signal.getsignal(signal.SIGTERM) is callers
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert _one_line(capsys) == "caterjax: terminated (SIGTERM)"
    assert _snapshot(out) == before


def test_ctrl_c_while_writing_leaves_no_mix_of_new_and_old_files(
    tmp_path, capsys, monkeypatch
):
    """Interrupted after the trajectory and summary are written, while the figure is
    drawn: the folder holds the previous run's files, all of them, and a new folder
    is removed again."""
    out = tmp_path / "o"
    args = ["simulate", "lift", "--t-end", "1", "--plot"]
    assert main([*args, "--out", str(out)]) == 0
    before = _snapshot(out)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("caterjax.report.figures.plot_run", interrupted)
    capsys.readouterr()
    assert main([*args, "--set", "M_max=2.5", "--out", str(out)]) == 130
    assert _one_line(capsys) == "caterjax: interrupted"
    assert _snapshot(out) == before
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in before)
    new = tmp_path / "new"
    assert main([*args, "--out", str(new)]) == 130
    assert not new.exists()


def test_closed_output_pipe_stops_quietly_with_sigpipe_status():
    """`caterjax params | head`: the reader goes away; no message, no traceback, status
    141 (what a shell reports for SIGPIPE), not 2, which means bad input."""
    read, write = os.pipe()
    os.close(read)  # every write to the pipe now fails with EPIPE
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "caterjax.cli", "params"],
            stdout=write,
            stderr=subprocess.PIPE,
            text=True,
        )
    finally:
        os.close(write)
    assert (proc.returncode, proc.stderr) == (141, "")


# -- sweep resume edges --------------------------------------------------------------


def _sweep(tmp_path, *extra, text=SMALL_SWEEP):
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    return main(["sweep", str(spec), "--out", str(tmp_path / "out"), *extra])


def test_resume_with_a_corrupt_sweep_json_is_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.json").write_text("{not json")
    assert _sweep(tmp_path, "--resume") == 2
    assert "is not a sweep record" in _one_line(capsys)
    assert (out / "sweep.json").read_text() == "{not json"
    (out / "sweep.json").write_text('{"fingerprint": "x"}')
    assert _sweep(tmp_path, "--resume") == 2
    assert "is not a sweep record (KeyError)" in _one_line(capsys)
    # a chunk size a resume cannot plan by (until 2026-12-24 a traceback from range()
    # when the fingerprint matched, as in a record edited by hand), runs no list
    assert _sweep(tmp_path) == 0
    info = json.loads((out / "sweep.json").read_text())
    capsys.readouterr()
    for field, value, expected in [
        ("chunk_size", 0, "(chunk_size = 0, not an integer >= 1)"),
        ("chunk_size", 1.5, "(chunk_size = 1.5, not an integer >= 1)"),
        ("runs", "x", "(runs = 'x', not a list)"),
    ]:
        (out / "sweep.json").write_text(json.dumps({**info, field: value}))
        assert _sweep(tmp_path, "--resume") == 2
        assert f"is not a sweep record {expected}; allowed:" in _one_line(capsys)


def test_a_refused_resume_prints_nothing_on_stdout(tmp_path, capsys):
    """The banner comes only once the resume is allowed: a refused one prints its one
    error line on stderr and nothing on stdout, and leaves DIR as it was."""
    assert _sweep(tmp_path) == 0
    before = _snapshot(tmp_path / "out")
    capsys.readouterr()
    other = SMALL_SWEEP.replace("2.4]", "2.6]")
    assert _sweep(tmp_path, "--resume", text=other) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    # the fields that differ, named (until 2026-12-25 only "another spec")
    changed = "vary.M_max.values[3] = 2.4, now 2.6"
    assert f"sweep.json was written with another spec ({changed}); allowed:" in err
    assert _sweep(tmp_path, "--resume", "--tol", "1e-3") == 2  # the CLI's overrides too
    captured = capsys.readouterr()
    assert captured.out == "" and "written with tol none (now 0.001)" in captured.err
    (tmp_path / "out" / "sweep.json").write_text("{not json")
    before[Path("sweep.json")] = b"{not json"
    assert _sweep(tmp_path, "--resume") == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "is not a sweep record" in captured.err
    assert _snapshot(tmp_path / "out") == before


def test_resume_without_a_sweep_json_says_so_and_runs_afresh(tmp_path, capsys):
    assert _sweep(tmp_path, "--resume") == 0
    err = capsys.readouterr().err
    assert "no " in err and "sweep.json to continue; a fresh run starts" in err
    assert (tmp_path / "out" / "results.csv").exists()


def test_resume_removes_temporary_files_a_kill_left(tmp_path):
    assert _sweep(tmp_path) == 0
    out = tmp_path / "out"
    left = [out / ".results.csv.abc.tmp", out / "parts" / ".chunk_00001.csv.xyz.tmp"]
    for path in left:
        path.write_text("half")
    assert _sweep(tmp_path, "--resume") == 0
    assert not any(p.exists() for p in left)


def test_a_new_run_keeps_the_previous_result_until_its_own_is_complete(
    tmp_path, capsys, monkeypatch
):
    assert _sweep(tmp_path) == 0
    out = tmp_path / "out"
    # one design per device and chunk: 4 chunks on 1 device, 2 on 2 (the command line
    # asks for one device per core when it is the first to start JAX in this process);
    # the interruption below is in the second
    info = json.loads((out / "sweep.json").read_text())
    chunks = info["chunks"]
    assert (
        info["chunk_size"] == len(jax.local_devices())
        and chunks == -(-4 // info["chunk_size"]) >= 2
    )
    before = _snapshot(out)
    real, calls = sweep_module._program, {"n": 0}

    def interrupting(*args):
        fn = real(*args)

        def wrapped(varied, coarse, substeps):
            calls["n"] += 1
            if calls["n"] == 2:
                raise KeyboardInterrupt
            return fn(varied, coarse, substeps)

        return wrapped

    monkeypatch.setattr(sweep_module, "_program", interrupting)
    other = SMALL_SWEEP.replace("2.4]", "2.6]")
    assert _sweep(tmp_path, text=other) == 130  # interrupted: the old result stays
    after = {k: v for k, v in _snapshot(out).items() if k.parts[0] != ".next"}
    assert after == before
    monkeypatch.setattr(sweep_module, "_program", real)
    assert _sweep(tmp_path, "--resume", text=other) == 0  # continues .next, swaps
    assert not (out / ".next").exists() and not (out / ".old").exists()
    table = (out / "results.csv").read_text()
    assert "2.6" in table and "2.4" not in table
    assert json.loads((out / "sweep.json").read_text())["complete"]
    parts = sorted(p.name for p in (out / "parts").iterdir())
    assert parts == [f"chunk_{i:05d}.csv" for i in range(chunks)]
    capsys.readouterr()


# -- property-based: generated bad values ----------------------------------------------

NUMBER_JUNK = st.sampled_from(
    ["", "abc", "1,,2", "1e", "0x10", "--1", "1 2", "nan", "inf", "-inf", "NaN"]
)


def _bad_for(allowed: str):
    """Values outside an allowed range (text), or not finite numbers at all."""
    out = [NUMBER_JUNK]
    if allowed in (POSITIVE, NONNEG):
        out.append(st.floats(-1e300, -1e-6).map(repr))
    if allowed == POSITIVE:
        out.append(st.just("0"))
    if allowed == NONPOS:
        out.append(st.floats(1e-6, 1e300).map(repr))
    return st.one_of(out)


def _parameters() -> list[tuple[str, str, str]]:
    """(model, parameter, allowed range) of every parameter of every registered model."""
    models = [cj.models.get(name) for name in cj.models.names()]
    return [
        (cls.name, name, cls.params_type.info(name)["allowed"])
        for cls in models
        for name in cls.params_type.names()
    ]


def _bad_setting():
    return st.sampled_from(_parameters()).flatmap(
        lambda p: _bad_for(p[2]).map(lambda v: ["simulate", p[0], "--set", f"{p[1]}={v}"])
    )


def _bad_horizon():
    model = st.sampled_from(["crawl", "lift"])
    t_end = st.one_of(
        NUMBER_JUNK,
        st.floats(-1e300, 0.0).map(repr),
        st.floats(1e9, 1e308).map(repr),
    )
    dt = st.one_of(
        NUMBER_JUNK,
        st.floats(-1e300, 0.0).map(repr),
        st.floats(1e-300, 5e-8).map(repr),
        st.floats(7.0, 1e300).map(repr),  # longer than the default 6 s run
    )
    return st.one_of(
        model.flatmap(lambda m: t_end.map(lambda v: ["simulate", m, f"--t-end={v}"])),
        model.flatmap(lambda m: dt.map(lambda v: ["simulate", m, f"--dt={v}"])),
    )


@given(args=st.one_of(_bad_setting(), _bad_horizon()))
# found by this test (2026-12-18): I = m R**2 of the Python float overflowed before R was
# checked, a traceback instead of the one line
@example(args=["simulate", "lift", "--set", "R=-1.3407807929942597e+154"])
def test_generated_bad_values_exit_2_with_one_line_and_write_nothing(
    tmp_path, capsys, args
):
    out = tmp_path / "generated"
    assert main([*args, "--out", str(out)]) == 2, args
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("caterjax: error: "), (args, err)
    assert not out.exists(), args


def _extreme_setting():
    """An allowed but extreme value of one parameter of one model (text)."""
    big = st.sampled_from([1e-300, 1e-30, 1e30, 1.3e154, 1e200, 1.7e308])

    def values(allowed):
        if allowed in (POSITIVE, NONNEG):
            return big
        if allowed == NONPOS:
            return big.map(lambda v: -v)
        return st.one_of(big, big.map(lambda v: -v))

    return st.sampled_from(_parameters()).flatmap(
        lambda p: values(p[2]).map(lambda v: ["simulate", p[0], "--set", f"{p[1]}={v!r}"])
    )


# its space is finite (every parameter of every model at 6 or 12 values) and was run
# whole on 2026-12-18 (696 runs); 30 of them here, each a compiled run
@settings(max_examples=30)
@given(args=_extreme_setting())
# found by this test (2026-12-18): a planar run that diverged has no finite
# displacement, and the headline formatted None
@example(args=["simulate", "planar", "--set", "height=1e200"])
# found by this test (2026-12-18): listing the ~1e298 phases a tiny t_phase plays in
# the summary ran out of memory (the worker was killed)
@example(args=["simulate", "planar", "--set", "t_phase=1e-300"])
def test_extreme_allowed_values_run_or_are_refused_never_a_traceback(
    tmp_path, capsys, args
):
    """A value inside a parameter's allowed range, however extreme, either runs (exit 0,
    flagged not ok where it diverged) or is refused with one line (exit 2, a rule
    between parameters); an exception out of main is a failure."""
    out = Path(tempfile.mkdtemp(dir=tmp_path)) / "extreme"  # one per example
    status = main([*args, "--t-end", "0.05", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    if status == 2:
        assert len(err.splitlines()) == 1 and err.startswith("caterjax: error: "), err
        assert not out.exists(), args
    else:
        assert status == 0, (args, err)
        assert (out / "summary.json").exists(), args


HEADER = "t [s],phi [rad],sigma_phi [rad]"
BAD_HEADERS = st.one_of(
    st.sampled_from(
        [
            "t,phi [rad]",
            "t [s],phi",
            "t [ms],phi [rad]",
            "phi [rad],t [s]",
            "t [s],phii [rad]",
            "t [s],phi [deg]",
            "t [s],phi [rad],phi [rad]",
            "t [s],sigma_phi [rad]",
            "t [s],phi [rad],",
            "t [s]",
            "t [s],phi [rad],x1 [m]",
            "0.0,0.1",
        ]
    ),
    st.text(
        st.characters(blacklist_categories=("Cs",), blacklist_characters="#"), min_size=1
    ).filter(lambda h: h.strip() and "[" not in h),
)
BAD_CELLS = st.sampled_from(
    ["", "x", "nan", "inf", "-inf", "1e999", "1,2", "0x1", "1e", "..", "+-1", "1_0"]
)


def _trace_with_bad_cell(cell, row, col):
    rows = [[0.0, 0.0, 0.01], [0.5, 0.3, 0.01], [1.0, 1.2, 0.01]]
    cells = [[repr(x) for x in r] for r in rows]
    cells[row][col] = cell
    return HEADER + "\n" + "\n".join(",".join(r) for r in cells) + "\n"


BAD_FILES = st.one_of(
    st.binary(max_size=200).map(lambda b: b"\xff" + b),  # not UTF-8
    st.text(st.characters(blacklist_categories=("Cs",)), max_size=200).map(str.encode),
    BAD_HEADERS.map(lambda h: (h + "\n0.0,0.0\n1.0,1.0\n").encode()),
    st.tuples(BAD_CELLS, st.integers(0, 2), st.integers(0, 2)).map(
        lambda a: _trace_with_bad_cell(*a).encode()
    ),
    st.sampled_from(
        [
            HEADER + "\n0.0,0.0,0.01\n",  # one row
            HEADER + "\n0.0,0.0,0.01\n0.0,0.1,0.01\n",  # time not increasing
            HEADER + "\n-1.0,0.0,0.01\n0.0,0.1,0.01\n",  # negative time
            HEADER + "\n0.0,0.0,0.0\n1.0,0.1,0.01\n",  # sigma 0
            HEADER + "\n0.0,0.0\n1.0,0.1,0.01\n",  # short row
            HEADER + "\n0.0,0.0,0.01\n# late comment\n1.0,0.1,0.01\n",
            "t [s],phi [rad]\n0.0,\x000.1\n1.0,0.2\n",  # NUL
        ]
    ).map(str.encode),
)


@given(content=BAD_FILES)
def test_generated_bad_trace_files_raise_one_line_input_errors(tmp_path, content):
    path = tmp_path / "trace.csv"
    path.write_bytes(content)
    with pytest.raises(InputError) as info:
        load_trace(path)
    assert len(str(info.value).splitlines()) == 1, str(info.value)


@pytest.mark.parametrize("command", ["sweep", "optimize", "fit"])
def test_a_title_that_is_no_text_exits_2(tmp_path, capsys, command):
    """Found 2026-12-24: `title = 3` was taken (a fit printed it as its title)."""
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    body = {
        "sweep": '[sweep]\nmodel = "lift"\n[vary.M_max]\nvalues = [2.0]\n',
        "optimize": '[sweep]\nmodel = "lift"\n[design.M_max]\nlower = 1.6\nupper = 3\n',
        "fit": LIFT_RECIPE.replace('title = "test"\n', ""),
    }[command]
    path = tmp_path / "spec.toml"
    path.write_text("title = 3\n" + body)
    out = tmp_path / "o"
    _refused(
        capsys, [command, str(path), "--out", str(out)], out, "title = 3 is not allowed"
    )


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('title = 3\n[sweep]\nmodel = "lift"\nt_end = 2.0\n[vary.M_max]\nvalues = [1.5]\n',
         'title = 3 is not allowed: it must be text (in "quotes")'),
        ('[sweep]\nmodel = "lift"\nt_end = 2.0\n[vary.M_max]\nvalues = 3\n',
         "vary.M_max.values = 3 is not allowed: it must be an array ([...])"),
        ('[sweep]\nmodel = "lift"\nt_end = 2.0\n[vary.M_max]\nvalues = [1, 2]\n'
         'log = "yes"\n',
         "vary.M_max.log = 'yes' is not allowed: it must be true or false"),
    ],
)  # fmt: skip
def test_a_field_of_the_wrong_kind_is_named_in_tomls_words(
    tmp_path, capsys, text, expected
):
    """Found 2026-12-25: 'title = 3 is not allowed: it must be a str' (Python's name
    for the type, and 'a bool', 'a list'); a spec's author writes TOML."""
    _refused(capsys, ["sweep", *_spec(tmp_path, text)], tmp_path / "out", expected)


def _spec(tmp_path, text):
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    return [str(spec), "--out", str(tmp_path / "out")]
