"""A sweep's spot check: the error it reports is the designs' true error (against an
independent, much finer float64 run), a missed estimate is reported, the command line
prints it and sweep.json keeps it."""

from __future__ import annotations

import json
import tomllib

import numpy as np

import caterjax as cj
from caterjax.cli.main import main
from caterjax.design.spec import parse_spec
from caterjax.design.spot_check import spot_check, summary
from caterjax.design.sweep import run_sweep

SPEC = """
[sweep]
model = "crawl"
preset = "paper"
t_end = 2.0
dt = 2e-3
method = "random"
n = 12
seed = 3
dtype = "float32"
spot_check = 4
[vary.k_E_hot]
lower = 5.0
upper = 20.0
[vary.mu_off]
lower = 0.05
upper = 0.2
"""


def _spec(text=SPEC):
    return parse_spec(tomllib.loads(text))


def test_the_spot_check_reports_each_designs_true_error():
    """In float64, where a design's run is the same in any layout (to 1e-12 m), so the
    reference is all that differs."""
    spec = _spec(SPEC.replace('dtype = "float32"', 'dtype = "float64"'))
    result = run_sweep(spec)
    record = result.info["spot_check"]
    table = result.table
    assert len(record["designs"]) == 4 and record["unit"] == "m"
    assert record["reference"] == "float64 at dt_used / 16"
    for design, error in zip(record["designs"], record["error"], strict=True):
        row = int(np.flatnonzero(table["design"] == design)[0])
        params = spec.setup.base_params().replace(
            **{n: float(table[n][row]) for n in spec.names}
        )
        run = cj.simulate(cj.CrawlModel(), params, 2.0, 2e-3, save_every=2)
        # independent of the spot check's own reference: a 256th of the step
        fine = cj.simulate(cj.CrawlModel(), params, 2.0, 2e-3 / 256, save_every=512)
        true = float(np.max(np.abs(np.asarray(run.q) - np.asarray(fine.q))))
        # measured (12 designs, ARS(2,2,2) and exact_flow): within 1.1 % of it
        np.testing.assert_allclose(error, true, rtol=0.05)
        assert error > 0
    assert record["missed"] == [
        d
        for d, e, est in zip(
            record["designs"], record["error"], record["err_est"], strict=True
        )
        if est < e
    ]
    # the same designs on a rerun (drawn with the spec's seed)
    assert list(spot_check(spec, table, 4).designs) == record["designs"]


def test_a_missed_estimate_is_reported():
    spec = _spec()
    table = dict(run_sweep(_spec(SPEC.replace("spot_check = 4", "spot_check = 0"))).table)
    table["err_est"] = np.full_like(table["err_est"], 1e-12)  # an estimate that misses
    record = {**spot_check(spec, table, 3).to_json("m"), "seconds": 1.0}
    assert record["missed"] == record["designs"] and len(record["designs"]) == 3
    line = summary(record)
    assert "err_est MISSED on 3" in line and "understates" in line


def test_a_design_exact_at_both_steps_is_bounded_not_infinitely_off():
    """A design that does not move (delta_E = 0: error and err_est both 0) is bounded
    by its estimate: its ratio is 0, where until 2026-12-24 the line said "at most
    infx its err_est"; an error beside an estimate of 0 is still infinitely off."""
    record = {
        "designs": [0, 1],
        "error": [0.0, 1e-6],
        "err_est": [0.0, 1e-5],
        "reference": "float64 at dt_used / 16",
        "max_error": 1e-6,
        "missed": [],
        "unit": "m",
        "seconds": 1.0,
    }
    line = summary(record)
    assert "error at most 1e-06 m, at most 0.1x its err_est (1.0 s)" in line, line
    assert line.endswith("err_est bounded every one")
    record = {**record, "designs": [0], "error": [0.0], "err_est": [0.0], "max_error": 0}
    assert "error at most 0 m, at most 0x its err_est" in summary(record)
    missed = {**record, "error": [1e-9], "max_error": 1e-9, "missed": [0]}
    assert "at most infx its err_est" in summary(missed)


def test_the_command_line_prints_it_and_sweep_json_keeps_it(tmp_path, capsys):
    path = tmp_path / "spec.toml"
    path.write_text(SPEC)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("spot check:"))
    assert "4 random ok designs re-run in float64 at dt_used / 16" in line
    record = json.loads((tmp_path / "out" / "sweep.json").read_text())["spot_check"]
    assert len(record["designs"]) == 4
    assert summary(record) == line


def test_each_step_of_a_tolerance_is_reported_before_its_run():
    """With different dt_used (a table whose designs were re-run at dt / 4), a progress
    event before each group's run: its designs and the reference's steps."""
    spec = _spec(SPEC.replace('dtype = "float32"', 'dtype = "float64"'))
    table = dict(run_sweep(_spec(SPEC.replace("spot_check = 4", "spot_check = 0"))).table)
    table["dt_used"] = np.where(np.arange(12) % 3 == 0, 5e-4, table["dt_used"])
    events = []
    record = spot_check(spec, table, 4, events.append)
    assert [(e.index, e.of) for e in events] == [(1, 2), (2, 2)]
    assert sum(e.designs for e in events) == len(record.designs) == 4
    assert [e.dt for e in events] == [5e-4, 2e-3]  # the finest first
    assert [e.steps for e in events] == [4000 * 16, 1000 * 16]
    assert str(events[0]).startswith("sweep: spot check 1/2: re-running ")


def test_spot_check_zero_turns_it_off():
    spec = _spec(SPEC.replace("spot_check = 4", "spot_check = 0"))
    assert run_sweep(spec).info["spot_check"] is None


def test_a_reference_too_long_to_run_skips_the_check_not_the_sweep(monkeypatch):
    """The reference has 16x the steps; past the step limit the sweep still completes
    and says why there is no spot check."""
    from caterjax.solvers import run_limits

    spec = _spec(SPEC.replace("dt = 2e-3", "dt = 1e-2"))  # 200 steps; reference 3,200
    monkeypatch.setattr(run_limits, "MAX_STEPS", 1000)
    result = run_sweep(spec)
    assert result.info["complete"] and len(result.table["design"]) == 12
    record = result.info["spot_check"]
    assert "steps per run" in record["skipped"]
    assert summary(record).startswith("spot check skipped: ")


def test_a_spec_without_spot_check_checks_eight_designs(monkeypatch):
    """The default, which the suite's conftest turns off elsewhere."""
    from caterjax.design import spec as spec_module
    from caterjax.design import spot_check as spot_module

    monkeypatch.setattr(spec_module, "SPOT_DESIGNS", spot_module.SPOT_DESIGNS)
    assert _spec(SPEC.replace("spot_check = 4\n", "")).spot_check == 8
