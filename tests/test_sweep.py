"""Design sweeps: the table equals a loop of single simulations, sharding and resuming do
not change it, diverged designs are flagged, bad specs exit 2 with one line."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import short_phases

import caterjax as cj
from caterjax.cli.main import main
from caterjax.design import metrics as sweep_metrics
from caterjax.design import sweep as sweep_module
from caterjax.design.chunks import bytes_per_design, chunk_size
from caterjax.design.spec import load_spec, parse_spec
from caterjax.design.sweep import run_sweep
from caterjax.design.sweep_notes import design_notes
from caterjax.design.table import best_design, no_best_reason, read_table
from caterjax.errors import InputError
from caterjax.models import thermal
from caterjax.solvers import SCHEMES

ROOT = Path(__file__).resolve().parents[1]
G = 9.81

SMALL_CRAWL = """
[sweep]
model = "crawl"
t_end = 1.0
dt = 1e-2
n_segments = [2, 3]
memory_mb = 0.03
[vary.k_E_hot]
values = [5.0, 12.0, 30.0]
[vary.delta_E]
lower = 0.05
upper = 0.15
num = 2
"""


def _write(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _trapezoid(y, t):
    return np.sum((y[1:] + y[:-1]) / 2 * np.diff(t)[:, None], axis=0)


def _reference_row(spec, row: dict) -> dict:
    """Metrics of one design from one plain simulate call, computed here in numpy."""
    setup = spec.setup
    model = setup.model(int(row["n_segments"]))
    params = setup.with_values(setup.base_params(), {n: row[n] for n in spec.names})
    every = max(1, int(setup.metric_dt / setup.dt * (1 + 1e-9)))
    traj = cj.simulate(model, params, setup.t_end, setup.dt, save_every=every)
    t = np.asarray(traj.t)
    sig = {k: np.asarray(v) for k, v in traj.signals.items()}
    if model.name == "lift":
        t90, _ = cj.time_to_angle(traj)
        out = {"t_90": float(t90), "peak_angle": float(np.max(np.asarray(traj.q)[:, 0]))}
        if model.activation == "thermal":
            power = float(thermal.coil(params, "L_").P_el)
            out["heat_input"] = power * _trapezoid(sig["heater"], t)[0]
        return out
    q, v, n = np.asarray(traj.q), np.asarray(traj.v), model.n_segments
    disp = q[-1] - q[0]
    slip = _trapezoid(sig["magnets"] * np.abs(v), t)
    out = {}
    for i in range(n):
        out[f"displacement_{i + 1}"] = disp[i]
        out[f"mean_speed_{i + 1}"] = disp[i] / setup.t_end
        out[f"slip_{i + 1}"] = slip[i]
    out["mean_speed"] = np.mean(disp) / setup.t_end  # equal masses
    if model.activation == "thermal":
        heat = float(thermal.coil(params, "E_").P_el) * _trapezoid(sig["heat_E"], t).sum()
        heat += float(thermal.coil(params, "C_").P_el) * _trapezoid(sig["heat_C"], t).sum()
        out["heat_input"] = heat
        travel = np.mean(disp)
        out["cost_of_transport"] = (
            heat / (n * params.m * G * travel) if travel > 0 else math.nan
        )
    return out


@pytest.mark.parametrize(
    "text",
    [
        SMALL_CRAWL,
        """
        [sweep]
        model = "crawl"
        preset = "prototype"
        t_end = 0.5
        [vary.V]
        values = [6.0, 12.0]
        """,
        """
        [sweep]
        model = "lift"
        preset = "prototype"
        t_end = 6.0
        [vary.V]
        values = [4.0, 9.0, 12.0]
        """,
    ],
    ids=["crawl-instant", "crawl-thermal", "lift-thermal"],
)
def test_sweep_equals_a_loop_of_single_simulations(text):
    spec = parse_spec(tomllib.loads(text))
    table = run_sweep(spec, progress=False).table
    n_rows = spec.n_points * len(spec.setup.n_segments)
    assert list(table["design"]) == list(range(n_rows))
    for r in range(n_rows):
        row = {k: v[r] for k, v in table.items()}
        expected = _reference_row(spec, row)
        for name, value in expected.items():
            np.testing.assert_allclose(
                row[name], value, rtol=1e-10, atol=1e-15, err_msg=name
            )
        assert row["ok"] == 1
    if spec.setup.model_name == "lift":  # 4 V never lifts within 6 s: +inf, noted, still ok
        assert table["t_90"][0] == math.inf and "not reached" in table["status"][0]
        assert table["status"][1:] == ["ok", "ok"]
    if spec.setup.model_name == "crawl" and max(spec.setup.n_segments) == 3:
        two = table["n_segments"] == 2  # no third segment: empty cells, read as NaN
        assert np.all(np.isnan(table["displacement_3"][two]))


def test_grid_random_and_lhs_designs_are_deterministic_and_in_range():
    def spec(method, **extra):
        vary = {
            "k_E_hot": {"lower": 2.0, "upper": 50.0, "log": True},
            "b": {"lower": 0.0, "upper": 0.01},
        }
        if method == "grid":
            vary["k_E_hot"]["num"], vary["b"]["num"] = 3, 2
        doc = {
            "sweep": {"model": "crawl", "t_end": 1.0, "method": method, **extra},
            "vary": vary,
        }
        return parse_spec(doc)

    grid = spec("grid").points()  # first axis slowest, log spacing on k_E_hot
    np.testing.assert_allclose(grid["k_E_hot"], [2, 2, 10, 10, 50, 50], rtol=1e-12)
    np.testing.assert_allclose(grid["b"], [0, 0.01] * 3, rtol=1e-12)
    for method in ("random", "lhs"):
        a, b = spec(method, n=50, seed=3).points(), spec(method, n=50, seed=3).points()
        np.testing.assert_array_equal(a["k_E_hot"], b["k_E_hot"])
        assert np.all((a["k_E_hot"] >= 2) & (a["k_E_hot"] < 50))
        assert not np.array_equal(a["b"], spec(method, n=50, seed=4).points()["b"])
    lhs = spec("lhs", n=50, seed=3).points()  # one point in each of the 50 strata
    assert sorted(np.floor(lhs["b"] / 0.01 * 50).astype(int)) == list(range(50))
    u = np.log(lhs["k_E_hot"] / 2) / np.log(25)
    assert sorted(np.floor(u * 50).astype(int)) == list(range(50))


def test_chunk_size_fits_the_memory_budget_and_the_device_count():
    spec = load_spec(ROOT / "sweeps" / "crawl_stroke_stiffness.toml")
    per = bytes_per_design(spec, spec.setup.model(2))
    for devices in (1, 3, 4):
        for memory_mb in (2, 5, 20):
            size = chunk_size(spec, devices, memory_mb=memory_mb)
            most = (memory_mb * 2**20 // per) // devices * devices  # the budget's
            count = math.ceil(225 / size)  # chunks of the 15 x 15 grid
            assert size % devices == 0 and size <= most
            assert count == math.ceil(225 / most)  # no more chunks than the budget needs
            assert count * size - 225 < count * devices  # padding: < devices per chunk
    # designs that fit in one chunk: one chunk of all 225 (padded to 228 when run on 4
    # devices; until 2026-12-25 the size was 228 and the summary said "chunks of 228")
    assert chunk_size(spec, 4, memory_mb=1e6) == 225


def test_metric_samples_every_5ms_integrate_slip_to_the_documented_accuracy():
    """sweep_metrics' doc: 5 ms samples change slip_i by < 1e-6 m against 1 ms samples."""
    model, params = cj.CrawlModel(), cj.CrawlParams()
    fine = cj.simulate(model, params, 6.0, 1e-3)
    values, _ = sweep_metrics.evaluate(model, params, 6.0, 1e-3, 5e-3)
    t, v = np.asarray(fine.t), np.abs(np.asarray(fine.v))
    slip = _trapezoid(np.asarray(fine.signals["magnets"]) * v, t)
    for i in range(2):
        assert abs(float(values[f"slip_{i + 1}"]) - slip[i]) < 1e-6
        assert slip[i] > 1e-3  # the anchored segments do creep, about 1.2 mm each


