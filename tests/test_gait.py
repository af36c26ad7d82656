"""Gait tables and their smoothed signals (docs/model.md, "Gait")."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import caterjax
from caterjax import Gait, InputError, wave_gait
from caterjax.models.smoothing import box


def spec_wave_tables(n):
    """The spec's wave gait written out in its own 1-based words.

    Phase K = 1..n: exactly segment K is free (all other magnets on); link K-1's
    contractor and link K's expander are heated, where those links (1..n-1) exist.
    """
    magnets = [[0 if seg == K else 1 for seg in range(1, n + 1)] for K in range(1, n + 1)]
    expanders = [[1 if link == K else 0 for link in range(1, n)] for K in range(1, n + 1)]
    contractors = [
        [1 if link == K - 1 else 0 for link in range(1, n)] for K in range(1, n + 1)
    ]
    return magnets, expanders, contractors


@pytest.mark.parametrize("n", [2, 3, 4])
def test_wave_gait_tables_match_spec(n):
    gait = wave_gait(n)
    magnets, expanders, contractors = spec_wave_tables(n)
    assert gait.n_segments == n and gait.n_phases == n
    assert gait.durations == (1.0,) * n  # n phases of one t_phase each
    np.testing.assert_array_equal(np.array(gait.magnets), magnets)
    np.testing.assert_array_equal(np.array(gait.expanders), expanders)
    np.testing.assert_array_equal(np.array(gait.contractors), contractors)


def test_two_segment_wave_gait_is_the_papers_cycle():
    gait = wave_gait(2)
    # Phase A: segment 2 anchored, expander heated (segment 1 moves forward).
    assert gait.magnets[0] == (0, 1) and gait.expanders[0] == (1,)
    assert gait.contractors[0] == (0,)
    # Phase B: segment 1 anchored, contractor heated (segment 2 follows).
    assert gait.magnets[1] == (1, 0) and gait.contractors[1] == (1,)
    assert gait.expanders[1] == (0,)


def test_default_crawl_model_uses_the_wave_gait():
    for n in (2, 3, 4):
        assert caterjax.CrawlModel(n_segments=n).gait == wave_gait(n)


@pytest.mark.parametrize("n", [2, 3, 4, 5, 12])  # 5 and 12: one product (MAX_SUMMED)
@pytest.mark.parametrize("t_phase", [1.0, 0.5])
def test_wave_gait_signals_mid_phase_equal_the_table_rows(n, t_phase):
    gait, w = wave_gait(n), 0.02
    t = (np.arange(2 * n) + 0.5) * t_phase  # middle of every phase, two periods
    magnets, heat_E, heat_C = (np.asarray(s) for s in gait.signals(t, t_phase, w))
    assert magnets.shape == (2 * n, n) and heat_E.shape == heat_C.shape == (2 * n, n - 1)
    expected = spec_wave_tables(n)
    # Each channel sums at most n windows, each within 4 exp(-d/w) of its 0/1 value
    # (test_smoothing), d = t_phase / 2 from the nearest edge.
    tol = 4 * n * np.exp(-0.5 * t_phase / w)
    for got, table in zip((magnets, heat_E, heat_C), expected, strict=True):
        np.testing.assert_allclose(got, np.tile(table, (2, 1)), rtol=0, atol=tol)


def test_adjacent_phase_windows_merge_into_one_window():
    # box telescopes: [a, b) + [b, c) = [a, c) to rounding, for any width.
    t = jnp.linspace(-1.0, 9.0, 2001)
    for w in (0.3, 0.02, 1e-3):
        merged = box(t, 0.5, 1.0, 4.5, w) + box(t, 1.0, 3.0, 4.5, w)
        np.testing.assert_allclose(merged, box(t, 0.5, 3.0, 4.5, w), rtol=0, atol=1e-14)


def test_gait_signal_of_adjacent_on_phases_is_one_window():
    durations = [1.0, 2.0, 1.5]  # period 4.5 t_phase
    gait = Gait.from_tables(
        durations,
        magnets=[[1, 0], [1, 0], [0, 1]],  # segment 1 on in phases 1-2, segment 2 in 3
        expanders=[[0], [1], [1]],  # on in phases 2-3, up to the period's end
        contractors=[[1], [0], [1]],  # on in the last and first phase: across the wrap
    )
    t_phase, w = 0.8, 0.02
    period = 4.5 * t_phase
    t = jnp.linspace(-period, 3 * period, 3001)
    magnets, heat_E, heat_C = gait.signals(t, t_phase, w)
    # 1e-14: one window computed as a sum of two differs only by rounding.
    atol = 1e-14
    np.testing.assert_allclose(
        magnets[:, 0], box(t, 0.0, 3.0 * t_phase, period, w), atol=atol
    )
    np.testing.assert_allclose(
        magnets[:, 1], box(t, 3.0 * t_phase, period, period, w), atol=atol
    )
    np.testing.assert_allclose(
        heat_E[:, 0], box(t, 1.0 * t_phase, period, period, w), atol=atol
    )
    # Across the wrap: the window [P - 1.5 t_phase, P + t_phase) is [0, 2.5 t_phase)
    # shifted by 1.5 t_phase.
    shift = 1.5 * t_phase
    np.testing.assert_allclose(
        heat_C[:, 0], box(t + shift, 0.0, 2.5 * t_phase, period, w), atol=atol
    )


def test_gait_signals_scale_with_t_phase():
    gait = wave_gait(3)
    t = jnp.linspace(0.0, 6.0, 301)
    a = gait.signals(t, 1.0, 0.02)
    b = gait.signals(2.0 * t, 2.0, 0.04)  # time, phase and width all scaled by 2
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-13)


GOOD = dict(
    durations=[1.0, 1.0],
    magnets=[[0, 1], [1, 0]],
    expanders=[[1], [0]],
    contractors=[[0], [1]],
)

BAD_TABLES = [
    # (changes, field named in the message, bad value shown in the message)
    (dict(magnets=[[0, 1], [1, 0], [1, 1]]), "magnets", "(3, 2)"),
    (dict(magnets=[0, 1]), "magnets", "(2,)"),
    (dict(expanders=[[1, 0], [0, 1]]), "expanders", "(2, 2)"),
    (dict(contractors=[0, 1]), "contractors", "(2,)"),
    (dict(durations=[1.0, 1.0, 1.0]), "magnets", "(2, 2)"),
    (dict(durations=[[1.0, 1.0]]), "durations", "(1, 2)"),
    (dict(durations=[]), "durations", "(0,)"),
    (dict(magnets=[[0, 0.5], [1, 0]]), "magnets", "0.5"),
    (dict(magnets=[[0, 1], [1, -1]]), "magnets", "-1"),
    (dict(expanders=[[2], [0]]), "expanders", "2"),
    (dict(contractors=[[0], [0.3]]), "contractors", "0.3"),
    (dict(durations=[1.0, 0.0]), "durations", "0.0"),
    (dict(durations=[1.0, -0.5]), "durations", "-0.5"),
    (dict(durations=[1.0, float("nan")]), "durations", "nan"),
    (dict(durations=[float("inf"), 1.0]), "durations", "inf"),
    # n_segments < 2: a one-column magnets table.
    (
        dict(magnets=[[0], [1]], expanders=[[], []], contractors=[[], []]),
        "magnets",
        "(2, 1)",
    ),
]


@pytest.mark.parametrize(("changes", "field", "shown"), BAD_TABLES)
def test_bad_gait_tables_raise_input_error_naming_field_and_value(changes, field, shown):
    tables = {**GOOD, **changes}
    with pytest.raises(InputError) as info:
        Gait.from_tables(**tables)
    message = str(info.value)
    assert field in message and shown in message, message


@pytest.mark.parametrize(("changes", "field", "shown"), BAD_TABLES)
def test_the_gait_constructor_checks_its_tables_as_from_tables_does(changes, field, shown):
    """Found 2026-12-25 (an API pass): Gait(...) itself took a magnet entry 2 or a
    duration -1 unchecked (only from_tables checked them)."""
    with pytest.raises(InputError) as info:
        Gait(**{**GOOD, **changes})
    message = str(info.value)
    assert field in message and shown in message, message


def test_a_gait_of_lists_or_numpy_arrays_runs_as_its_tuples_do():
    """Found 2026-12-25 (an API pass): Gait(durations=[1.0, 1.0], magnets=[[0, 1], ...])
    or of numpy arrays failed deep in simulate: "Non-hashable static arguments are not
    supported"; Gait stores its tables as tuples."""
    lists = Gait(**GOOD)
    arrays = Gait(**{k: np.asarray(v) for k, v in GOOD.items()})
    assert lists == arrays == wave_gait(2) and hash(lists) == hash(wave_gait(2))
    run = caterjax.simulate(caterjax.CrawlModel(gait=arrays), caterjax.CrawlParams(), 0.2)
    assert bool(run.ok)


