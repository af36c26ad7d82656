"""Programme files, the planar command line (--programme, --plot, --animate), and the
planar model in sweep specs and fit recipes."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
import short_phases

from caterjax import load_recipe, load_spec
from caterjax.cli.main import main
from caterjax.errors import InputError
from caterjax.io.programme import load_programme
from caterjax.models.phase_notes import SHORT_PHASE_WIDTHS
from caterjax.models.planar import (
    PlanarModel,
    PlanarParams,
    Programme,
    phase,
    roll_programme,
)
from caterjax.models.planar.outputs import MAX_SPANS

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "programmes" / "crawl_lift_roll.toml"

GOOD = """
n_segments = 2
[[block]]
repeat = 2
  [[block.phase]]
  duration = 1.0
  magnets = [2]
  expanders = [1]
"""

TWO_BLOCKS_TAIL = """
[[block]]
  [[block.phase]]
  duration = 0.5
  [[block.phase]]
  duration = 0.25
  lifts = [1]
"""


def test_shipped_programme_is_the_roll_programme():
    prog = load_programme(SHIPPED)
    ref = roll_programme(2)
    for a, b in zip(prog.phases, ref.phases, strict=True):
        assert (a.duration, a.magnets, a.expanders, a.contractors, a.lifts) == (
            b.duration, b.magnets, b.expanders, b.contractors, b.lifts,
        )  # fmt: skip
    assert prog.duration == 14.0 and prog.n_phases == 6 and len(prog.sequence) == 14


def test_minimal_programme(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(GOOD)
    prog = load_programme(path)
    assert prog.sequence == (0, 0) and prog.phases[0].name == "block 1 1"
    assert prog.phases[0].lifts == (0,) and not prog.periodic


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("n_segments = 1\n[[block]]\n[[block.phase]]\nduration = 1.0",
         "n_segments = 1 is not allowed"),
        # until 2026-12-25 the model refused one above 1000, without the file's name
        ("n_segments = 1001\n[[block]]\n[[block.phase]]\nduration = 1.0",
         "n_segments = 1001 is not allowed: an integer from 2 to 1000"),
        (GOOD.replace("magnets = [2]", "magnets = [3]"),
         "phase 1 (block 1): magnets = [3] is not allowed: a list of distinct segment"),
        # a name used twice names the phase that has it first (it did not)
        (GOOD + TWO_BLOCKS_TAIL.replace("0.25", '0.25\nname = "block 1 1"'),
         "phase 3 (block 2): name = 'block 1 1' is used twice (phase 1 (block 1) has it"
         " too); allowed: unique names"),
        # a 0-based index, a segment's number for a link: how they count is said
        (GOOD.replace("magnets = [2]", "magnets = [0, 1]"),
         "phase 1 (block 1): magnets = [0, 1] is not allowed: a list of distinct segment"
         " numbers 1..2 (segments counted from 1 at the front)"),
        (GOOD.replace("= 2\n[[", "= 3\n[[").replace("expanders", "lifts = [3]\n#"),
         "phase 1 (block 1): lifts = [3] is not allowed: a list of distinct link numbers"
         " 1..2 (link l joins segments l and l+1)"),
        (GOOD.replace("expanders = [1]", "expanders = [1, 1]"),
         "phase 1 (block 1): expanders = [1, 1] repeats a value"),
        (GOOD.replace("duration = 1.0", "duration = -1.0"),
         "phase 1 (block 1): duration = -1.0 is not allowed: it must be > 0"),
        # the value as written (it said "duration = 0.0")
        (GOOD.replace("duration = 1.0", "duration = 0"),
         "phase 1 (block 1): duration = 0 is not allowed: it must be > 0 s"),
        (GOOD.replace("duration = 1.0", 'duration = "1"'),
         "phase 1 (block 1): duration = '1' is not allowed: it must be a number"),
        (GOOD.replace("repeat = 2", "repeat = 0"),
         "block 1: repeat = 0 is not allowed: an integer >= 1"),
        # until 2026-12-24 every played phase was built (and traced) one by one:
        # repeat = 100000 ran out of memory (23 GB) after 4 minutes, 1e12 sooner
        (GOOD.replace("repeat = 2", "repeat = 1000000000000"),
         "block 1: repeat = 1000000000000 is not allowed: the programme would play"
         " 1,000,000,000,000 phases; allowed: at most 2,000 played phases in all"),
        (GOOD.replace("repeat = 2", "repeat = 1999") + TWO_BLOCKS_TAIL,
         "block 2: repeat = 1 is not allowed: the programme would play 2,001 phases"),
        (GOOD.replace("magnets = [2]", "magnet = [2]"),
         "unknown field 'phase 1 (block 1): magnet' (did you mean 'magnets'?)"),
        (GOOD.replace("[[block.phase]]", "[[block.phases]]"),
         "unknown field 'block 1: phases'"),
        ("n_segments = 2\nblock = []", "give at least one [[block]]"),
        # until 2026-12-25 "n_segments = None is not allowed" (Python's word), and a
        # missing block or phase table "missing field 'block'", saying not what to give
        ("[[block]]\n[[block.phase]]\nduration = 1.0",
         "missing field 'n_segments': it is required, an integer >= 2"),
        ('n_segments = 2\ntitle = "x"',
         "missing field 'block': give at least one [[block]] of phases"),
        ('n_segments = 2\n[[block]]\nname = "a"',
         "missing field 'block 1: phase': give at least one [[block.phase]]"),
        # an empty name was taken: the legend, summary.json and notes named phase ''
        (GOOD.replace("duration = 1.0", 'duration = 1.0\nname = ""'),
         "phase 1 (block 1): name = '' is not allowed: a non-empty text"),
        (GOOD.replace("repeat = 2", 'repeat = 2\nname = " "'),
         "block 1: name = ' ' is not allowed: a non-empty text"),
        ("n_segments = 2\n[[block]", "is not valid TOML"),
    ],
)  # fmt: skip
def test_bad_programme_is_one_line_exit_2_nothing_written(tmp_path, capsys, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", "planar", "--programme", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and expected in err and str(path) in err, err
    assert not out.exists()


TWO_BLOCKS = GOOD + TWO_BLOCKS_TAIL


def test_errors_count_phases_from_1_across_blocks_as_phase_k_does(tmp_path):
    """The second block's second phase is the file's phase 3 (its duration the
    parameter phase_3): errors name it so, not block[1].phase[1] (0-based, until
    2026-12-24); a Programme's own errors count its phases from 1 too."""
    path = tmp_path / "p.toml"
    path.write_text(TWO_BLOCKS)
    prog = load_programme(path)
    assert prog.n_phases == 3 and prog.phases[2].lifts == (1,)
    path.write_text(TWO_BLOCKS.replace("duration = 0.25", "duration = 0.0"))
    with pytest.raises(InputError) as err:
        load_programme(path)
    assert str(err.value) == (
        f"programme {path}: phase 3 (block 2): duration = 0.0 is not allowed: it must be"
        " > 0 s"
    )
    path.write_text(TWO_BLOCKS.replace("repeat = 2", "repeat = 2\nrepeats = 1"))
    with pytest.raises(InputError, match=r"unknown field 'block 1: repeats'"):
        load_programme(path)
    bad = dataclasses.replace(prog.phases[2], duration=-1.0)
    with pytest.raises(InputError) as err:
        Programme((*prog.phases[:2], bad), prog.sequence)
    assert str(err.value) == (
        "programme phase 3 ('block 2 2'): duration = -1.0 s is not allowed: it must be > 0"
    )
    with pytest.raises(InputError, match=r"^programme phase 2 \('x'\) is for 3 segments"):
        Programme((prog.phases[0], phase("x", 1.0, 3)), (0, 1))


