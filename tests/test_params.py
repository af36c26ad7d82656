"""Parameters: spec defaults, and bad input refused with InputError before compiling."""

from __future__ import annotations

import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import caterjax
from caterjax import CrawlModel, CrawlParams, InputError, LiftModel, LiftParams
from caterjax.solvers import integrate as integrator_module

NAN, INF = float("nan"), float("inf")


@pytest.fixture(autouse=True)
def no_compilation(monkeypatch):
    """Any call that reaches the compiled integrator fails: errors must come first."""

    def compiled(*args, **kwargs):
        raise AssertionError("simulate reached the compiled integrator")

    monkeypatch.setattr(integrator_module, "_integrate", compiled)


def raises_before_compiling(model, params, *fragments, t_end=1.0, **run):
    """simulate raises InputError whose message holds every fragment (literal text)."""
    with pytest.raises(InputError) as info:
        caterjax.simulate(model, params, t_end, **run)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    return message


# (model, params class, name, bad value, value as shown, allowed range as shown)
CRAWL, LIFT = CrawlModel(), LiftModel()
BAD_VALUES = [
    (CRAWL, CrawlParams, "m", 0.0, "0.0", "> 0"),
    (CRAWL, CrawlParams, "m", -0.2, "-0.2", "> 0"),
    (CRAWL, CrawlParams, "m", [0.2, -0.1], "-0.1", "> 0"),  # per-segment masses
    (CRAWL, CrawlParams, "m", [0.0, 0.2], "0.0", "> 0"),
    (LIFT, LiftParams, "m", 0.0, "0.0", "> 0"),
    (LIFT, LiftParams, "I", 0.0, "0.0", "> 0"),
    (LIFT, LiftParams, "I", -0.1, "-0.1", "> 0"),
    (CRAWL, CrawlParams, "w", 0.0, "0.0", "> 0"),
    (CRAWL, CrawlParams, "w", -0.02, "-0.02", "> 0"),
    (LIFT, LiftParams, "w", 0.0, "0.0", "> 0"),
    (CRAWL, CrawlParams, "w_T", 0.0, "0.0", "> 0"),
    (LIFT, LiftParams, "w_T", -2.5, "-2.5", "> 0"),
    (CRAWL, CrawlParams, "v_s", 0.0, "0.0", "> 0"),
    (CRAWL, CrawlParams, "v_s", -1e-3, "-0.001", "> 0"),
    (LIFT, LiftParams, "phi_s", 0.0, "0.0", "> 0"),
    (LIFT, LiftParams, "phi_s", -1e-3, "-0.001", "> 0"),
    (CRAWL, CrawlParams, "t_phase", 0.0, "0.0", "> 0"),
    (CRAWL, CrawlParams, "t_phase", -1.0, "-1.0", "> 0"),
    (LIFT, LiftParams, "t_heat", 0.0, "0.0", "> 0"),
    (CRAWL, CrawlParams, "mu_off", -0.1, "-0.1", ">= 0"),
    (CRAWL, CrawlParams, "k_E_hot", -10.0, "-10.0", ">= 0"),
    (CRAWL, CrawlParams, "delta_E", -0.1, "-0.1", ">= 0"),
    (CRAWL, CrawlParams, "delta_C", 0.1, "0.1", "<= 0"),
    (LIFT, LiftParams, "M_mag", -1.0, "-1.0", ">= 0"),
    (CRAWL, CrawlParams, "E_d", 0.0, "0.0", "> 0"),
    (LIFT, LiftParams, "L_n_c", -21.0, "-21.0", "> 0"),
    # NaN and inf, in every kind of range, including "any finite value".
    (CRAWL, CrawlParams, "b", NAN, "nan", ">= 0"),
    (CRAWL, CrawlParams, "m", NAN, "nan", "> 0"),
    (CRAWL, CrawlParams, "m", [0.2, NAN], "nan", "> 0"),
    (LIFT, LiftParams, "M_max", NAN, "nan", ">= 0"),
    (CRAWL, CrawlParams, "delta_C", NAN, "nan", "<= 0"),
    (CRAWL, CrawlParams, "k_E_hot", INF, "inf", ">= 0"),
    (LIFT, LiftParams, "R", INF, "inf", "> 0"),
    (CRAWL, CrawlParams, "delta_C", -INF, "-inf", "<= 0"),
    (CRAWL, CrawlParams, "T_amb", -INF, "-inf", "finite"),
    (LIFT, LiftParams, "L_T_tr", NAN, "nan", "finite"),
    (CRAWL, CrawlParams, "G_A", INF, "inf", "> 0"),
]


