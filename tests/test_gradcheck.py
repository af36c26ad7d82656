"""check-grad: reverse, forward and central differences agree for every parameter of
each registered model, and a wrong derivative is flagged."""

from __future__ import annotations

import dataclasses
import json

import jax
import pytest

from caterjax.cli.main import main
from caterjax.inference import gradcheck
from caterjax.models import registry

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


def test_the_step_is_relative_to_a_tiny_parameter(monkeypatch):
    """rho_e is 8e-7 Ohm m: a step floored at 1e-3 in SI units (1e-9, 1.25e-3 of rho_e,
    the rule before) flagged its right derivative in the thermal crawl with a 0.1 Ohm
    supply; the step relative to rho_e (8e-13) confirms it."""
    case = next(c for c in gradcheck.cases() if c.name == "crawl thermal")
    case = dataclasses.replace(case, params=case.params.replace(R_s=0.1))
    assert gradcheck.scale(case.params, "rho_e") == 0.8e-6
    [row] = gradcheck.check(case, names=("rho_e",))
    # measured: reverse and forward -2.5647e5, differences to 1.5e-8 of them
    assert row["ok"] and not row["below_fd_noise"] and row["rel_ad_fd"] < 1e-6, row
    assert row["reverse"] == pytest.approx(-2.5647e5, rel=1e-4)

    def old_floor(params, name):
        return max(abs(float(getattr(params, name))), 1e-3)

    monkeypatch.setattr(gradcheck, "scale", old_floor)
    [old] = gradcheck.check(case, names=("rho_e",))
    assert not old["ok"] and old["rel_ad_fd"] > 1e-2, old  # measured -2.6142e5: 1.9 %


def test_a_parameter_at_0_steps_by_its_declared_scale():
    """Every registered model's parameters have a scale (|default| or, where the
    default is 0, a declared one), so a check at a value of 0 has a step in the
    parameter's own units."""
    for model in registry.names():
        params = registry.get(model).params_type()
        for name in params.names():
            zero = params.replace(**{name: 0.0})
            info = type(params).info(name)
            assert gradcheck.scale(zero, name) == (info["scale"] or 0) > 0, (model, name)
    lift = registry.get("lift").params_type()
    assert gradcheck.scale(lift, "M_mag") == 0.1  # default 0: the declared N m
    assert gradcheck.scale(lift.replace(b_r=0.0), "b_r") == 0.033  # its default's


def test_cli_prints_the_table_and_exits_0(tmp_path, capsys):
    status = main(
        ["check-grad", "--model", "lift", "--activation", "instant", "--out", str(tmp_path)]
    )
    out, err = capsys.readouterr()
    assert status == 0
    assert err.splitlines() == ["check-grad: case 1/1: lift instant ..."]  # progress
    assert "lift instant, d/dp of final angle (rad) + time to 60 deg (s)" in out
    assert "M_max" in out and "DISAGREE" not in out
    # a derivative the differences cannot confirm is marked, and counted
    # ("1 of them are below ... cannot confirm them" until 2026-12-25)
    assert "(below FD noise)" in out
    assert out.rstrip().endswith(
        "; 1 of them is below the central differences' rounding noise, where reverse"
        " and forward agree and the differences cannot confirm it"
    )
    doc = json.loads((tmp_path / "check_grad.json").read_text())
    assert doc["metrics"]["lift instant"].startswith("final angle (rad)")
    assert any(r["below_fd_noise"] for r in doc["lift instant"])