def test_a_phase_shorter_than_the_smoothing_allows_is_noted(tmp_path):
    """A phase of d < 2 ln 19 w = 5.9 w (0.118 s at w = 20 ms) is smeared: what it alone
    switches peaks at tanh(d / 4w) < 90 % of full. Each such phase played before t_end
    gets a note naming it counted from 1 (as phase_k), its duration and w; phase_k,
    t_phase and w all count; no note is an error."""
    path = tmp_path / "p.toml"
    path.write_text(short_phases.PROGRAMME)
    model = PlanarModel(programme=load_programme(path))
    p = PlanarParams()
    assert math.isclose(SHORT_PHASE_WIDTHS, 2 * math.log(19), rel_tol=1e-15)
    notes = model.run_notes(p, 0.05)  # phase 3 starts at 0.53 s: not played
    assert notes == [
        "phase 1 ('flick') lasts 0.03 s, less than 5.9 w = 0.118 s (w = 0.02 s, the"
        " width of the smoothed signals): what it alone switches on or off reaches 36 %"
        " of full at most; lengthen it (phase_k, t_phase) or give a smaller w"
    ]
    # to its end, 0.56 s (past it, the programme's end is noted too)
    starts = [note[: note.index(" lasts")] for note in model.run_notes(p, 0.56)]
    assert starts == ["phase 1 ('flick')", "phase 3 ('late')"]
    edge = SHORT_PHASE_WIDTHS * 0.02  # s: the threshold at the default w
    assert model.run_notes(p.replace(phase_1=edge * (1 + 1e-9)), 0.05) == []
    assert len(model.run_notes(p.replace(phase_1=edge * (1 - 1e-9)), 0.05)) == 1
    assert model.run_notes(p.replace(t_phase=4.0), 1.0) == []  # 0.12 s each
    assert model.run_notes(p.replace(w=0.005), 0.56) == []
    assert (
        "phase 2 ('block 1 2') lasts 0.1 s"
        in model.run_notes(p.replace(phase_2=0.1), 1.0)[1]
    )
    assert PlanarModel().run_notes(p, 6.0) == []  # the wave gait: 1 s phases