@pytest.mark.parametrize(
    ("model", "cls", "name", "value", "shown", "allowed"),
    BAD_VALUES,
    ids=[f"{c.__name__}-{n}={v}" for _, c, n, v, _, _ in BAD_VALUES],
)
def test_bad_parameter_values_name_parameter_value_and_range(
    model, cls, name, value, shown, allowed
):
    params = cls().replace(
        **{name: np.asarray(value) if isinstance(value, list) else value}
    )
    message = raises_before_compiling(model, params, f"{name} = {shown}", allowed)
    assert message.startswith(name), message


@pytest.mark.parametrize("activation", ["instant", "thermal"])
def test_thermal_parameters_are_checked_in_both_modes(activation):
    raises_before_compiling(
        CrawlModel(activation=activation), CrawlParams(rho=-1.0), "rho = -1.0", "> 0"
    )


# Run settings: (keyword arguments of simulate, fragments of the message).
BAD_RUNS = [
    (dict(dt=0.0), ("dt = 0.0", "> 0")),
    (dict(dt=-5e-3), ("dt = -0.005", "> 0")),
    (dict(dt=NAN), ("dt = nan", "finite")),
    (dict(dt=INF), ("dt = inf", "finite")),
    (dict(t_end=0.0), ("t_end = 0.0", "> 0")),
    (dict(t_end=-1.0), ("t_end = -1.0", "> 0")),
    (dict(t_end=NAN), ("t_end = nan", "finite")),
    (dict(t_end=INF), ("t_end = inf", "finite")),
    (dict(t_end=1.0, dt=2.0), ("dt = 2.0", "<= t_end")),
    (dict(save_every=0), ("save_every = 0", ">= 1")),
    (dict(save_every=2.5), ("save_every = 2.5", "integer")),
    # text and booleans are no numbers, though float() takes them (ran until 2026-12-25)
    (dict(t_end="6"), ("t_end = '6'", "must be a number")),
    (dict(dt="1e-3"), ("dt = '1e-3'", "must be a number")),
    (dict(t_end=True), ("t_end = True", "must be a number")),
]


@pytest.mark.parametrize(("run", "fragments"), BAD_RUNS)
@pytest.mark.parametrize("model", [CRAWL, LIFT], ids=["crawl", "lift"])
def test_bad_run_settings_raise_before_compiling(model, run, fragments):
    run = dict(run)
    t_end = run.pop("t_end", 1.0)
    raises_before_compiling(model, model.params_type(), *fragments, t_end=t_end, **run)


@pytest.mark.parametrize(
    ("model", "m", "shape", "allowed"),
    [
        (CrawlModel(n_segments=2), [0.2, 0.2, 0.2], "(3,)", "(2,)"),
        (CrawlModel(n_segments=3), [0.2, 0.2], "(2,)", "(3,)"),
        (CrawlModel(n_segments=2), [[0.2, 0.2]], "(1, 2)", "(2,)"),
        (LiftModel(), [0.2, 0.2], "(2,)", "(1,)"),
    ],
)
def test_masses_of_the_wrong_shape_are_refused(model, m, shape, allowed):
    params = model.params_type().replace(m=np.asarray(m))
    raises_before_compiling(model, params, "m has shape " + shape, allowed)


@pytest.mark.parametrize(
    ("model", "changes", "fragments"),
    [
        (CRAWL, dict(E_D_o=2e-3), ("E_D_o = 0.002", "E_d = 0.002")),  # equal
        (CRAWL, dict(C_D_o=0.5e-3), ("C_D_o = 0.0005", "C_d = 0.00075")),  # smaller
        (LIFT, dict(L_d=7e-3), ("L_D_o = 0.0065", "L_d = 0.007")),
    ],
)
def test_outer_coil_diameter_must_exceed_wire_diameter(model, changes, fragments):
    params = model.params_type().replace(**changes)
    raises_before_compiling(model, params, *fragments, "must exceed")