def test_good_table_is_accepted():
    gait = Gait.from_tables(**GOOD)
    assert gait == wave_gait(2)


@pytest.mark.parametrize("n", [1, 0, -3, 2.5])
def test_bad_n_segments_raise_input_error(n):
    with pytest.raises(InputError, match=rf"n_segments = {n!r}.*>= 2"):
        wave_gait(n)
    with pytest.raises(InputError, match="n_segments"):
        caterjax.CrawlModel(n_segments=n)


@pytest.mark.parametrize("n", ["two", "3", None])
def test_non_numeric_n_segments_raise_input_error(n):
    # errors.py: InputError is "the one exception type caterjax raises for bad input".
    with pytest.raises(InputError, match="n_segments"):
        wave_gait(n)


def test_gait_for_the_wrong_number_of_segments_is_refused():
    with pytest.raises(InputError, match=r"gait is for 2 segments.*n_segments = 3"):
        caterjax.CrawlModel(n_segments=3, gait=wave_gait(2))


def test_a_huge_chain_is_refused_before_anything_is_built():
    # 1e5 segments would need n^2 gait tables and state: one clear line instead
    with pytest.raises(InputError, match=r"n_segments = 100000 is not allowed.*<= 1000"):
        caterjax.CrawlModel(n_segments=100000)