def test_a_short_phase_past_the_twelfth_is_not_pointed_to_phase_k():
    """Phase 13 has no phase_k parameter: its note said 'lengthen it (phase_k,
    t_phase)' as the first twelve's do (until 2026-12-25)."""
    table = [phase(f"p{k + 1}", 0.2, 2, magnets=[1 + k % 2]) for k in range(14)]
    table[12] = phase("p13", 0.03, 2)
    model = PlanarModel(programme=Programme.from_blocks([(table, 1)]))
    notes = model.run_notes(PlanarParams(), 2.6)  # phase 13 from 2.4 to 2.43 s
    assert len(notes) == 1 and notes[0].startswith("phase 13 ('p13') lasts 0.03 s")
    assert notes[0].endswith(
        "lengthen it (its duration in the programme, or t_phase: no phase_13) or give a"
        " smaller w"
    )


def test_the_notes_of_many_designs_are_those_of_each(tmp_path):
    """PlanarModel.batch_notes (one computation over the designs' arrays, for sweeps
    and predict's draws) notes a phase for exactly the designs whose run_notes note
    it: the duration t_phase x phase_k against 5.9 w, and whether the phase starts
    before t_end (phase 3 after 0.03 + 0.5 s at t_phase 1), with the numbers as ranges
    over them; and the programme's end for the designs whose programme ends before
    t_end (0.56 s at t_phase 1)."""
    path = tmp_path / "p.toml"
    path.write_text(short_phases.PROGRAMME)
    model = PlanarModel(programme=load_programme(path))
    rng = np.random.default_rng(1)
    n = 400
    p = PlanarParams().replace(
        phase_1=rng.uniform(0.02, 0.3, n),
        t_phase=rng.uniform(0.5, 2.0, n),
        w=rng.uniform(0.01, 0.03, n),
    )
    notes = model.batch_notes(p, 0.6)

    def what(note):  # the phase a note names, or the programme's end
        return note.partition(" lasts")[0].partition(" at ")[0]

    assert [what(note) for note, _ in notes] == [
        "phase 1 ('flick')",
        "phase 3 ('late')",
        "the programme ends",
    ]
    for i in range(n):
        one = PlanarParams().replace(
            phase_1=float(p.phase_1[i]), t_phase=float(p.t_phase[i]), w=float(p.w[i])
        )
        single = [what(note) for note in model.run_notes(one, 0.6)]
        assert single == [what(note) for note, m in notes if m[i]]
    assert 0 < notes[1][1].sum() < notes[0][1].sum() < n
    assert 0 < notes[2][1].sum() < n
    assert " to " in notes[0][0].partition(" lasts ")[2].partition(" s,")[0]