@pytest.mark.parametrize(
    ("changes", "fragments"),
    [  # per-design arrays (a sweep's or an optimisation's values): the first failing
        # design is named, not the largest values (until 2026-12-24: E_D_o = 0.03 m)
        (dict(E_D_o=np.array([1e-3, 3e-2])), ("E_D_o = 0.001 m", "E_d = 0.002 m")),
        (
            dict(E_D_o=np.array([3e-2, 3e-3]), E_d=np.array([1e-3, 4e-3])),
            ("E_D_o = 0.003 m", "E_d = 0.004 m"),
        ),
    ],
)
def test_coil_relation_names_a_failing_design(changes, fragments):
    with pytest.raises(InputError, match="must exceed") as info:
        CrawlParams().replace(**changes).check()
    for fragment in fragments:
        assert fragment in str(info.value)


def test_params_of_the_other_model_are_refused():
    raises_before_compiling(CRAWL, LiftParams(), "LiftParams", "CrawlParams")
    raises_before_compiling(LIFT, CrawlParams(), "CrawlParams", "LiftParams")


@pytest.mark.parametrize(
    ("make", "typo", "suggestion"),
    [
        (CrawlParams, "k_E_hott", "k_E_hot"),
        (CrawlParams, "delta_e", "delta_E"),
        (CrawlParams, "mu_of", "mu_off"),
        (CrawlParams, "E_Do", "E_D_o"),
        (LiftParams, "Mmax", "M_max"),
        (LiftParams, "t_heta", "t_heat"),
        (LiftParams, "L_Ttr", "L_T_tr"),
    ],
)
def test_unknown_names_in_replace_suggest_the_closest(make, typo, suggestion):
    with pytest.raises(InputError) as info:
        make().replace(**{typo: 1.0})
    message = str(info.value)
    assert repr(typo) in message and f"did you mean {suggestion!r}" in message, message


def test_unknown_name_without_a_close_match_is_still_named():
    with pytest.raises(InputError, match="'zzzzzz'") as info:
        CrawlParams().replace(zzzzzz=1.0)
    assert "did you mean" not in str(info.value)
    with pytest.raises(InputError, match="did you mean 'M_max'"):
        caterjax.lift_params(M_mx=1.0)


# "8", True: float() takes them, and until 2026-12-25 a run did (k = "8" ran as 8 N/m)
@pytest.mark.parametrize("value", ["abc", None, "8", True, np.array([True, True])])
def test_non_numeric_parameter_values_raise_input_error(value):
    # errors.py: InputError is "the one exception type caterjax raises for bad input".
    raises_before_compiling(CRAWL, CrawlParams().replace(m=value), "m")


def test_activation_name_is_checked_with_a_suggestion():
    with pytest.raises(InputError, match="did you mean 'thermal'"):
        CrawlModel(activation="thermall")
    with pytest.raises(InputError, match="did you mean 'instant'"):
        LiftModel(activation="instnt")


# docs/model.md, tables of defaults.
SPEC_CRAWL = dict(
    m=0.2, mu_off=0.1, mu_on=1.0, k_E_cold=0.1, k_C_cold=0.1, b=0.001, t_phase=1.0,
    w=0.02, v_s=1e-3, k_E_hot=10.0, k_C_hot=10.0, delta_E=0.10, delta_C=0.0,
    E_d=2e-3, E_D_o=11.5e-3, E_n_c=5.0, E_T_tr=90.0,
    C_d=0.75e-3, C_D_o=6.5e-3, C_n_c=21.0, C_T_tr=65.0,
    e_max=0.50, e_min=-0.20, k_s=1e3, s_s=1e-3, c_s=20.0,
)  # fmt: skip
SPEC_LIFT = dict(
    m=0.2, R=0.77, b_r=0.033, I=0.2 * 0.77**2, M_max=1.9, k_f=1e3, phi_s=1e-3, c_f=20.0,
    M_mag=0.0, t_heat=10.0, w=0.02,
    L_d=0.75e-3, L_D_o=6.5e-3, L_n_c=21.0, L_T_tr=65.0,
)  # fmt: skip
SPEC_THERMAL = dict(
    V=9.0, R_s=1.5, rho=6450.0, c_p=460.0, L_lat=12e3, rho_e=0.8e-6, h_c=20.0,
    T_amb=20.0, w_T=2.5, G_M=7.5e9, G_A=20e9,
)  # fmt: skip


