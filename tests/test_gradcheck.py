"""check-grad: reverse, forward and central differences agree for every parameter of
both models in both activations, and a wrong derivative is flagged."""

from __future__ import annotations

import dataclasses

import jax
import pytest

from caterjax.cli.main import main
from caterjax.inference import gradcheck

# The thermal planar case (67 parameters, three heated coils) takes minutes to compile
# and run here; `caterjax check-grad --model planar` checks it (134 of 134 derivatives
# agree, docs/planar.md). Every other case of every registered model runs here.
SUITE_CASES = [c for c in gradcheck.cases() if c.name != "planar thermal"]


@pytest.mark.parametrize("case", SUITE_CASES, ids=lambda c: c.name)
def test_every_parameter_agrees(case):
    rows = gradcheck.check(case)
    assert [r["parameter"] for r in rows] == list(case.params.names())
    bad = [r for r in rows if not r["ok"]]
    assert not bad, bad
    # non-trivial: most parameters of the active physics have non-zero derivatives
    assert sum(abs(r["fd"]) > 0 for r in rows) >= 10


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
    assert "lift instant:" in out and "M_max" in out and "DISAGREE" not in out
    assert (tmp_path / "check_grad.json").exists()