def test_a_diverged_design_is_flagged_and_the_sweep_goes_on(tmp_path, capsys):
    spec = _write(
        tmp_path,
        """
        [sweep]
        model = "crawl"
        t_end = 1.0
        dt = 1e-2
        [vary.k_E_hot]
        values = [10.0, 1e6]
        """,
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 0
    table = read_table(tmp_path / "out" / "results.csv")
    assert list(table["ok"]) == [1, 0]
    assert table["status"][0] == "ok" and table["status"][1].startswith("diverged")
    # its metrics are left empty (they were -6.3e266 m and the like), its estimate kept
    text = (tmp_path / "out" / "results.csv").read_text().splitlines()
    header, diverged = text[0].split(","), text[2].split(",")
    for name in ("displacement_1", "mean_speed", "slip_2"):
        assert diverged[header.index(name)] == "", name
        assert np.isnan(table[name][1]) and np.isfinite(table[name][0])
    assert table["err_est"][1] > 1e6
    # the summary counts the designs by the notes in their status, as their rows give
    summary = capsys.readouterr().out
    assert "1 ok, 1 not ok; 1 chunk of 2 designs" in summary
    reason = table["status"][1].split("; ")[0]
    assert f"\n  1 design (0 ok, 1 not ok): {reason}" in summary
    info = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert info["best"]["design"] == 0 and info["complete"]


def test_the_summary_of_a_one_design_lift_sweep_reads_right(tmp_path, capsys):
    """Found 2026-12-24: '1 grid designs', '1 random ok designs', and a lift's best
    line said 'n_segments = 1' (the lift has no such option)."""
    spec = _write(
        tmp_path,
        """
        [sweep]
        model = "lift"
        t_end = 1.5
        dt = 1e-2
        spot_check = 1
        [vary.M_max]
        values = [2.0]
        """,
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 0
    out, err = capsys.readouterr()
    assert ": 1 grid design over M_max (" in out
    # not "chunks of 2" on 2 devices, nor "1 designs in" (found 2026-12-25)
    assert "; 1 chunk of 1 design on " in out
    # nor "(n_segments 1)": the lift has no such option (found 2026-12-25)
    assert "sweep: chunk 1/1: 1 design in " in err
    assert json.loads((tmp_path / "out" / "sweep.json").read_text())["chunk_size"] == 1
    assert "spot check: 1 random ok design re-run" in out
    best = next(line for line in out.splitlines() if line.startswith("best ("))
    assert "design 0: M_max = 2: " in best and "n_segments" not in best


def _interrupt_at(monkeypatch, call: int):
    """Make the compiled chunk function raise KeyboardInterrupt on its `call`-th use."""
    real, calls = sweep_module._program, {"n": 0}

    def counting(*args):
        fn = real(*args)

        def wrapped(varied, coarse, substeps):
            calls["n"] += 1
            if calls["n"] == call:
                raise KeyboardInterrupt
            return fn(varied, coarse, substeps)

        return wrapped

    monkeypatch.setattr(sweep_module, "_program", counting)
    return calls


def test_resume_after_an_interruption_gives_the_same_table(tmp_path, monkeypatch, capsys):
    spec = _write(tmp_path, SMALL_CRAWL)
    whole, part = tmp_path / "whole", tmp_path / "part"
    assert main(["sweep", str(spec), "--out", str(whole)]) == 0
    info = json.loads((whole / "sweep.json").read_text())
    assert info["chunk_size"] == 2 and info["chunks"] == 6  # 6 designs per n_segments
    _interrupt_at(monkeypatch, 4)
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(part)]) == 130  # Ctrl-C: no traceback
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[-1] == "caterjax: interrupted; resume with --resume"
    assert not any("Traceback" in line for line in lines)
    assert len(list((part / "parts").glob("chunk_*.csv"))) == 3
    assert not (part / "results.csv").exists()
    calls = _interrupt_at(monkeypatch, 0)
    assert main(["sweep", str(spec), "--out", str(part), "--resume"]) == 0
    assert calls["n"] == 3  # only the three chunks not written before
    assert (part / "results.csv").read_bytes() == (whole / "results.csv").read_bytes()
    assert main(["sweep", str(spec), "--out", str(whole)]) == 0  # a rerun: same numbers
    assert (part / "results.csv").read_bytes() == (whole / "results.csv").read_bytes()
    assert (whole / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    spec.write_text(SMALL_CRAWL.replace("num = 2", "num = 3"))
    assert main(["sweep", str(spec), "--out", str(part), "--resume"]) == 2


def test_an_interrupted_sweep_records_what_it_did(tmp_path, monkeypatch, capsys):
    """Found 2026-12-25: after Ctrl-C sweep.json listed no run (`runs` = []), so DIR
    did not show what had been done; and a resume said which chunks it skipped only
    after computing the others. Now the interrupted run is recorded (`interrupted`),
    stderr says what is written, and a resume says what it skips before it starts."""
    spec = _write(tmp_path, SMALL_CRAWL)
    part = tmp_path / "part"
    _interrupt_at(monkeypatch, 4)
    assert main(["sweep", str(spec), "--out", str(part)]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-2] == (
        f"sweep: stopped with 3 of 6 chunks written (6 of 12 designs) in {part}/parts;"
        f" {part}/sweep.json records this run"
    )
    info = json.loads((part / "sweep.json").read_text())
    assert not info["complete"] and len(info["runs"]) == 1
    run = info["runs"][0]
    assert run["interrupted"] is True
    assert (run["chunks_computed"], run["chunks_skipped"], run["designs_computed"]) == (
        3,
        0,
        6,
    )
    _interrupt_at(monkeypatch, 0)
    assert main(["sweep", str(spec), "--out", str(part), "--resume"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "sweep: 3 chunk(s) already written, not recomputed"
    assert err[1].startswith("sweep: chunk 4/6 ")
    info = json.loads((part / "sweep.json").read_text())
    assert info["complete"] and [r.get("interrupted") for r in info["runs"]] == [
        True,
        None,
    ]
    assert (info["runs"][1]["chunks_computed"], info["runs"][1]["chunks_skipped"]) == (
        3,
        3,
    )


# a sweep of 4,000 crawl designs in small chunks: running long enough to be stopped
LONG_CRAWL = """
[sweep]
model = "crawl"
t_end = 2.0
dt = 1e-2
memory_mb = 0.03
spot_check = 0
[vary.k_E_hot]
lower = 5.0
upper = 30.0
num = 4000
"""


def test_sigterm_stops_a_sweep_as_ctrl_c_does(tmp_path):
    """Found 2026-12-25: SIGTERM (kill, a batch system's time limit) ended a sweep at
    once, silently, with no record of its run; now it stops as Ctrl-C does, with one
    line, status 143 (128 + 15), the run recorded, and --resume continues it."""
    spec = _write(tmp_path, LONG_CRAWL)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "caterjax.cli", "sweep", str(spec), "--out", str(out)]
    # (as a context manager: its stderr pipe is closed after, not left to gc, which
    # warned of an unclosed file)
    with subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    ) as proc:
        try:
            for line in proc.stderr:  # running: a chunk is written
                if line.startswith("sweep: chunk 2/"):
                    break
            proc.send_signal(signal.SIGTERM)
            rest = proc.stderr.read().strip().splitlines()
            assert proc.wait(timeout=60) == 143
        finally:
            proc.kill()
    assert rest[-1] == "caterjax: terminated (SIGTERM); resume with --resume"
    assert rest[-2].startswith("sweep: stopped with ")
    assert not any("Traceback" in line for line in rest)
    info = json.loads((out / "sweep.json").read_text())
    assert not info["complete"] and info["runs"][-1]["interrupted"] is True
    assert info["runs"][-1]["chunks_computed"] >= 2
    assert not list(out.glob("**/.*.tmp"))


def test_a_resume_may_change_what_changes_no_row(tmp_path, monkeypatch, capsys):
    """The title, the ranking metric and its sense, the spot check and the memory
    budget change no row of results.csv: a resume that changes them continues (found
    2026-12-24: it was refused as 'another spec') and ranks by the new metric; a
    changed step is still refused."""
    spec = _write(tmp_path, SMALL_CRAWL)
    whole, part = tmp_path / "whole", tmp_path / "part"
    assert main(["sweep", str(spec), "--out", str(whole)]) == 0
    _interrupt_at(monkeypatch, 4)
    assert main(["sweep", str(spec), "--out", str(part)]) == 130
    changed = SMALL_CRAWL.replace(
        "[sweep]\n",
        'title = "renamed"\n[sweep]\nmetric = "slip_1"\nmaximize = false\nspot_check = 1\n',
    ).replace("memory_mb = 0.03", "memory_mb = 0.05")
    spec.write_text(changed)
    calls = _interrupt_at(monkeypatch, 0)
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(part), "--resume"]) == 0
    assert calls["n"] == 3  # only the chunks not written before
    assert (part / "results.csv").read_bytes() == (whole / "results.csv").read_bytes()
    assert "best (min slip_1)" in capsys.readouterr().out
    info = json.loads((part / "sweep.json").read_text())
    assert info["spec"]["title"] == "renamed" and info["spot_check"] is not None
    spec.write_text(changed.replace("dt = 1e-2", "dt = 5e-3"))
    assert main(["sweep", str(spec), "--out", str(part), "--resume"]) == 2