@pytest.mark.parametrize(
    ("cls", "spec"),
    [
        (CrawlParams, {**SPEC_CRAWL, **SPEC_THERMAL}),
        (LiftParams, {**SPEC_LIFT, **SPEC_THERMAL}),
    ],
)
def test_defaults_are_the_spec_tables(cls, spec):
    params = cls()
    assert set(params.names()) == set(spec), set(params.names()) ^ set(spec)
    for name, value in spec.items():
        assert math.isclose(float(getattr(params, name)), value, rel_tol=1e-12), name
    assert math.isclose(LiftParams().I, 0.11858, rel_tol=1e-4)  # the spec's m R^2


def test_every_parameter_documents_unit_and_range():
    for cls in (CrawlParams, LiftParams):
        for name in cls.names():
            info = cls.info(name)
            assert info["allowed"] in ("> 0", ">= 0", "<= 0", "< 0", "finite"), name
            assert "unit" in info and info["doc"], name


def test_lift_params_keeps_I_equal_to_m_R_squared():
    assert math.isclose(caterjax.lift_params(m=0.3).I, 0.3 * 0.77**2, rel_tol=1e-14)
    assert math.isclose(caterjax.lift_params(R=0.5).I, 0.2 * 0.25, rel_tol=1e-14)
    assert caterjax.lift_params(m=0.3, I=0.05).I == 0.05


def test_presets():
    params, activation = caterjax.preset("crawl", "paper")
    assert activation == "instant" and params == CrawlParams()
    params, activation = caterjax.preset("crawl", "prototype")
    assert activation == "thermal"
    assert params.delta_E == 0.010 and params.delta_C == -0.010  # Table 1 strokes
    assert params.replace(delta_E=0.1, delta_C=0.0) == CrawlParams()
    params, activation = caterjax.preset("lift", "prototype")
    assert activation == "thermal" and params == LiftParams()
    with pytest.raises(InputError, match=re.escape("did you mean 'paper'")):
        caterjax.preset("crawl", "papr")
    with pytest.raises(InputError, match="model = 'swim'"):
        caterjax.preset("swim")


def test_info_of_an_unknown_name_and_settings_out_of_range_are_input_errors():
    with pytest.raises(
        InputError, match="unknown parameter 'k_hot' for CrawlParams \\(did you mean"
    ):
        CrawlParams.info("k_hot")
    for bad, match in (
        ({"starts": 0}, "Settings.starts = 0 is not allowed: an integer >= 1"),
        ({"max_iter": 2.5}, "Settings.max_iter = 2.5"),
        ({"optimizer": "bfgs"}, "Settings.optimizer = 'bfgs'"),
    ):
        with pytest.raises(InputError, match=match):
            caterjax.Settings(**bad)


def test_a_traced_per_segment_value_of_the_wrong_shape_is_refused():
    """Found 2026-12-24 (an API pass): under jit or vmap, m with 3 values for 2
    segments passed the check (traced) and failed deep inside the run ('div got
    incompatible shapes for broadcasting'); its shape is known when traced."""
    model = CrawlModel()

    def run(m):
        return caterjax.simulate(model, CrawlParams(m=m), 0.1).ok

    match = r"^m has shape \(3,\); allowed: a scalar or one value per segment, shape \(2"
    with pytest.raises(InputError, match=match):
        jax.jit(run)(jnp.ones(3))
    with pytest.raises(InputError, match=match):
        jax.vmap(run)(jnp.ones((4, 3)))
    CrawlParams(m=jnp.ones(2)).check(2)  # one value per segment passes


def test_a_list_given_to_the_constructor_is_one_array_leaf_as_with_replace():
    """Found 2026-12-24 (an API pass): CrawlParams(m=[0.2, 0.3]) kept the list, a
    pytree of two leaves, and simulate failed deep inside the run ('unsupported operand
    type(s) for /: ... and 'list''); .replace(m=[0.2, 0.3]) made it one array."""
    given = CrawlParams(m=[0.2, 0.3])
    replaced = CrawlParams().replace(m=[0.2, 0.3])
    assert isinstance(given.m, np.ndarray) and given.m.shape == (2,)
    assert jax.tree.structure(given) == jax.tree.structure(replaced)
    assert len(jax.tree.leaves(given)) == len(CrawlParams.names())
    assert LiftParams(m=(0.2,)).m.shape == (1,)
    with pytest.raises(InputError, match="^m = array"):
        CrawlParams(m=["a", "b"]).check(2)