def test_a_large_gait_is_one_product_the_sums_give_to_rounding(monkeypatch):
    """Above MAX_SUMMED selections a table is applied as one matrix product: traced as
    sums, a 100-segment wave gait made 280,000 operations (70 s of tracing). Both
    forms give the same signals to rounding."""
    import importlib

    import jax

    gait_module = importlib.import_module("caterjax.models.gait")

    gait, t = wave_gait(6), np.linspace(0.0, 12.0, 97)
    product = [np.asarray(s) for s in gait.signals(t, 1.0, 0.02)]
    monkeypatch.setattr(gait_module, "MAX_SUMMED", 10**9)
    summed = [np.asarray(s) for s in gait.signals(t, 1.0, 0.02)]
    for a, b in zip(product, summed, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-14)
    monkeypatch.undo()
    large = jax.make_jaxpr(lambda t: wave_gait(100).signals(t, 1.0, 0.02))(0.5)
    assert len(large.eqns) < 200, len(large.eqns)


@pytest.mark.parametrize("t_phase", [1e-3, 0.01, 0.02, 0.05])
def test_a_channel_on_in_every_phase_is_on_however_short_the_period(t_phase):
    """Found 2026-12-25: with a whole period of a few signal widths w (20 ms) or less,
    a magnet on in every phase was driven at 0.89 (P = 2w) down to 0.04 (P = w/20):
    the boxes' three images left out the rest of the sum. Now it is 1, and the others
    stay within [0, 1]."""
    gait = Gait.from_tables([1.0, 2.0], [[1, 0], [1, 1]], [[1], [0]], [[0], [1]])
    t = jnp.linspace(0.0, 10 * t_phase, 1001)
    magnets, expanders, contractors = gait.signals(t, t_phase, 0.02)
    np.testing.assert_allclose(magnets[:, 0], 1.0, rtol=0, atol=1e-12)
    for signal in (magnets[:, 1], expanders, contractors):
        assert float(jnp.min(signal)) >= -1e-12 and float(jnp.max(signal)) <= 1 + 1e-12
    np.testing.assert_allclose(expanders + contractors, 1.0, rtol=0, atol=1e-12)