def test_a_sharded_run_equals_the_unsharded_one(tmp_path):
    text = SMALL_CRAWL.replace("memory_mb = 0.03", "memory_mb = 512")
    spec = _write(tmp_path, text)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "one")]) == 0
    flags = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    env = dict(os.environ, XLA_FLAGS=flags)  # conftest's flags kept
    cmd = [sys.executable, "-m", "caterjax.cli", "sweep", str(spec), "--out"]
    done = subprocess.run(
        [*cmd, str(tmp_path / "four")], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    info = json.loads((tmp_path / "four" / "sweep.json").read_text())
    assert len(info["runs"][-1]["devices"]) == 4 and info["chunk_size"] == 6  # one chunk
    one, four = (read_table(tmp_path / d / "results.csv") for d in ("one", "four"))
    assert one.keys() == four.keys() and one["status"] == four["status"]
    for name in one:
        if name != "status":
            np.testing.assert_allclose(
                four[name], one[name], rtol=1e-12, atol=0, err_msg=name
            )


BAD_SPECS = [
    (
        "[vary.k_E_hto]\nvalues = [1.0]",
        "unknown parameter 'k_E_hto' (did you mean 'k_E_hot'?)",
    ),
    ("[vary.k_E_hot]\nvalues = []", "vary.k_E_hot.values = [] is an empty range"),
    (  # values that float32 cannot tell apart would repeat their designs
        "[vary.k_E_hot]\nvalues = [5.0000001, 2.0, 5.0]",
        "vary.k_E_hot: 5.0 and 5.0000001 are the same number in float32"
        " (sweep.dtype = 'float32'), so their designs would repeat; allowed: values"
        " distinct in float32, or float64",
    ),
    (  # grid points closer than float64 resolves
        "[vary.k_E_hot]\nlower = 5.0\nupper = 5.000000000000001\nnum = 20",
        "are the same number in float64 (sweep.dtype = 'float64'), so their designs"
        " would repeat; allowed: values distinct in float64",
    ),
    (  # a repeated value would run its designs twice
        "[vary.k_E_hot]\nvalues = [1.0, 2.0, 1.0]",
        "vary.k_E_hot.values has 1.0 twice; allowed: distinct values",
    ),
    ("[vary.k_E_hot]\nvalues = [2, 2.0, 2]", "vary.k_E_hot.values has 2.0 3 times"),
    ("[vary.k_E_hot]\nlower = 5.0\nupper = 5.0\nnum = 3", "are reversed or equal"),
    (
        "[vary.k_E_hot]\nlower = 9.0\nupper = 5.0\nnum = 3",
        "vary.k_E_hot.lower = 9.0 and vary.k_E_hot.upper = 5.0 are reversed",
    ),
    ("[vary.k_E_hot]\nlower = 1.0\nupper = 5.0\nnum = 0", "vary.k_E_hot.num = 0 is not"),
    (  # found 2026-12-25: one point ran at lower, upper silently ignored
        "[vary.k_E_hot]\nlower = 1.0\nupper = 5.0\nnum = 1",
        "vary.k_E_hot.num = 1 is not allowed with vary.k_E_hot.lower = 1.0 and"
        " vary.k_E_hot.upper = 5.0: one point cannot be both ends, and upper would be"
        " ignored; allowed: num >= 2, or values = [1.0] for one value",
    ),
    (
        "[vary.k_E_hot]\nlower = -1.0\nupper = 5.0\nnum = 3",
        "vary.k_E_hot.lower = -1.0 is not allowed: it must be >= 0 (finite) in N/m",
    ),
    (  # a drawn design out of range is named by the bound that lets it in
        'method = "lhs"\nn = 4\n[vary.delta_C]\nlower = -0.1\nupper = 0.1',
        "vary.delta_C.upper = 0.1 is not allowed: it must be <= 0 (finite) in m",
    ),
    ("[vary.k_E_hot]\nvalues = [1.0, -3.0]", "vary.k_E_hot.values.1 = -3.0 is not"),
    (
        "[vary.k_E_hot]\nlower = 0.0\nupper = 5.0\nnum = 3\nlog = true",
        "vary.k_E_hot.lower = 0.0 is not allowed with vary.k_E_hot.log = true",
    ),
    (
        "[vary.k_E_hot]\nvalues = [1.0]\nnum = 3",
        "vary.k_E_hot.values is allowed only alone and with sweep.method = 'grid'",
    ),
    ("[sweep.set]\nk_E_hot = -1.0", "sweep.set.k_E_hot = -1.0 is not allowed: it must be"),
    ('method = "random"\nn = 2', "sweep.method = 'random' needs at least one [vary.NAME]"),
    (
        "[sweep.set]\nn_segments = 3",
        "n_segments in sweep.set is not allowed: it is a static option of crawl",
    ),
    (
        "[constraint.slip_1]\nlower = 2.0\nupper = 1.0",
        "constraint.slip_1.lower = 2.0 > constraint.slip_1.upper = 1.0",
    ),
    (
        "[vary.V]\nvalues = [9.0]",
        "vary.V is not allowed: it has no effect on this run (activation = 'instant')",
    ),
    ("[vary.b]\nvalues = [0.1, 'x']", "vary.b.values.1 = 'x' is not allowed"),
    (  # found 2026-12-25: "n_segments is a static option of crawl and planar only",
        # of a crawl spec, and no word of where it goes
        "[vary.n_segments]\nvalues = [2.0, 3.0]",
        "vary.n_segments: 'n_segments' is not allowed: it is a static option of crawl,"
        " not a parameter; allowed: sweep.n_segments in [sweep] (a list of values in a"
        " sweep, each its own block of rows; one value in an optimisation)",
    ),
]


@pytest.mark.parametrize(("vary", "expected"), BAD_SPECS)
def test_bad_specs_exit_2_with_one_clear_line(tmp_path, capsys, vary, expected):
    dtype = 'dtype = "float32"\n' if "float32" in expected else ""
    spec = _write(tmp_path, f'[sweep]\nmodel = "crawl"\nt_end = 1.0\n{dtype}{vary}\n')
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and len(err.splitlines()) == 1, err
    assert not out.exists()  # nothing written


def test_dtype_option_that_repeats_designs_is_refused(tmp_path, capsys):
    """--dtype float32 on values distinct only in float64 names --dtype."""
    spec = _write(
        tmp_path,
        '[sweep]\nmodel = "crawl"\nt_end = 1.0\n'
        "[vary.k_E_hot]\nvalues = [5.0, 5.0000001]\n",
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--dtype", "float32"]) == 2
    err = capsys.readouterr().err.strip()
    assert "same number in float32 (--dtype = 'float32')" in err, err
    assert len(err.splitlines()) == 1 and not out.exists()


PROGRAMME = ROOT / "programmes" / "crawl_lift_roll.toml"  # six phases


@pytest.mark.parametrize(
    ("sweep", "tables", "field"),
    [
        ("", "[vary.phase_7]\nvalues = [0.3, 1.5]", "vary.phase_7"),
        (
            'method = "lhs"\nn = 2',
            "[vary.phase_12]\nlower = 0.1\nupper = 1.0",
            "vary.phase_12",
        ),
        ("", "[sweep.set]\nphase_7 = 0.5", "sweep.set.phase_7"),
    ],
)
def test_a_phase_beyond_the_programme_is_refused_as_set_refuses_it(
    tmp_path, capsys, sweep, tables, field
):
    """A planar phase_k beyond the programme's phases has no effect: a sweep refuses
    to vary or fix it, by the rule --set follows (Model.unused_parameters)."""
    text = (
        f'[sweep]\nmodel = "planar"\nprogramme = "{PROGRAMME}"\nt_end = 0.1\n{sweep}\n'
        f"{tables}\n"
    )
    spec = _write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert (
        f"{field} is not allowed: it has no effect on this run (the programme has 6"
        " phase(s): phase_1 .. phase_6)" in err
    ), err
    assert captured.out == "" and not out.exists()
    name = field.rpartition(".")[2]
    assert load_spec(_write(tmp_path, text.replace(name, "phase_6"), "six.toml"))


def test_a_sweep_notes_the_designs_whose_phase_is_too_short(tmp_path, capsys):
    """A planar phase shorter than 5.9 w (0.118 s at w = 20 ms) is smeared: `simulate`
    notes it (docs/planar.md section 4), and so does a sweep, once, before its first
    chunk, with how many designs the note applies to (sweep.json `notes`). The
    duration is t_phase x phase_1, so 0.05 s at t_phase 1 and 2 (0.1 s) are short,
    0.2 s at either is not: 2 of the 4 designs, as run_notes says design by design."""
    (tmp_path / "flick.toml").write_text(short_phases.PROGRAMME)
    spec = _write(
        tmp_path,
        '[sweep]\nmodel = "planar"\nprogramme = "flick.toml"\nt_end = 0.02\n'
        "spot_check = 0\n[vary.phase_1]\nvalues = [0.05, 0.2]\n"
        "[vary.t_phase]\nvalues = [1.0, 2.0]\n",
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    note = (
        "phase 1 ('flick') lasts 0.05 to 0.1 s, less than 5.9 w = 0.118 s (w = 0.02 s,"
        " the width of the smoothed signals): what it alone switches on or off reaches"
        " 55 to 85 % of full at most; lengthen it (phase_k, t_phase) or give a smaller w"
    )
    info = json.loads((out / "sweep.json").read_text())
    assert info["notes"] == [{"note": note, "designs": 2, "n_segments": [2]}]
    printed = capsys.readouterr().out.splitlines()
    assert printed[1] == f"note: {note} (2 of 4 designs)"  # after the banner
    loaded = load_spec(spec)
    model, base = loaded.setup.model(2), loaded.setup.base_params()
    points = loaded.points()
    noted = [
        bool(model.run_notes(base.replace(phase_1=a, t_phase=b), loaded.setup.t_end))
        for a, b in zip(points["phase_1"], points["t_phase"], strict=True)
    ]
    assert noted == [True, True, False, False]
    # a model without notes computes none (the protocol's default: [])
    crawl = parse_spec(tomllib.loads(SMALL_CRAWL))
    assert design_notes(crawl) == []


@pytest.mark.parametrize(
    ("command", "spec", "table", "what", "other", "allowed"),
    [
        (
            "optimize",
            "crawl_stroke_stiffness.toml",
            "vary",
            "a sweep spec",
            "caterjax sweep",
            "an optimisation spec: title, sweep, optimize, design, constraint",
        ),
        (
            "sweep",
            "optimize_crawl.toml",
            "optimize",
            "an optimisation spec",
            "caterjax optimize",
            "a sweep spec: title, sweep, vary, constraint",
        ),
    ],
)
def test_a_spec_given_to_the_other_command_names_the_command_that_runs_it(
    tmp_path, capsys, command, spec, table, what, other, allowed
):
    """Found 2026-12-25: `caterjax optimize sweeps/crawl_stroke_stiffness.toml` said
    only "unknown field 'vary'; allowed: ...", and `caterjax sweep` of an optimisation
    spec "unknown field 'optimize'": now each says which command runs it."""
    path = ROOT / "sweeps" / spec
    out = tmp_path / "out"
    assert main([command, str(path), "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"caterjax: error: spec {path}: unknown field {table!r}: it is a table of {what}"
        f" (run it with `{other} SPEC --out DIR`); allowed in {allowed}"
    )
    assert not out.exists()


def test_a_short_phase_shared_by_every_design_is_counted_for_each(tmp_path):
    """Found 2026-12-25: a sweep over k_E_hot with a short phase in its programme said
    "(1 of 4 designs)": the note's mask had the shape of the phase durations and w,
    (1,) when none of them varies. It is now one entry per design, in sweep.json's
    count and in predict's draws (PlanarModel.batch_notes)."""
    (tmp_path / "flick.toml").write_text(short_phases.PROGRAMME)
    spec = _write(
        tmp_path,
        '[sweep]\nmodel = "planar"\nprogramme = "flick.toml"\nt_end = 0.02\n'
        "spot_check = 0\n[vary.k_E_hot]\nvalues = [5.0, 10.0, 15.0, 20.0]\n",
    )
    (entry,) = design_notes(load_spec(spec))
    assert entry["designs"] == 4 and entry["note"].startswith("phase 1 ('flick')")
    model = load_spec(spec).setup.model(2)
    params = cj.PlanarParams(k_E_hot=np.array([5.0, 10.0, 15.0]), m=0.3)
    ((note, mask),) = model.batch_notes(params, 0.02)
    assert mask.shape == (3,) and mask.all() and " 0.03 s," in note


def test_a_resume_refuses_a_programme_edited_since_the_run(tmp_path, capsys):
    """The spec names a programme by its file: one edited between a run and its resume
    gives other numbers, so the resume is refused, naming it (until 2026-12-24 it was
    accepted, and the chunks it computed were of the edited programme, beside the
    others' of the old one)."""
    programme = tmp_path / "flick.toml"
    programme.write_text(short_phases.PROGRAMME)
    spec = _write(
        tmp_path,
        '[sweep]\nmodel = "planar"\nprogramme = "flick.toml"\nt_end = 0.02\n'
        "spot_check = 0\n",
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    info = json.loads((out / "sweep.json").read_text())
    assert info["options"]["programme"]["phases"][0]["duration"] == 0.03
    assert main(["sweep", str(spec), "--out", str(out), "--resume"]) == 0  # unchanged
    before = (out / "results.csv").read_bytes()
    programme.write_text(short_phases.PROGRAMME.replace("0.03", "0.04", 1))
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(out), "--resume"]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    changed = "programme.phases[0].duration = 0.03, now 0.04"
    assert f"sweep.json was written with another programme ({changed}); allowed:" in err
    assert captured.out == "" and (out / "results.csv").read_bytes() == before


@pytest.mark.parametrize(
    ("sweep", "expected"),
    [
        (
            'model = "crawl"\nt_end = 1.0\nmethod = "random"\nn = 0',
            "sweep.n = 0 is not allowed",
        ),
        ('model = "crawl"\nt_end = 1.0\nn_segments = []', "zero designs"),
        ('model = "crawl"\nt_end = 1.0\nn_segments = 1001', "integers from 2 to 1000"),
        (  # a count is an integer, as num and n are
            'model = "crawl"\nt_end = 1.0\nn_segments = 2.0',
            "sweep.n_segments = 2.0 is not allowed: integers from 2 to 1000",
        ),
        ('model = "crawl"\nt_end = 1.0\nn_segments = [2, 3.0]', "[2, 3.0] is not"),
        ('model = "crawl"\nt_end = 1.0\nn_segments = true', "= True is not allowed"),
        ('model = "crawl"\nt_end = 1.0\nn_segments = [true, 3]', "[True, 3] is not"),
        ('model = "crawl"\nt_end = 1.0\nmethod = "sobol"', "sweep.method = 'sobol'"),
        ('model = "crawl"\nt_end = 1.0\nmetric = "t_90"', "sweep.metric = 't_90' is not"),
        ('model = "lift"\nt_end = 1.0\nn_segments = 2', "not allowed for lift"),
        (
            f'model = "planar"\nt_end = 1.0\nprogramme = "{PROGRAMME}"\nn_segments = 3',
            "is for 2 segments; allowed: one for sweep.n_segments = 3",
        ),
        ('model = "crawl"\nt_end = 0.0', "sweep.t_end = 0.0 s is not allowed"),
        (
            'model = "crawl"\nt_end = 1.0\ndt = 2.0',
            "sweep.dt = 2.0 s is not allowed: it must be <= sweep.t_end = 1.0 s",
        ),
        (
            'model = "crawl"\nt_end = 1e6\ndt = 1e-6',
            "sweep.t_end = 1000000.0 s with sweep.dt = 1e-06 s would need 1e+12 steps",
        ),
        (
            'model = "crawl"\nt_end = 1.0\nmetric_dt = 2.0',
            "sweep.metric_dt = 2.0 s is not allowed: it must be > 0 and <= sweep.t_end",
        ),
        ('model = "crawl"\nt_end = 1.0\npreset = "papr"', "sweep.preset = 'papr' is not"),
        (
            'model = "crawl"\nt_end = 1.0\nactivation = "hot"',
            "sweep.activation = 'hot' is not allowed",
        ),
        (
            'model = "crawl"\nt_end = 1.0\nn = 2',
            "sweep.n is allowed only with sweep.method",
        ),
        (
            'model = "crawl"\nt_end = 1.0\nmethod = "random"\nn = 20000000',
            "random of sweep.n = 20000000 = 2e+07 designs is not allowed",
        ),
        ('model = "crawl"', "missing field 'sweep.t_end'"),
        ('model = "crawl"\nt_end = 1.0\ndt = "x"', "sweep.dt = 'x' is not allowed"),
        ('model = "crawl"\nt_end = 1.0\nactivation = 1', "sweep.activation = 1 is not"),
        ('model = "crawl"\nt_end = 1.0\ndtype = 32', "sweep.dtype = 32 is not"),
        ('model = "crawl"\nt_end = 1.0\nscheme = 2', "sweep.scheme = 2 is not"),
        ('model = "crawl"\nt_end = 1.0\ntol = "x"', "sweep.tol = 'x' is not"),
        ('model = "crawl"\nt_end = 1.0\nmemory = 5', "unknown field 'sweep.memory'"),
        ('model = "crawl"\nt_end = 1.0\ndtype = "float16"', "sweep.dtype = 'float16' is"),
        ('model = "crawl"\nt_end = 1.0\nscheme = "rk4"', "sweep.scheme = 'rk4' is not"),
        ('model = "crawl"\nt_end = 1.0\nspot_check = -1', "sweep.spot_check = -1 is not"),
        ('model = "crawl"\nt_end = 1.0\nspot_check = 2.5', "sweep.spot_check = 2.5 is not"),
        ('model = "crawl"\nt_end = 1.0\nspot_check = true', "spot_check = True is not"),
        (
            'model = "planar"\nt_end = 1.0\nscheme = "exact_flow"',
            "sweep.scheme = 'exact_flow' is not allowed for this model",
        ),
    ],
)
def test_bad_sweep_tables_exit_2(tmp_path, capsys, sweep, expected):
    num = "" if "random" in sweep else "num = 2"
    spec = _write(
        tmp_path, f"[sweep]\n{sweep}\n[vary.b]\nlower = 0.0\nupper = 0.01\n{num}\n"
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and len(err.splitlines()) == 1, err
    assert err.count(str(spec)) == 1, err  # the spec named once, not once per layer


def test_shipped_sweep_specs_load():
    specs = sorted((ROOT / "sweeps").glob("*.toml"))
    sweeps = [p for p in specs if not p.name.startswith("optimize")]
    assert len(sweeps) >= 3
    for path in sweeps:
        assert load_spec(path).n_points >= 1


@pytest.mark.parametrize(
    ("flag", "expected"),
    [
        (["--memory-mb", "0"], "--memory-mb = 0.0 is not allowed"),
        (["--dtype", "half"], "--dtype = 'half' is not allowed: choose one of float64"),
        (["--scheme", "ars"], "--scheme = 'ars' is not allowed: choose one of ars222"),
    ],
)
def test_a_bad_memory_budget_dtype_or_scheme_exits_2(tmp_path, capsys, flag, expected):
    spec = _write(tmp_path, SMALL_CRAWL)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), *flag]) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


FLOAT32_CRAWL = """
[sweep]
model = "crawl"
t_end = 2.0
method = "random"
n = 6
seed = 5
[vary.k_E_hot]
lower = 5.0
upper = 20.0
[vary.delta_E]
lower = 0.05
upper = 0.15
"""


def test_a_float32_sweep_agrees_with_float64_to_its_rounding(tmp_path, capsys):
    """dtype float32 runs the designs in float32 (about 2x faster, sweeps/README.md):
    its table is not float64's, but within float32's rounding of it. Tolerance: on
    40,000 random 6 s crawls at dt 1e-3 s the displacements of the two differed by at
    most 1.1e-5 m and the estimates by 4.4e-5 m (2026-12-17); these are 2 s runs."""
    spec = _write(tmp_path, FLOAT32_CRAWL)
    f64, f32 = tmp_path / "f64", tmp_path / "f32"
    assert main(["sweep", str(spec), "--out", str(f64)]) == 0
    assert main(["sweep", str(spec), "--out", str(f32), "--dtype", "float32"]) == 0
    a, b = (read_table(d / "results.csv") for d in (f64, f32))
    assert json.loads((f32 / "sweep.json").read_text())["dtype"] == "float32"
    assert json.loads((f64 / "sweep.json").read_text())["dtype"] == "float64"
    assert a["status"] == b["status"] == ["ok"] * 6
    for name in ("displacement_1", "displacement_2", "slip_1", "slip_2"):
        assert not np.array_equal(a[name], b[name]), name  # it did run in float32
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=3e-5, err_msg=name)
    np.testing.assert_allclose(b["err_est"], a["err_est"], rtol=0, atol=1e-4)
    text = (f32 / "results.csv").read_text().splitlines()
    step = text[0].split(",").index("dt_used")
    assert {line.split(",")[step] for line in text[1:]} == {"0.001"}  # float32's text
    # float32 halves the bytes per design, so a chunk holds twice the designs
    loaded = load_spec(spec)
    single, model = dataclasses.replace(loaded, dtype="float32"), cj.CrawlModel()
    assert 2 * bytes_per_design(single, model) == bytes_per_design(loaded, model)
    capsys.readouterr()  # a resume in the other dtype would mix them: refused
    args = ["sweep", str(spec), "--out", str(f64), "--resume", "--dtype", "float32"]
    assert main(args) == 2
    assert "written with dtype float64 (now float32); allowed: the spec, dtype" in (
        capsys.readouterr().err
    )
    needs = pytest.raises(InputError, match="sweep.dtype = 'float64' needs float64")
    with jax.enable_x64(False), needs:  # one clear error, not a silent float32 run
        run_sweep(loaded)


def test_an_exact_flow_sweep_is_the_scheme_run_design_by_design(tmp_path, capsys):
    """scheme = "exact_flow" (or --scheme) runs every design with that scheme: the
    table's displacements are those of simulate_batch with it, not ARS(2,2,2)'s; the
    scheme is recorded and a resume with another one is refused."""
    text = FLOAT32_CRAWL.replace("seed = 5", "seed = 5\nscheme = 'exact_flow'")
    spec = _write(tmp_path, text)
    out = tmp_path / "flow"
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    table = read_table(out / "results.csv")
    assert json.loads((out / "sweep.json").read_text())["scheme"] == "exact_flow"
    loaded = load_spec(spec)
    points = loaded.points()
    params = cj.CrawlParams().replace(**{k: jnp.asarray(v) for k, v in points.items()})
    for name, close in (("exact_flow", True), ("ars222", False)):
        traj = cj.simulate_batch(cj.CrawlModel(), params, 2.0, scheme=SCHEMES[name])
        d = np.asarray(cj.displacement(traj))[:, 0]
        agrees = np.allclose(table["displacement_1"], d, rtol=0, atol=1e-12)
        assert agrees == close, (name, table["displacement_1"], d)
    capsys.readouterr()
    resume = ["sweep", str(spec), "--out", str(out), "--resume", "--scheme", "ars222"]
    assert main(resume) == 2
    assert "written with scheme exact_flow (now ars222)" in capsys.readouterr().err
    resume = ["sweep", str(spec), "--out", str(out), "--resume", "--tol", "1e-3"]
    assert main(resume) == 2
    assert "written with tol none (now 0.001)" in capsys.readouterr().err


def test_constraints_mark_rows_and_the_best_design_meets_them(monkeypatch):
    # t_phase from 0.3 to 1.2 s: the resonant gaits (0.35-0.42 s) are fastest and slip
    # by far more than 2 cm while anchored; the constraint excludes them from "best"
    doc = {
        "sweep": {"model": "crawl", "t_end": 3.0, "dt": 2.5e-3},
        "vary": {"t_phase": {"lower": 0.3, "upper": 1.2, "num": 10}},
        "constraint": {"slip_2": {"upper": 0.02}},
    }
    spec = parse_spec(doc)
    result = run_sweep(spec)
    table = result.table
    feasible = table["slip_2"] <= 0.02
    np.testing.assert_array_equal(table["feasible"], feasible.astype(int))
    assert not feasible.all() and feasible.any()
    assert result.best["slip_2"] <= 0.02
    free = run_sweep(parse_spec({k: v for k, v in doc.items() if k != "constraint"}))
    assert "feasible" not in free.table
    assert free.best["mean_speed"] >= result.best["mean_speed"]
    for status, ok in zip(table["status"], feasible, strict=True):
        assert ("violates a constraint" in status) == (not ok)
    # the figure crosses out the designs that break it (found 2026-12-24: drawn as
    # the feasible ones, the brightest points were not the best)
    import caterjax.report.sweep_figures as figures

    drawn = []
    monkeypatch.setattr(figures, "save", lambda fig, path, rect=None: drawn.append(fig))
    figures.plot_sweep(spec, table, result.best, "unused.png")
    (crosses,) = [
        line
        for ax in drawn[0].axes[:1]
        for line in ax.get_lines()
        if line.get_label() == "breaks a constraint"
    ]
    np.testing.assert_array_equal(crosses.get_xdata(), table["t_phase"][~feasible])


def test_no_best_design_says_why():
    doc = {"sweep": {"model": "lift", "t_end": 1.0}, "vary": {"M_max": {"values": [2.0]}}}
    spec = parse_spec(doc)
    table = {"ok": np.array([0, 0]), "t_90": np.array([1.0, 2.0])}
    assert no_best_reason(spec, table).startswith("no design is ok")
    table = {"ok": np.array([1, 1]), "feasible": np.array([0, 0]), "t_90": table["t_90"]}
    assert no_best_reason(spec, table).startswith("no ok design meets the constraints")
    table = {"ok": np.array([1, 1]), "t_90": np.array([np.inf, np.inf])}
    assert best_design(spec, table) is None
    assert no_best_reason(spec, table).startswith("no ok design has a finite t_90")


def _drawn_points(spec, result, monkeypatch, tmp_path):
    """(x, y) of the points the sweep figure scatters or the cells it colours."""
    import caterjax.report.sweep_figures as figures

    drawn = []
    monkeypatch.setattr(figures, "save", lambda fig, path, rect=None: drawn.append(fig))
    figures.plot_sweep(spec, result.table, result.best, tmp_path / "sweep.png")
    (fig,) = drawn
    ax = fig.axes[0]
    points = [c.get_offsets() for c in ax.collections if hasattr(c, "get_offsets")]
    return np.concatenate(points), ax.get_title()


def test_a_random_sweep_figure_projects_every_design(monkeypatch, tmp_path):
    """Random designs share no values of the third parameter: slicing through the best
    one (as a grid is) left a single point; all designs are drawn."""
    from caterjax.design.spec import parse_spec
    from caterjax.design.sweep import run_sweep

    doc = {
        "sweep": {"model": "crawl", "t_end": 0.5, "dt": 5e-3, "method": "random", "n": 9},
        "vary": {
            "k_E_hot": {"lower": 5.0, "upper": 20.0},
            "k_C_hot": {"lower": 5.0, "upper": 20.0},
            "delta_E": {"lower": 0.05, "upper": 0.15},
        },
    }
    spec = parse_spec(doc)
    result = run_sweep(spec)
    points, title = _drawn_points(spec, result, monkeypatch, tmp_path)
    ok = result.table["ok"] == 1
    assert ok.sum() >= 8
    expected = np.column_stack([result.table["k_E_hot"], result.table["k_C_hot"]])
    np.testing.assert_allclose(
        points[np.lexsort(points.T[::-1])],
        expected[np.lexsort(expected.T[::-1])],
        rtol=1e-12,
        atol=0,
    )
    assert "all delta_E" in title


def test_a_float32_sweep_that_misses_tol_says_why_and_how_to_tell(tmp_path, capsys):
    """A tolerance below what dt/16 reaches: every design is flagged, the summary counts
    them under their reason, and in float32 it says that its rounding may be why and
    how to tell, not that float64 meets tol (found 2026-12-25: it said so, here at
    tol = 1e-12, which float64 misses too)."""
    spec = _write(tmp_path, FLOAT32_CRAWL.replace("t_end = 2.0", "t_end = 0.2\ndt = 1e-2"))
    args = ["sweep", str(spec), "--out", str(tmp_path / "o"), "--tol", "1e-12"]
    assert main([*args, "--dtype", "float32"]) == 0
    out = capsys.readouterr().out
    assert "0 ok, 6 not ok; " in out
    assert (
        "  6 designs (0 ok, 6 not ok): the error estimate exceeds tol at the smallest"
        in out
    )
    assert "float32's rounding can keep a design's estimate above tol" in out
    assert "rerun in float64 (--dtype float64) to tell" in out
    assert "float64 meets it" not in out
    assert "no design is ok (their reasons are in results.csv, column status)" in out


def test_designs_are_counted_by_whole_notes_ok_or_not():
    """A note may itself contain '; ' (the step check's), so the summary counts the
    notes a status contains, not the pieces between separators; over all the designs,
    ok or not (until 2026-12-25 the notes of ok designs were not counted)."""
    model = cj.CrawlModel()
    step, stops = model.check_notes()["step"], model.check_notes()["stops"]
    assert "; " in step  # the case this guards
    statuses = ["ok", f"{step}; {stops}", step, "a metric is not finite", stops]
    counts = sweep_metrics.status_counts(model, [1, 0, 0, 0, 1], statuses)
    assert counts == [  # most frequent first (a tie: in the model's order)
        {"note": stops, "designs": 2, "ok": 1, "not_ok": 1},
        {"note": step, "designs": 2, "ok": 0, "not_ok": 2},
        {"note": "a metric is not finite", "designs": 1, "ok": 0, "not_ok": 1},
    ]


def test_an_axis_out_to_the_float_limits_stays_finite_and_within_it():
    """Bounds as far apart as allowed (1e-300 to 1.7e308 log-spaced, -1.7e308 to
    1.7e308 linear): upper / lower and upper - lower overflow, and a random sweep once
    drew w = inf from them; ordinary ranges keep numpy's own values bitwise."""
    from caterjax.design.spec import Axis

    u = np.random.default_rng(0).random(1000)
    for axis in (
        Axis("w", lower=1e-300, upper=1.7e308, num=7, log=True),
        Axis("delta_C", lower=-1.7e308, upper=1.7e308, num=7),
    ):
        for values in (axis.scale(u), axis.grid()):
            assert np.all(np.isfinite(values)), values
            assert values.min() >= axis.lower and values.max() <= axis.upper
    np.testing.assert_array_equal(
        Axis("k_E_hot", lower=2.0, upper=50.0, num=15).grid(), np.linspace(2.0, 50.0, 15)
    )
    log = Axis("k_E_hot", lower=2.0, upper=50.0, log=True)
    np.testing.assert_array_equal(log.scale(u), np.exp(np.log(2.0) + u * np.log(25.0)))


@pytest.mark.parametrize(
    "doc",
    [
        {"method": "grid", "vary": {"w": {"values": [1e-300, 1e-30, 1.0, 1.7e308]}}},
        {
            "method": "random",
            "n": 6,
            "vary": {
                "w": {"lower": 1e-300, "upper": 1.7e308, "log": True},
                "k_E_hot": {"lower": 1e-300, "upper": 1.7e308},
            },
        },
    ],
    ids=["1-D grid", "2-D random"],
)
def test_a_sweep_of_extreme_values_draws_its_figure(monkeypatch, tmp_path, doc):
    """Allowed values out to 1.7e308 on an axis: matplotlib failed on them (a singular
    linear axis, log ticks beyond the float range) and the sweep ended in a traceback.
    The figure's axes are log where positive values span decades, and stop at the
    magnitudes matplotlib can draw (DRAWABLE)."""
    import caterjax.report.sweep_figures as figures

    spec = parse_spec(
        {
            "sweep": {"model": "crawl", "t_end": 0.05, "method": doc["method"]}
            | ({"n": doc["n"]} if "n" in doc else {}),
            "vary": doc["vary"],
        }
    )
    result = run_sweep(spec)
    limits = []
    save = figures.save

    def record(fig, path, rect=None):
        limits.extend((ax.get_xscale(), ax.get_xlim()) for ax in fig.axes[:1])
        save(fig, path, rect)

    monkeypatch.setattr(figures, "save", record)
    figures.plot_sweep(spec, result.table, result.best, tmp_path / "sweep.png")
    assert (tmp_path / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    ((scale, (low, high)),) = limits
    assert scale == "log"
    x = result.table[spec.names[0]]
    drawable = x[x <= figures.DRAWABLE[1]]
    assert figures.DRAWABLE[0] <= low <= x.min() and drawable.max() <= high
    assert high <= figures.DRAWABLE[1]


def test_a_slow_chunk_reports_its_rate_in_significant_digits():
    """A chunk of thermal designs can run below 0.5 designs/s, which ',.0f' showed as
    '0 designs/s' (found 2026-12-24)."""
    done = sweep_module.ChunkDone(
        index=1, of=2, n_segments=2, designs=3, seconds=12.0, compiling=False
    )
    assert str(done).endswith("3 designs in 12.00 s, 0.25 designs/s")
    assert sweep_module.rate_text(123_456.7) == "123,457 designs/s"
    assert sweep_module.rate_text(42.37) == "42.4 designs/s"


@pytest.mark.parametrize("fixed_I", [None, 0.004])
def test_a_varied_mass_keeps_a_fixed_inertia_and_derives_one_that_is_not(fixed_I):
    """The lift's I = m R^2 follows a varied m unless the spec fixes I ([sweep.set]);
    until 2026-12-24 a fixed I was re-derived from each design's m."""
    doc = {
        "sweep": {"model": "lift", "t_end": 0.5, "dt": 1e-2},
        "vary": {"m": {"values": [0.2, 0.3]}},
    }
    if fixed_I is not None:
        doc["sweep"]["set"] = {"I": fixed_I}
    setup = parse_spec(doc).setup
    m = jnp.array([0.2, 0.3])
    params = setup.with_values(setup.base_params(), {"m": m})
    R = setup.base_params().R
    want = m * R * R if fixed_I is None else jnp.full(2, fixed_I)
    np.testing.assert_allclose(np.asarray(params.I), np.asarray(want), rtol=1e-15)


def test_a_heatmap_says_what_its_grey_cells_are(monkeypatch, tmp_path):
    """Grey cells had no legend: a lift too weak to pass 90 deg (t_90 = inf, ok) is
    grey as a not-ok design is (found 2026-12-24 on sweeps/planar_roll_time.toml,
    four of six cells grey, one design not ok). The panel's title says it."""
    doc = {
        "sweep": {"model": "lift", "t_end": 1.5, "dt": 1e-2},
        "vary": {"M_max": {"values": [1.0, 2.5]}, "t_heat": {"values": [1.0, 1.2]}},
    }
    spec = parse_spec(doc)
    result = run_sweep(spec)
    assert np.all(result.table["ok"] == 1)
    assert np.sum(np.isinf(result.table["t_90"])) == 2  # M_max = 1: never lifts
    _, title = _drawn_points(spec, result, monkeypatch, tmp_path)
    assert "grey: not ok or no t_90" in title
    doc["vary"]["M_max"]["values"] = [2.0, 2.5]
    spec = parse_spec(doc)
    _, title = _drawn_points(spec, run_sweep(spec), monkeypatch, tmp_path)
    assert "grey" not in title


def test_a_planar_sweeps_figure_shows_the_largest_peak_angle_not_their_sum():
    """Per-segment families are drawn summed over the segments (slip: the body's
    slip), but a sum of peak angles is no angle any segment reached: a roll (pi) and a
    segment that stayed flat drew 3.14 rad, three rolled segments 9.4 rad (until
    2026-12-24). The peak angle is drawn as the largest over the segments."""
    from caterjax.report import sweep_figures

    doc = {"sweep": {"model": "planar", "t_end": 1.0}}
    spec = parse_spec({**doc, "vary": {"k_E_hot": {"values": [5.0, 6.0]}}})
    labels = dict(sweep_figures._panels(spec))
    assert labels["peak_angle"] == "peak_angle, largest over the segments (rad)"
    table = {
        "peak_angle_1": np.array([3.1, 0.2]),
        "peak_angle_2": np.array([3.0, np.nan]),
        "ok": np.array([1, 1]),
    }
    np.testing.assert_array_equal(
        sweep_figures._value(spec, table, "peak_angle"), [3.1, 0.2]
    )
    table = {"slip_1": np.array([0.1]), "slip_2": np.array([0.2]), "ok": np.array([1])}
    np.testing.assert_allclose(sweep_figures._value(spec, table, "slip"), [0.3])


@pytest.mark.parametrize("memory_mb", [-1.0, 1e9, math.nan, "big"])
def test_run_sweep_refuses_a_memory_budget_as_the_command_line_does(memory_mb):
    """Found 2026-12-24 (an API pass): run_sweep(spec, memory_mb=-1) ran one design per
    chunk, 1e9 MB was taken (one chunk of every design, out of memory at scale) and a
    str failed in math (TypeError); --memory-mb refuses each."""
    spec = parse_spec(
        {
            "sweep": {"model": "crawl", "t_end": 0.2, "dtype": "float32"},
            "vary": {"k_E_hot": {"values": [5.0, 10.0]}},
        }
    )
    with pytest.raises(InputError, match=r"^memory_mb = .* is not allowed: it must be"):
        run_sweep(spec, memory_mb=memory_mb)


def test_run_sweep_and_parse_spec_refuse_what_is_not_theirs_before_running(tmp_path):
    """Found 2026-12-25 (an API pass): run_sweep(spec, progress=3) failed with a
    TypeError once the first chunk was computed, run_sweep(spec, out=FILE) with
    FileExistsError, run_sweep("sweeps/x.toml") with AttributeError, and
    parse_spec("sweeps/x.toml") said "spec <dict>:  must be a table, not str"."""
    spec = parse_spec(
        {
            "sweep": {"model": "crawl", "t_end": 0.2, "dtype": "float32"},
            "vary": {"k_E_hot": {"values": [5.0, 10.0]}},
        }
    )
    with pytest.raises(InputError, match=r"^progress = 3 is not allowed: None \(or"):
        run_sweep(spec, progress=3)
    file = tmp_path / "results"
    file.write_text("")
    with pytest.raises(InputError, match=r"^out = '.*results' is not allowed: it is a"):
        run_sweep(spec, out=file)
    with pytest.raises(
        InputError,
        match=r"^spec <dict>: doc is a str; allowed: the parsed TOML as a dict \(a spec"
        r" file: load_spec\(path\)\)$",
    ):
        parse_spec("sweeps/lift_power.toml")
    with pytest.raises(InputError, match=r"^spec is of type str; allowed: a SweepSpec"):
        run_sweep("sweeps/lift_power.toml")


def test_a_heatmaps_outer_cells_of_values_of_one_sign_stop_at_zero():
    """Found 2026-12-24: sweeps/planar_roll_time.toml's phase_3 of 0.3 and 1.5 s drew
    an axis from -0.3 s, a duration no design can have."""
    from caterjax.report import sweep_figures

    def edges(values, scale="linear"):
        return sweep_figures._edges(np.array(values), scale).tolist()

    assert edges([0.3, 1.5]) == pytest.approx([0.0, 0.9, 2.1])
    assert edges([-1.5, -0.3]) == pytest.approx([-2.1, -0.9, 0.0])
    assert edges([-1.0, 1.0]) == pytest.approx([-2.0, 0.0, 2.0])
    assert edges([0.0]) == pytest.approx([-0.5, 0.5])
    assert edges([0.2]) == pytest.approx([0.0, 0.7])


@pytest.mark.parametrize("n_segments", [[2], [2, 3]])
def test_a_sweep_over_n_segments_alone_ticks_whole_numbers(monkeypatch, n_segments):
    """With nothing varied the figure's x axis is the number of segments: its ticks
    are whole numbers, also for one value (until 2026-12-24 1.900, 1.925, ..., 2.100:
    matplotlib's integer ticks need two integers in view unless told otherwise)."""
    import caterjax.report.sweep_figures as figures

    doc = {"sweep": {"model": "crawl", "t_end": 0.05, "dt": 1e-2, "spot_check": 0}}
    doc["sweep"]["n_segments"] = n_segments
    spec = parse_spec(doc)
    result = run_sweep(spec)
    drawn = []
    monkeypatch.setattr(figures, "save", lambda fig, path, rect=None: drawn.append(fig))
    figures.plot_sweep(spec, result.table, result.best, "unused.png")
    for ax in drawn[0].axes:
        low, high = ax.get_xlim()
        ticks = [t for t in ax.get_xticks() if low <= t <= high]
        assert ticks and all(float(t).is_integer() for t in ticks), ticks
        assert set(n_segments) <= set(ticks)


def test_a_row_notes_an_element_that_never_reached_its_transition(tmp_path, capsys):
    """A thermal lift at 4 V never warms its spring to L_T_tr: the row is ok (a note,
    not a fault) and its status says why nothing lifted; at 9 V it does not. The
    peak_activation_L column (unit '') holds the spring's largest activation."""
    spec = _write(
        tmp_path,
        '[sweep]\nmodel = "lift"\npreset = "prototype"\nt_end = 6.0\n'
        "[vary.V]\nvalues = [4.0, 9.0]\n",
    )
    out = tmp_path / "lift"
    assert (
        main(["sweep", str(spec), "--out", str(out)]) == 0 and (out / "sweep.json").exists()
    )
    table = read_table(out / "results.csv")
    assert list(table["ok"]) == [1, 1]
    note = "the lift spring (L_) was heated but never reached its transition temperature"
    assert note in table["status"][0] and table["status"][1] == "ok"
    assert table["peak_activation_L"][0] < 0.5 <= table["peak_activation_L"][1]
    info = json.loads((out / "sweep.json").read_text())
    assert {"name": "peak_activation_L", "unit": ""} in info["columns"]
    # the summary counts the notes of ok designs too (found 2026-12-25: it counted those
    # of designs not ok only, and said nothing of these), in sweep.json as printed
    reached, full = table["status"][0].split("; ", 1)  # (the note has a '; ' itself)
    assert reached == "90 deg not reached (t_90 = inf)" and full.startswith(note)
    counts = [
        {"note": "90 deg not reached (t_90 = inf)", "designs": 1, "ok": 1, "not_ok": 0},
        {"note": full, "designs": 1, "ok": 1, "not_ok": 0},
    ]
    assert info["status_notes"] == counts
    lines = capsys.readouterr().out.splitlines()
    at = lines.index("the notes in the designs' status, over all 2:")
    assert lines[at - 1].startswith("2 ok, 0 not ok; 1 chunk of 2 designs")
    assert lines[at + 1 : at + 3] == [
        "  1 design (1 ok, 0 not ok): 90 deg not reached (t_90 = inf)",
        f"  1 design (1 ok, 0 not ok): {full}",
    ]


LIFT_UNDER_T90 = """
[sweep]
model = "lift"
preset = "prototype"
t_end = 10.0
spot_check = 0
metric = "heat_input"
[vary.V]
values = [5.0, 5.5, 6.0, 6.5]
[constraint.t_90]
upper = 8.0
"""


def test_the_summary_counts_the_designs_that_break_a_constraint(tmp_path, capsys):
    """Found 2026-12-25: a lift sweep under `[constraint.t_90] upper = 8` (t_90 = inf,
    not finite, below about 5.75 V) marked 3 of its 4 ok designs "violates a
    constraint" in results.csv, but the summary said "4 ok, 0 not ok" and counted only
    "90 deg not reached", and sweep.json's status_notes left the note out. Now it is
    counted with the others, in sweep.json as printed."""
    out = tmp_path / "lift"
    assert main(["sweep", str(_write(tmp_path, LIFT_UNDER_T90)), "--out", str(out)]) == 0
    table = read_table(out / "results.csv")
    assert list(table["ok"]) == [1, 1, 1, 1] and list(table["feasible"]) == [0, 0, 0, 1]
    assert np.isinf(table["t_90"][:2]).all() and 8.0 < table["t_90"][2] < np.inf
    counts = json.loads((out / "sweep.json").read_text())["status_notes"]
    violated = {"note": "violates a constraint", "designs": 3, "ok": 3, "not_ok": 0}
    reached = {"note": "90 deg not reached (t_90 = inf)", "designs": 2, "ok": 2}
    assert counts == [violated, {**reached, "not_ok": 0}]
    out_text = capsys.readouterr().out
    assert "  3 designs (3 ok, 0 not ok): violates a constraint\n" in out_text
    assert "best (min heat_input): design 3: V = 6.5: " in out_text


def test_a_broken_pipe_stops_a_sweep_with_its_run_recorded(tmp_path):
    """Found 2026-12-25: `caterjax sweep SPEC --out DIR 2>&1 | head -1` ended the sweep
    at its next progress line with status 141 and sweep.json holding no record of the
    run (`runs` = []), unlike Ctrl-C and SIGTERM. Now the run is recorded as
    interrupted, no temporary file is left, and --resume continues it."""
    spec = _write(tmp_path, LONG_CRAWL)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "caterjax.cli", "sweep", str(spec), "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        for line in proc.stderr:  # running: a chunk is written
            if line.startswith(b"sweep: chunk 2/"):
                break
        proc.stderr.close()  # the reader goes away: the next progress line breaks
        assert proc.wait(timeout=120) == 128 + signal.SIGPIPE
    finally:
        proc.kill()
    info = json.loads((out / "sweep.json").read_text())
    assert not info["complete"] and info["runs"][-1]["interrupted"] is True
    assert info["runs"][-1]["chunks_computed"] >= 2
    assert not list(out.glob("**/.*.tmp"))


def test_a_refused_resume_names_the_fields_that_differ():
    """A table added, a value changed, a list of another length; past three, a count."""
    from caterjax.design.output_folder import changed_fields

    was = {"sweep": {"t_end": 6.0, "n_segments": [2, 3]}, "vary": {"V": {"num": 7}}}
    now = {"sweep": {"t_end": 6.0, "n_segments": 2}, "vary": {"V": {"num": 8}}}
    now["constraint"] = {"t_90": {"upper": 8.0}}
    assert changed_fields(was, now) == (
        "sweep.n_segments = [2, 3], now 2; vary.V.num = 7, now 8;"
        " constraint.t_90.upper = none, now 8.0"
    )
    now["sweep"]["t_end"] = 5.0
    assert changed_fields(was, now, shown=2) == (
        "sweep.t_end = 6.0, now 5.0; sweep.n_segments = [2, 3], now 2; and 2 more"
    )


def test_a_line_figure_shares_its_x_axis_and_draws_the_constraints_bounds(monkeypatch):
    """Found 2026-12-25: each panel of a 1-D figure fitted its x axis to its own finite
    values, so the t_90 panel, without the designs that never lift (t_90 = inf), was
    shifted against the heat-input panel and the best design's dotted line stood
    elsewhere in each; and a constraint's bound was not drawn. Now every panel has the
    same x limits and the constrained metric's panel has a dashed line at its bound."""
    import caterjax.report.sweep_figures as figures

    lift = {"model": "lift", "preset": "prototype", "t_end": 10.0, "spot_check": 0}
    spec = parse_spec(
        {
            "sweep": lift,
            "vary": {"V": {"values": [5.0, 6.0, 7.0]}},
            "constraint": {"t_90": {"upper": 8.0}},
        }
    )
    result = run_sweep(spec)
    assert np.isinf(result.table["t_90"][0])  # the case: a panel with fewer points
    drawn = []
    monkeypatch.setattr(figures, "save", lambda fig, path, rect=None: drawn.append(fig))
    figures.plot_sweep(spec, result.table, result.best, "unused.png")
    axes = drawn[0].axes
    assert len({ax.get_xlim() for ax in axes}) == 1, [ax.get_xlim() for ax in axes]
    assert axes[0].get_ylabel().startswith("time to 90")
    (bound,) = [ln for ln in axes[0].get_lines() if ln.get_linestyle() == "--"]
    assert list(bound.get_ydata()) == [8.0, 8.0]
    assert bound.get_label() == "constraint t_90 <= 8"
    assert not [
        ln for ax in axes[1:] for ln in ax.get_lines() if ln.get_linestyle() == "--"
    ]


def test_a_sweep_shorter_than_the_default_step_runs_two_steps(tmp_path):
    """Found 2026-12-25: a spec with t_end below its model's default step and no dt
    was refused ('sweep.dt = 0.005 s ... must be <= sweep.t_end'), where
    `caterjax.simulate` ran it; now its step is t_end / 2, whose error is estimated."""
    spec = _write(
        tmp_path,
        '[sweep]\nmodel = "lift"\nt_end = 0.002\n[vary.M_max]\nvalues = [2.0, 2.5]\n',
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    rows = (out / "results.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert [float(r.split(",")[header.index("dt_used")]) for r in rows[1:]] == [0.001] * 2
    assert all(
        math.isfinite(float(r.split(",")[header.index("err_est")])) for r in rows[1:]
    )


def test_a_sweep_of_one_step_runs_says_it_has_no_estimate(tmp_path, capsys):
    """One step has no step-doubling estimate (err_est NaN): the summary line said
    "largest err_est nan" under numpy's all-NaN warning (until 2026-12-25)."""
    text = (
        '[sweep]\nmodel = "lift"\nt_end = 0.002\ndt = 0.002\n[vary.M_max]\nvalues = [2.0]\n'
    )
    spec = _write(tmp_path, text)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 0
    assert (
        "error estimate: largest err_est none (all NaN), step used"
        in capsys.readouterr().out
    )


def test_a_spec_dict_built_with_numpy_or_jax_reads_as_its_toml_does():
    """Found 2026-12-25 (an API pass): parse_spec from Python refused num = np.int64(3)
    ("is not allowed: an integer"), values = np.linspace(...), a tuple or a JAX array
    ("it must be an array ([...])") and t_end = np.float32(0.5) ("a number")."""

    def doc(t_end, axis):
        return {
            "sweep": {"model": "crawl", "t_end": t_end, "dt": 5e-3},
            "vary": {"k_E_hot": axis},
        }

    plain = parse_spec(doc(0.5, {"values": [5.0, 12.5, 20.0]}))
    ranged = parse_spec(doc(0.5, {"lower": 5.0, "upper": 20.0, "num": 3}))
    for t_end, axis, same in (
        (np.float32(0.5), {"values": np.linspace(5.0, 20.0, 3)}, plain),
        (0.5, {"values": (5.0, 12.5, 20.0)}, plain),
        (jnp.asarray(0.5), {"values": jnp.array([5.0, 12.5, 20.0])}, plain),
        (0.5, {"lower": np.float32(5.0), "upper": 20, "num": np.int64(3)}, ranged),
    ):
        spec = parse_spec(doc(t_end, axis))  # (its document is the dict as given)
        assert spec.axes == same.axes and vars(spec.setup) == vars(same.setup)
        assert type(spec.setup.t_end) is float
    with pytest.raises(InputError, match=r"vary.k_E_hot.num = 3.0 is not allowed: an int"):
        parse_spec(doc(0.5, {"lower": 5.0, "upper": 20.0, "num": np.float64(3.0)}))