def test_simulate_prints_and_lists_the_notes(tmp_path, capsys):
    path = tmp_path / "p.toml"
    path.write_text(short_phases.PROGRAMME)
    out = tmp_path / "run"
    args = ["simulate", "planar", "--programme", str(path), "--t-end", "0.05"]
    assert main([*args, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] and len(summary["notes"]) == 1
    assert summary["notes"][0].startswith("phase 1 ('flick') lasts 0.03 s")
    printed = capsys.readouterr().out.splitlines()
    assert printed[1] == f"note: {summary['notes'][0]}"


def test_a_run_past_the_programmes_end_is_noted(tmp_path, capsys):
    """Found 2026-12-25: a programme played once that ends before --t-end got no note,
    though the rest of the run has every magnet and heater off. simulate now prints
    one and lists it in summary.json's notes; none when t_end is the programme's
    length (the default) or the programme is periodic (it repeats)."""
    path = tmp_path / "p.toml"
    path.write_text(GOOD.replace("duration = 1.0", "duration = 0.15"))  # 0.3 s in all
    out = tmp_path / "run"
    args = ["simulate", "planar", "--programme", str(path), "--out", str(out)]
    assert main([*args, "--t-end", "0.5"]) == 0
    note = (
        "the programme ends at 0.3 s, before t_end = 0.5 s: it is played once (periodic"
        " = false), so from then on every magnet and heater is off (no segment anchored,"
        " the SMA springs cold); periodic = true repeats it instead"
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["notes"] == [note]
    assert capsys.readouterr().out.splitlines()[1] == f"note: {note}"
    assert main(args) == 0  # t_end: the programme's 0.3 s
    assert json.loads((out / "summary.json").read_text())["notes"] == []
    model = PlanarModel(programme=load_programme(path))
    assert model.run_notes(PlanarParams(t_phase=2.0), 0.5) == []  # ends at 0.6 s
    thermal = PlanarModel(activation="thermal", programme=model.programme)
    (said,) = thermal.run_notes(PlanarParams(), 0.5)
    assert said.endswith("(no segment anchored, the SMA springs cooling); periodic ="
                         " true repeats it instead")  # fmt: skip
    periodic = dataclasses.replace(model.programme, periodic=True)
    assert PlanarModel(programme=periodic).run_notes(PlanarParams(), 0.5) == []


def test_missing_programme_and_programme_for_crawl(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["simulate", "planar", "--programme", str(tmp_path / "no.toml")]
    assert main([*args, "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
    args = ["simulate", "crawl", "--programme", str(SHIPPED), "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--programme is not allowed for crawl" in err
    args = ["simulate", "crawl", "--animate", "--t-end", "1", "--out", str(out)]
    assert main(args) == 2
    # until 2026-12-25 without what is allowed
    err = capsys.readouterr().err
    assert "--animate is not allowed for crawl" in err
    assert "allowed: a model that draws one (planar)" in err
    assert not out.exists()
    # a folder or '' was "cannot be read: [Errno 21] Is a directory: '.'" (2026-12-25)
    for given, expected in [
        (str(tmp_path), f"programme {tmp_path} is a folder; allowed: a TOML file"),
        ("", "programme '' is not allowed: give a TOML file's path"),
    ]:
        args = ["simulate", "planar", "--programme", given, "--out", str(out)]
        assert main(args) == 2
        assert capsys.readouterr().err.strip() == f"caterjax: error: {expected}"
        assert not out.exists()


def test_simulate_programme_plot_animate(tmp_path, capsys):
    out = tmp_path / "roll"
    args = ["simulate", "planar", "--programme", str(SHIPPED), "--plot", "--animate"]
    assert main([*args, "--t-end", "7.5", "--dt", "1e-3", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["model"] == "planar" and summary["t_end"] == 7.5
    assert summary["t_90_per_segment"][0] is None
    assert 6.0 < summary["t_90_per_segment"][1] < 7.0
    assert summary["flags"]["ok"] and summary["flags"]["reached"]
    assert summary["programme"]["phases"][6]["name"] == "lift and roll the rear segment"
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    header = [cell.split(" [")[0] for cell in header]
    assert header == ["t", "x1", "x2", "z1", "z2", "theta1", "theta2", "vx1", "vx2",
                      "vz1", "vz2", "omega1", "omega2"]  # fmt: skip
    assert (out / "planar.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "animation.gif").read_bytes()[:6] == b"GIF89a"
    assert "segment 2 passed 90°" in capsys.readouterr().out


def test_the_animation_of_a_run_that_is_not_ok_says_so(tmp_path, monkeypatch):
    # thermal at 1e-2 s diverges within 0.5 s (summary.json: ok false); until
    # 2026-12-24 its GIF showed the body flying off with no word of it
    import caterjax.report.animation as animation

    drawn = []

    class Recorded(animation._Drawing):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            drawn.append(self)

    monkeypatch.setattr(animation, "_Drawing", Recorded)
    args = ["simulate", "planar", "--activation", "thermal", "--animate"]
    out = tmp_path / "bad"
    assert main([*args, "--t-end", "0.5", "--dt", "1e-2", "--out", str(out)]) == 0
    assert not json.loads((out / "summary.json").read_text())["ok"]
    assert "run not ok" in drawn[0].ax.get_title()
    out = tmp_path / "fine"
    assert main([*args, "--t-end", "0.2", "--out", str(out)]) == 0
    assert "not ok" not in drawn[1].ax.get_title()


def test_a_rolled_segments_number_is_upright_and_above_its_springs():
    """Found 2026-12-25 (frames of programmes/crawl_lift_roll.toml opened): a segment
    that has rolled over has its link's springs drawn across its face, and they hid
    its number (text zorder 4, springs 5). Numbers are now drawn above the springs, and
    upright (never rotated with the body: the earlier note of an upside-down number
    was not so)."""
    from caterjax.models.protocol import Scene, Spring
    from caterjax.report.animation import _Drawing

    box = np.array([[-0.075, -0.01], [0.075, -0.01], [0.075, 0.01], [-0.075, 0.01]])
    rolled = box[::-1] * [1, -1] + [0.1, 0.01]  # upside down, theta = -pi
    bodies = np.stack([box + [0.3, 0.01], rolled])[None]  # (1 frame, 2 bodies, 4, 2)
    across = np.array([[[0.225, 0.0], [0.03, 0.015]]])  # over body 2's centre
    scene = Scene(
        np.zeros(1), bodies, np.ones((1, 2)), (Spring("E1", across, np.zeros(1)),)
    )
    drawing = _Drawing(scene)
    drawn = drawing.draw(0)
    springs = [a for a in drawn if a in drawing.lines]
    for label in drawing.labels:
        assert label.get_rotation() == 0.0
        assert all(label.get_zorder() > line.get_zorder() for line in springs)
    assert drawing.labels[1].get_position() == pytest.approx((0.1, 0.01))
    import matplotlib.pyplot as plt

    plt.close(drawing.fig)


def test_a_tiny_phase_unit_lists_its_first_max_spans_phases(tmp_path):
    """t_phase = 1e-300 s is allowed: the run plays about 2.5e298 phases within t_end,
    and summary.json lists the first MAX_SPANS of them and says so (listing every one
    ran out of memory); a run that plays few lists them all."""
    out = tmp_path / "tiny"
    args = ["simulate", "planar", "--t-end", "0.05", "--out", str(out)]
    assert main([*args, "--set", "t_phase=1e-300"]) == 0
    listed = json.loads((out / "summary.json").read_text())["programme"]
    assert len(listed["phases"]) == MAX_SPANS and not listed["all_phases_listed"]
    third = listed["phases"][2]  # the second period's first phase
    assert third["name"] == "wave 1"
    assert (third["start"], third["end"]) == pytest.approx((2e-300, 3e-300), rel=1e-12)
    out = tmp_path / "few"
    args = ["simulate", "planar", "--t-end", "2.5", "--out", str(out)]
    assert main(args) == 0
    listed = json.loads((out / "summary.json").read_text())["programme"]
    starts = [p["start"] for p in listed["phases"]]
    assert listed["all_phases_listed"] and starts == [0.0, 1.0, 2.0]  # 1 s phases


def test_simulate_planar_default_thermal(tmp_path):
    out = tmp_path / "wave"
    args = ["simulate", "planar", "--preset", "prototype", "--t-end", "0.5"]
    assert main([*args, "--set", "phase_1=1.5", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["activation"] == "thermal" and summary["programme"]["periodic"]
    assert summary["energy"] > 0
    assert set(summary["energy_per_heater"]) == {"E1", "C1", "L1"}
    assert summary["energy_per_heater"]["L1"] == 0.0  # never heated
    assert summary["params"]["phase_1"] == 1.5


# a recipe fitting one parameter to x2 at 6.5 s of a run of a programme, to 7 s: an
# event (with its level) or a point (with its time) to add
ROLL_RECIPE = """[free.{free}]
init = 1.5
lower = 0.5
upper = 3.0
[[experiment]]
name = "roll"
model = "planar"
programme = "{programme}"
t_end = 7.0
[[measurement]]
type = "{kind}"
column = "x2"
value = 6.5
sigma = 0.01
"""


def test_sweep_spec_and_recipe_with_a_programme(tmp_path):
    spec = load_spec(ROOT / "sweeps" / "planar_roll_time.toml")
    assert spec.setup.options["programme"] == load_programme(SHIPPED)
    assert spec.n_points == 6 and spec.metric == "t_roll"
    recipe = tmp_path / "r.toml"
    recipe.write_text(
        ROLL_RECIPE.format(free="phase_3", programme=SHIPPED, kind="event")
        + "level = 0.1\n"
    )
    problem, _, _ = load_recipe(recipe)
    assert problem.experiments[0].model.programme == load_programme(SHIPPED)
    assert [(f.name, f.init) for f in problem.free] == [("phase_3", 1.5)]  # seconds
    bad = tmp_path / "bad.toml"
    bad.write_text(
        spec.source
        and (ROOT / "sweeps" / "lift_power.toml")
        .read_text()
        .replace('model = "lift"', 'model = "lift"\nprogramme = "x.toml"')
    )
    with pytest.raises(Exception, match="sweep.programme is not allowed for lift"):
        load_spec(bad)


@pytest.mark.parametrize(
    ("field", "indices", "expected"),
    [
        ("magnets", [0], "magnets = [0] is not allowed: a list of segment numbers 1..2"),
        ("lifts", [2], "lifts = [2] is not allowed: a list of link numbers 1..1"),
        ("expanders", [1.0], "expanders = [1.0] is not allowed"),
    ],
)
def test_phase_refuses_an_index_outside_its_segments_or_links(field, indices, expected):
    """phase() takes 1-based lists; until 2026-12-24 0 switched the last segment (or
    link) without a word and n + 1 raised an IndexError."""
    with pytest.raises(InputError, match=re.escape(expected)):
        phase("p", 1.0, 2, **{field: indices})
    assert phase("p", 1.0, 2, magnets=[1, 2], lifts=[1]).magnets == (1, 1)


def test_a_programme_that_is_no_programme_is_refused_by_the_model():
    """Found 2026-12-24 (an API pass): PlanarModel(programme="file.toml") failed with
    AttributeError ('str' object has no attribute 'n_segments'); the message for one
    with n_segments given said 'a Programme or file', but a file's name is no
    programme in Python."""
    for options in ({}, {"n_segments": 2}):
        with pytest.raises(
            InputError,
            match=r"^programme = 'programmes/x.toml' is not allowed: a Programme \(from a"
            r" file: caterjax.io.programme.load_programme\(path\)\) or a crawl Gait",
        ):
            PlanarModel(programme="programmes/x.toml", **options)


def test_a_programme_built_of_lists_runs_and_a_bad_one_is_refused():
    """Found 2026-12-25 (an API pass): Programme([a, b], [0, 1]) or a Phase of lists
    failed deep in simulate ("Non-hashable static arguments are not supported"), a
    played index 5 of 2 phases was an IndexError inside the run and -1 played the
    last phase, and a Phase magnet entry 2 was taken."""
    import caterjax as cj
    from caterjax.models.planar.programme import Phase

    a = phase("a", 1.0, 2, magnets=[2], expanders=[1])
    b = phase("b", 1.0, 2, magnets=[1], contractors=[1])
    tuples = Programme((a, b), (0, 1), True)
    lists = Programme([a, b], [0, 1], True)
    plain = Phase("c", 1.0, [0, 1], np.array([1]), [0], [0])
    assert lists == tuples and plain == Phase("c", 1.0, (0, 1), (1,), (0,), (0,))
    run = cj.simulate(PlanarModel(programme=lists), PlanarParams(), 0.1)
    assert bool(run.ok)
    for sequence in ((0, 5), (0, -1), (0, 1.0)):
        with pytest.raises(InputError, match=r"^programme sequence = .* 0-based indices"):
            Programme((a, b), sequence)
    with pytest.raises(InputError, match=r"^programme phases holds a dict; allowed"):
        Programme(({},), (0,))
    with pytest.raises(
        InputError, match=r"^phase 'c': magnets = \(0, 2\) is not allowed: one 0 or 1"
    ):
        Phase("c", 1.0, (0, 2), (1,), (0,), (0,))
    with pytest.raises(InputError, match=r"^phase 'c': lifts = \(\) is not allowed"):
        Phase("c", 1.0, (0, 1), (1,), (0,), ())


def test_the_durations_program_does_not_grow_with_the_phases_played():
    """The played phases' durations are indexed from the table's, so the traced
    program has as many operations for 2 played phases as for 400 (it had one per
    played phase: a 1,982-phase programme took 32.8 s and 1.0 GB for a 1 s run of
    `caterjax simulate planar`, against 12.5 s and 745 MB; docs in programme.py)."""
    import jax

    table = [phase("push", 1.0, 2, magnets=[2], expanders=[1]), phase("pull", 0.5, 2)]

    def count(repeat):
        prog = Programme.from_blocks([(table, repeat)])
        jaxpr = jax.make_jaxpr(lambda d: prog.played_durations(1.0, (d, 0.0)))(0.7)
        return len(jaxpr.eqns), prog.played_durations(1.0, (0.7, 0.0))

    (few, short), (many, long) = count(1), count(200)
    assert few == many
    np.testing.assert_allclose(np.asarray(long), np.tile([0.7, 0.5], 200))
    np.testing.assert_allclose(np.asarray(short), [0.7, 0.5])


def test_t_phase_is_a_factor_and_phase_k_a_duration_in_s():
    """Found 2026-12-25: `caterjax params planar` gave t_phase the unit s, as it gave
    phase_k, but phase k lasts t_phase * phase_k: with t_phase = 2 and phase_3 = 4.5 s
    the third phase of crawl_lift_roll.toml lasts 9 s, so t_phase is a factor."""
    assert PlanarParams.info("t_phase")["unit"] == "-"
    assert PlanarParams.info("phase_3")["unit"] == "s"
    path = Path(__file__).resolve().parents[1] / "programmes" / "crawl_lift_roll.toml"
    durations = [0.0, 0.0, 4.5] + [0.0] * 9
    played = load_programme(path).played_durations(2.0, durations)
    assert float(played[6]) == pytest.approx(9.0)  # the lift: block 1 plays phases 1-2 x3


def test_a_phase_k_beyond_the_parameters_names_the_series(tmp_path, capsys):
    """A 14-phase programme's phase 13 has no parameter: --set phase_13 said 'did you
    mean 'phase_3'?' (until 2026-12-25), in a recipe's [free] and a spec's [vary] too;
    each now says that phase_1 .. phase_12 are the parameters."""
    expected = "(only phase_1 .. phase_12 are parameters)"
    out = tmp_path / "out"
    args = ["simulate", "planar", "--programme", str(SHIPPED), "--out", str(out)]
    for name in ("phase_13", "phase_0"):
        assert main([*args, "--set", f"{name}=2"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.endswith(f"unknown parameter {name!r} in --set {expected}"), err
        assert not out.exists()
    with pytest.raises(
        InputError, match=re.escape(f"'phase_13' for PlanarParams {expected}")
    ):
        PlanarParams().replace(phase_13=2.0)
    spec = (ROOT / "sweeps" / "planar_roll_time.toml").read_text()
    spec = spec.replace("../programmes/crawl_lift_roll.toml", str(SHIPPED))
    (tmp_path / "s.toml").write_text(spec.replace("vary.phase_3", "vary.phase_13"))
    with pytest.raises(
        InputError, match=re.escape(f"unknown parameter 'phase_13' {expected}")
    ):
        load_spec(tmp_path / "s.toml")
    recipe = tmp_path / "r.toml"
    recipe.write_text(
        ROLL_RECIPE.format(free="phase_13", programme=SHIPPED, kind="point")
        + "time = 6.5\n"
    )
    with pytest.raises(InputError, match=re.escape(f"model {expected}")):
        load_recipe(recipe)
    # a misspelt name still gets its closest
    assert main([*args, "--set", "phase3=2"]) == 2
    assert "did you mean 'phase_3'" in capsys.readouterr().err


def test_a_phase_k_without_a_programme_says_the_wave_gait_plays(tmp_path, capsys):
    """Found 2026-12-25: `simulate planar --set phase_7=2` without --programme said
    "the programme has 2 phase(s): phase_1 .. phase_2" of a programme the user never
    gave. It now says that the default plays, the wave gait (one phase per segment,
    repeated forever), names its phases, and how to give more; the same in a recipe's
    set. A programme file's message is unchanged."""
    out = tmp_path / "out"
    assert main(["simulate", "planar", "--set", "phase_7=2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "caterjax: error: --set phase_7 is not allowed: it has no effect on this run (no"
        " programme is given, so the run plays the default, the crawl's wave gait"
        " repeated forever: 2 phases, phase_1 'wave 1' 1 s, phase_2 'wave 2' 1 s; more"
        " phases need a programme file: --programme FILE.toml, or programme ="
        ' "FILE.toml" in a recipe\'s experiment or a sweep spec, as programmes/README.md'
        " describes); allowed: a parameter the model uses (`caterjax params planar`"
        " marks the ones an activation ignores)"
    )
    assert not out.exists()
    recipe = tmp_path / "r.toml"
    text = ROLL_RECIPE.format(free="phase_1", programme="", kind="point")
    text = text.replace('programme = ""\n', "").replace(
        "t_end = 7.0\n", "t_end = 7.0\n[experiment.set]\nphase_7 = 2.0\n"
    )
    recipe.write_text(text)
    with pytest.raises(InputError, match=r"set\.phase_7 is not allowed: .* \(no progr"):
        load_recipe(recipe)
    three = PlanarModel(n_segments=3).unused_parameters()
    assert "phase_3" not in three and "3 phases, phase_1 'wave 1'" in three["phase_4"]
    shipped = PlanarModel(programme=load_programme(SHIPPED)).unused_parameters()
    assert shipped["phase_7"] == "the programme has 6 phase(s): phase_1 .. phase_6"


def test_a_factor_s_range_names_no_unit_dash(capsys, tmp_path):
    """t_phase's unit is '-' (a factor): its range read 'it must be > 0 (finite) in -'
    (until 2026-12-25)."""
    out = tmp_path / "out"
    assert main(["simulate", "planar", "--set", "t_phase=0", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("t_phase = 0.0 is not allowed: it must be > 0 (finite)"), err
    assert PlanarParams.allowed_text("phase_3") == ">= 0 (finite) in s"


def test_the_planar_err_est_unit_reads_m_or_rad():
    """The planar body's err_est is the largest over positions (m) and angles (rad):
    its unit read "m/rad" (metres per radian, as k_f's "N m/rad") in a fit's step
    error lines, result.json, sweep.json and a sweep's spot check (until 2026-12-25)."""
    from caterjax.design.columns import unit
    from caterjax.models import CrawlModel, LiftModel
    from caterjax.models.protocol import coordinate_unit

    assert coordinate_unit(PlanarModel()) == "m or rad"
    assert coordinate_unit(CrawlModel()) == "m" and coordinate_unit(LiftModel()) == "rad"
    spec = load_spec(ROOT / "sweeps" / "planar_roll_time.toml")
    assert unit(spec, "err_est") == "m or rad"


def test_a_periodic_programme_of_a_short_period_drives_an_always_on_lift_fully():
    """Found 2026-12-25: a periodic programme whose one phase heats the lift drove it at
    0.0375 for a 1 ms period (0.89 at 40 ms): the segment never lifted. Now 1."""
    lifting = phase("lift", 1.0, 2, magnets=[1], lifts=[1])
    for t_phase in (1e-3, 0.04):
        prog = Programme((lifting,), (0,), periodic=True)
        t = jnp.linspace(0.0, 5 * t_phase, 501)
        magnets, _, _, lifts = prog.channels(t, t_phase, 0.02)
        np.testing.assert_allclose(lifts[0], 1.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(magnets[0], 1.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(magnets[1], 0.0, rtol=0, atol=1e-12)
