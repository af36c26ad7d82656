"""check-grad: reverse, forward and central differences agree for every parameter of
each registered model, and a wrong derivative is flagged."""

from __future__ import annotations

import dataclasses
import json

import jax
import pytest

from caterjax.cli.main import main
from caterjax.inference import gradcheck

# The tool's check runs here on each registered model's instant case. The thermal
# cases are left to other tests: the thermal crawl's and lift's derivatives in every
# parameter are compared with central differences in tests/test_gradients.py (and
# took 38 s more here, 2026-12-18); the thermal planar case (67 parameters, three
# heated coils) takes minutes to compile and run here, and `caterjax check-grad --model
# planar` checks it (134 of 134 derivatives agree, docs/planar.md).
SUITE_CASES = [c for c in gradcheck.cases() if "thermal" not in c.name]


# Parameters a case's metric must depend on, beyond "most": the planar body's stroke
# spring, magnets, lift coil, its lever arm, the rotational damping, a phase duration
# and the gait's time scale
MUST_MATTER = {
    "planar instant": ("k_E_hot", "F_mag", "k_L_hot", "R_t", "b_r", "phase_1", "t_phase")
}


@pytest.mark.parametrize("case", SUITE_CASES, ids=lambda c: c.name)
def test_every_parameter_agrees(case):
    rows = gradcheck.check(case)
    assert [r["parameter"] for r in rows] == list(case.params.names())
    bad = [r for r in rows if not r["ok"]]
    assert not bad, bad
    # non-trivial: most parameters of the active physics have non-zero derivatives
    assert sum(abs(r["fd"]) > 0 for r in rows) >= 10
    fd = {r["parameter"]: r["fd"] for r in rows}
    small = {n: fd[n] for n in MUST_MATTER.get(case.name, ()) if abs(fd[n]) <= 1e-6}
    assert not small, small


def test_a_wrong_derivative_is_flagged():
    """Hide half of the metric from autodiff: AD then disagrees with differences."""
    case = gradcheck.cases()[2]  # lift instant

    def metric(traj):
        return case.metric(traj) + jax.lax.stop_gradient(traj.q[100, 0])  # phi(0.5 s)

    rows = gradcheck.check(dataclasses.replace(case, metric=metric))
    flagged = {r["parameter"] for r in rows if not r["ok"]}
    assert {"M_max", "I", "b_r"} <= flagged


def test_cli_prints_the_table_and_exits_0(tmp_path, capsys):
    status = main(
        ["check-grad", "--model", "lift", "--activation", "instant", "--out", str(tmp_path)]
    )
    out = capsys.readouterr().out
    assert status == 0
    assert "lift instant, d/dp of final angle (rad) + time to 60 deg (s)" in out
    assert "M_max" in out and "DISAGREE" not in out
    # a derivative the differences cannot confirm is marked, and counted
    assert "(below FD noise)" in out and "1 of them are below" in out
    doc = json.loads((tmp_path / "check_grad.json").read_text())
    assert doc["metrics"]["lift instant"].startswith("final angle (rad)")
    assert any(r["below_fd_noise"] for r in doc["lift instant"])
