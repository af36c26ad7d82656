"""The command line: docs/model.md files, figures, and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import caterjax
from caterjax.cli.main import main


def _header(path):
    """The column names of a trajectory.csv header ('name [unit]' cells)."""
    return [c.split(" [")[0] for c in path.read_text().splitlines()[0].split(",")]


def test_simulate_crawl_writes_spec_files_and_figure(tmp_path, capsys):
    out = tmp_path / "crawl"
    args = ["simulate", "crawl", "--set", "n_segments=3", "--t-end", "3", "--plot"]
    assert main([*args, "--out", str(out)]) == 0
    assert _header(out / "trajectory.csv") == ["t", "x1", "x2", "x3", "v1", "v2", "v3"]
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert data[0, 0] == 0 and data[-1, 0] == pytest.approx(3.0, abs=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["params"]["k_E_hot"] == 10.0 and summary["n_segments"] == 3
    np.testing.assert_allclose(summary["displacement"], data[-1, 1:4], rtol=1e-9)
    np.testing.assert_allclose(summary["mean_speed"], data[-1, 1:4] / 3.0, rtol=1e-9)
    assert (out / "crawl.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "displacement" in capsys.readouterr().out


def test_a_later_run_into_the_same_folder_leaves_no_earlier_figure(tmp_path):
    """A run without --plot after one with it: the earlier crawl.png (of other
    parameters) would sit beside the new trajectory as if it were its figure."""
    out = str(tmp_path / "run")
    assert main(["simulate", "crawl", "--t-end", "1", "--plot", "--out", out]) == 0
    assert (tmp_path / "run" / "crawl.png").exists()
    assert main(["simulate", "crawl", "--t-end", "1", "--set", "b=0.01", "--out", out]) == 0
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == [
        "summary.json", "trajectory.csv"
    ]  # fmt: skip


def test_simulate_thermal_lift_columns_and_t90(tmp_path):
    out = tmp_path / "lift"
    assert main(["simulate", "lift", "--preset", "prototype", "--out", str(out)]) == 0
    assert _header(out / "trajectory.csv") == ["t", "phi", "omega", "T_L"]
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header == "t [s],phi [rad],omega [rad/s],T_L [degC]"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["activation"] == "thermal"
    assert summary["t_90"] == pytest.approx(4.24, abs=0.01)  # docs/model.md


def test_t90_is_null_when_never_reached(tmp_path):
    out = tmp_path / "lift"
    assert main(["simulate", "lift", "--set", "M_max=1.0", "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["t_90"] is None


def test_the_figure_of_a_run_that_is_not_ok_says_so(tmp_path, monkeypatch):
    # a step of 0.25 s diverges (the crawl "moves" 88 m): summary.json says ok false
    # with its reasons; until 2026-12-24 the figure showed the numbers as if they held
    import caterjax.report.figures as figures

    titles, save = [], figures.save

    def keep_title(fig, path, rect=None):
        titles.append(fig._suptitle.get_text() if fig._suptitle else "")
        save(fig, path, rect)

    monkeypatch.setattr(figures, "save", keep_title)
    out = tmp_path / "bad"
    args = ["simulate", "crawl", "--t-end", "1", "--dt", "0.3", "--plot"]
    assert main([*args, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["ok"]
    assert titles[0].startswith("run not ok: ")
    assert "step too large" in titles[0] and "stroke stop" in titles[0]
    assert main([*args[:2], "--t-end", "1", "--plot", "--out", str(tmp_path / "a")]) == 0
    assert titles[1] == ""  # an ok run's figure has no such line


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["crawl", "--set", "m=-1"], "m = -1.0 is not allowed"),
        (["crawl", "--set", "mu_of=1"], "did you mean 'mu_off'"),
        (["crawl", "--set", "n_segments=1"], "n_segments = 1 is not allowed"),
        (["crawl", "--set", "w=0"], "w = 0.0 is not allowed"),
        (["crawl", "--set", "b=nan"], "b = nan is not allowed"),
        (["crawl", "--set", "k_E_hot=inf"], "k_E_hot = inf is not allowed"),
        (["crawl", "--dt", "0"], "error: --dt = 0.0 s is not allowed"),
        (["crawl", "--t-end", "-1"], "error: --t-end = -1.0 s is not allowed"),
        (["crawl", "--activation", "hot"], "activation = 'hot' is not allowed"),
        (["crawl", "--preset", "protoype"], "did you mean 'prototype'"),
        (["crawl", "--set", "m=0.2,0.3,0.4"], "m has shape (3,)"),
        (["lift", "--set", "I=0"], "I = 0.0 is not allowed"),
        (["lift", "--set", "phi_s=-1"], "phi_s = -1.0 is not allowed"),
        (["lift", "--set", "n_segments=3"], "n_segments in --set is not allowed for lift"),
        # the coil of a thermal lift (an instant one has none: "no effect on this run")
        (
            ["lift", "--activation", "thermal", "--set", "L_D_o=0.0005"],
            "L_D_o = 0.0005 m is not allowed",
        ),
        (["lift", "--set", "M_max"], "write NAME=VALUE"),
        # the lift's moment is M_max a_L: the shear moduli have no effect (until
        # 2026-12-25 a thermal lift took them and ran unchanged)
        (
            ["lift", "--activation", "thermal", "--set", "G_M=1e9"],
            "--set G_M is not allowed: it has no effect on this run (the lift's moment",
        ),
        (["lift", "--set", "G_A=1e9"], "--set G_A is not allowed: it has no effect"),
        (["walk"], "invalid choice"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_no_output(tmp_path, capsys, args, expected):
    out = tmp_path / "out"
    assert main(["simulate", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expected in err, err
    assert not out.exists()


def test_console_script_has_no_traceback(tmp_path):
    """The installed entry point: status 2, one line on stderr, nothing on stdout."""
    cmd = [sys.executable, "-m", "caterjax.cli", "simulate", "crawl", "--set", "m=0"]
    proc = subprocess.run(
        [*cmd, "--out", str(tmp_path / "o")], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "caterjax: error: m = 0.0 is not allowed: it must be > 0 (finite) in kg"
    ]
    assert proc.stdout == ""


@pytest.mark.parametrize("model", ["crawl", "lift"])
def test_params_lists_every_parameter_with_unit_and_range(capsys, model):
    assert main(["params", model]) == 0
    out = capsys.readouterr().out
    cls = caterjax.models.get(model)
    rows = {line.split()[0]: line for line in out.splitlines()[3:] if line.strip()}
    for name in cls.params_type.names():
        info = cls.params_type.info(name)
        assert name in rows, name
        assert info["allowed"] in rows[name] and (info["unit"] or "-") in rows[name]


def test_help_says_what_the_tool_does_and_the_choices_with_their_defaults(capsys):
    """Found 2026-12-25: `caterjax --help` opened with "the only place that sets global
    JAX configuration" (a developer's note), --preset said "(default: its first)"
    without naming any, and --dt gave no default."""
    with pytest.raises(SystemExit) as stop:
        main(["--help"])
    assert stop.value.code == 0
    top = " ".join(capsys.readouterr().out.split())
    assert "caterjax: simulate a caterpillar-inspired SMA soft robot" in top
    assert "global JAX configuration" not in top
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert (
        "paper (instant activation), prototype (thermal activation); default: paper" in text
    )
    assert "(default: crawl 0.001, lift 0.005, planar 0.0005" in text
    # each command's --help says what it does (found 2026-12-25: only the top one did)
    for command, said in (("compare", "compare two recipes' models on the same data"),
                          ("simulate", "simulate one model run")):  # fmt: skip
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert said in " ".join(capsys.readouterr().out.split())
    # check-grad's --model and --activation were listed bare (until 2026-12-25)
    with pytest.raises(SystemExit):
        main(["check-grad", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "} the model whose parameters to check (default: all)" in text
    assert "--activation {all,instant,thermal} the activation to check" in text


def test_params_marks_what_a_model_never_uses(capsys):
    """The lift's G_M, G_A (a coil's stiffness: the lift's moment is M_max a_L) are
    marked [unused], not [thermal only] (until 2026-12-25: a thermal lift took them)."""
    assert main(["params", "lift"]) == 0
    lines = capsys.readouterr().out.splitlines()[3:]
    rows = {line.split()[0]: line for line in lines if line.strip()}
    assert rows["G_M"].endswith("[unused]") and rows["G_A"].endswith("[unused]")
    assert rows["R_s"].endswith("[thermal only]")


def test_a_parameter_of_another_model_says_whose_it_is(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["simulate", "lift", "--set", "k_E_hot=5", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "k_E_hot is a parameter of the crawl and planar models, not of lift" in err
    assert not out.exists()


def test_version_is_printed():
    proc = subprocess.run(
        [sys.executable, "-m", "caterjax.cli", "--version"], capture_output=True, text=True
    )
    assert proc.returncode == 0
    assert proc.stdout.strip() == f"caterjax {caterjax.__version__}"


@pytest.mark.parametrize(
    ("change", "notes"),
    [
        (["--activation", "thermal", "--set", "V=2"], ["the lift spring (L_) was heated"]),
        (["--set", "M_max=1.45"], []),
    ],
)
def test_a_lift_that_never_lifts_says_it_once(tmp_path, capsys, change, notes):
    """Found 2026-12-25: a lift that never lifted said so in its headline ("time to 90
    deg: never reached") and again as "note: 90 deg not reached (t_90 = inf)", before
    the note that says why (a spring at 2 V that never switched). Now the headline
    says it, with the peak angle, and a note only what it does not."""
    out = tmp_path / "lift"
    assert main(["simulate", "lift", *change, "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    summary = json.loads((out / "summary.json").read_text())
    peak = f"{np.degrees(summary['peak_angle']):.1f}"
    assert printed[0].endswith(f": time to 90 deg: never reached (peak angle {peak} deg)")
    said = [line[len("note: ") :] for line in printed if line.startswith("note: ")]
    assert len(said) == len(notes), said
    assert all(s.startswith(n) for s, n in zip(said, notes, strict=True)), said
    assert not any("not reached" in line for line in printed), printed
    assert summary["ok"] and summary["t_90"] is None and summary["notes"] == said


def test_simulate_notes_an_element_that_never_reached_its_transition(tmp_path, capsys):
    """Found 2026-12-25: the paper preset in thermal mode moved 1.7e-13 m in 6 s, its
    expander never warming past 23 degC of its 90 degC transition, and `simulate` said
    nothing (summary.json's notes empty)."""
    out = tmp_path / "crawl"
    assert main(["simulate", "crawl", "--activation", "thermal", "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    expected = (
        "note: an expander (E_) was heated but never reached its transition temperature"
        " E_T_tr (its largest activation 0.000)"
    )
    assert [line for line in printed if line.startswith("note: ")] == [
        next(line for line in printed if line.startswith(expected))
    ]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] and summary["notes"] == [printed[1][len("note: ") :]]
    # a spring that switches is not noted
    lift = ["simulate", "lift", "--preset", "prototype", "--out", str(tmp_path / "lift")]
    assert main(lift) == 0
    assert "note:" not in capsys.readouterr().out
