"""A model registered from outside the library: fitted and swept through the public API.

The damped oscillator m x'' = -k x - c x' with x(0) = x0 is the protocol's smallest
model: its trajectory is known in closed form, so the fit must recover k and the sweep
must match the analytic frequency. Nothing in caterjax/ is touched.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np
import pytest

import caterjax as cj
from caterjax.models.parameters import NONNEG, POSITIVE, ParamSet, param, parameters
from caterjax.models.protocol import Line, MetricInfo, Panel
from caterjax.models.state import State


@parameters
class OscParams(ParamSet):
    k: float = param(4.0, "N/m", POSITIVE, "stiffness")
    c: float = param(0.1, "N s/m", NONNEG, "damping")
    m: float = param(1.0, "kg", POSITIVE, "mass")
    x0: float = param(1.0, "m", POSITIVE, "initial displacement")


@dataclasses.dataclass(frozen=True)
class Oscillator(cj.Model):
    activation: str = "instant"
    name = "toy_oscillator"
    params_type = OscParams
    default_dt = 1e-3
    default_objective = "x_end"
    n_segments = 1
    n_T = 0

    @classmethod
    def presets(cls):
        return {"default": (OscParams(), "instant")}

    @classmethod
    def column_units(cls):
        return {"x": "m", "u": "m/s"}

    def columns(self):
        return {"q": ["x"], "v": ["u"], "T": []}

    def initial_state(self, params, dtype, batch=()):
        zero = jnp.zeros((1, *batch), dtype)
        return State(zero + params.x0, zero, jnp.zeros((0, *batch), dtype))

    def explicit_rates(self, t, state, params):
        return -params.k * state.q / params.m, state.T

    def implicit_accel(self, t, q, v, params):
        return -params.c * v / params.m

    def implicit_solve(self, t, q, v_hat, h, params):
        return v_hat / (1 + h * params.c / params.m)

    def observe(self, t, state, params):
        return {}

    def metric_info(self):
        return {"x_end": MetricInfo("m", "final displacement")}

    def metrics(self, params, traj):
        x_end = traj.q[-1, 0]
        ok = jnp.isfinite(x_end)
        return {"x_end": x_end}, {"finite": ok, "ok": ok}

    def summary(self, params, traj):
        return {"x_end": float(traj.q[-1, 0])}

    def headline(self, summary):
        return f"x(t_end) = {summary['x_end']:.4f} m"

    def panels(self, params, traj):
        return [Panel("oscillator", "x (m)", (Line("x", np.asarray(traj.q[:, 0])),))]


def exact(k, c, m, x0, t):
    """Underdamped free oscillation from rest at x0."""
    zeta_w = c / (2 * m)
    wd = math.sqrt(k / m - zeta_w**2)
    return x0 * np.exp(-zeta_w * t) * (np.cos(wd * t) + zeta_w / wd * np.sin(wd * t))


@pytest.fixture
def registered():
    cj.register(Oscillator)
    yield Oscillator
    cj.models.unregister(Oscillator.name)


def test_a_registered_model_is_fitted_through_the_public_api(registered):
    truth = OscParams(k=6.0)
    t = np.linspace(0.0, 3.0, 61)
    data = exact(6.0, 0.1, 1.0, 1.0, t)
    exp = cj.Experiment("osc", Oscillator(), OscParams(), t_end=3.0)
    trace = cj.TraceMeasurement("osc", "x", t, data, np.full_like(t, 1e-3), "x")
    problem = cj.Problem((exp,), (trace,), (cj.FreeParameter("k", 3.0, 0.5, 20.0),))
    result = cj.identify(problem, cj.Settings(starts=2, profile=False))
    # the ARS(2,2,2) error at dt = 1e-3 s is ~1e-6 m, far below sigma = 1e-3 m
    assert result.params["k"] == pytest.approx(truth.k, rel=1e-4)
    assert result.converged


def test_a_registered_model_is_swept_and_found_by_name(registered):
    model, params = cj.models.build("toy_oscillator", values={"c": 0.0})
    assert isinstance(model, Oscillator) and params.c == 0.0
    spec = cj.parse_spec(
        {
            "sweep": {"model": "toy_oscillator", "t_end": 1.0},
            "vary": {"k": {"values": [1.0, 4.0, 9.0]}},
        }
    )
    table = cj.run_sweep(spec).table
    expected = [exact(k, 0.1, 1.0, 1.0, np.array(1.0)) for k in (1.0, 4.0, 9.0)]
    np.testing.assert_allclose(table["x_end"], expected, atol=1e-5)
    assert list(table["ok"]) == [1, 1, 1]


@dataclasses.dataclass(frozen=True)
class NotedOscillator(Oscillator):
    """The oscillator with a run note and no batch_notes of its own."""

    def run_notes(self, params, t_end):
        return [f"k = {float(params.k):g} N/m is stiff"] if params.k > 5.0 else []


def test_the_protocols_batch_notes_count_a_models_run_notes():
    """Model.batch_notes, the designs each note applies to: nothing for a model without
    notes (the base class's run_notes), else run_notes design by design, equal texts
    merged (the one design of scalar parameters included)."""
    k = np.array([1.0, 9.0, 4.0, 9.0, 16.0])
    assert Oscillator().batch_notes(OscParams(k=k), 1.0) == []
    notes = NotedOscillator().batch_notes(OscParams(k=k, c=0.2), 1.0)
    assert [n for n, _ in notes] == ["k = 9 N/m is stiff", "k = 16 N/m is stiff"]
    assert [m.tolist() for _, m in notes] == [
        [False, True, False, True, False],
        [False, False, False, False, True],
    ]
    one = NotedOscillator().batch_notes(OscParams(k=9.0), 1.0)
    assert [(n, m.tolist()) for n, m in one] == [("k = 9 N/m is stiff", [True])]


def test_caterjax_models_is_the_models_subpackage_with_the_registry_look_ups():
    """Found 2026-12-24 (an API pass): `caterjax.models` was the registry module, which
    hid the subpackage: the documented `caterjax.models.thermal.coil` and
    `caterjax.models.parameters.param` were AttributeErrors and
    `import caterjax.models.thermal as thermal` an ImportError."""
    import importlib

    assert cj.models is importlib.import_module("caterjax.models")
    assert cj.models.parameters.param is param
    assert callable(cj.models.thermal.coil) and cj.models.Model is cj.Model
    assert cj.models.get("planar") is cj.PlanarModel
    assert cj.models.names()[:3] == ("crawl", "lift", "planar")
    model, params = cj.models.build("crawl", options={"n_segments": 3})
    assert model.n_segments == 3 and isinstance(params, cj.CrawlParams)


def test_a_second_class_under_a_registered_name_is_refused(registered):
    """Found 2026-12-24 (an API pass): registering a subclass of CrawlModel that kept
    the name "crawl" silently replaced the built-in crawl model for every command,
    recipe and spec."""

    @dataclasses.dataclass(frozen=True)
    class MyCrawl(cj.CrawlModel):
        pass

    with pytest.raises(cj.InputError, match="^model name 'crawl' is registered already"):
        cj.register(MyCrawl)
    assert cj.models.get("crawl") is cj.CrawlModel
    assert cj.register(Oscillator) is Oscillator  # the same class again: no change
