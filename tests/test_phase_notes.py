"""models.phase_notes: the peak of a short phase and the phases that get a note."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import expit

from caterjax.models.phase_notes import (
    SHORT_PHASE_PEAK,
    SHORT_PHASE_WIDTHS,
    periodic_peak,
    phase_peak,
    short_phase_note,
    short_played,
    span,
)
from caterjax.models.smoothing import phase_windows


@pytest.mark.parametrize("d_over_w", [0.1, 1.0, 2 * math.log(3), 5.0, 12.0])
def test_the_peak_is_the_largest_value_of_a_phases_window(d_over_w):
    """tanh(d / 4w) against the window sig(t/w) - sig((t - d)/w) maximised on a grid
    of 200,001 points over [-10 w, d + 10 w] (spacing < 1e-4 w: the maximum is flat
    there, so the grid's error is below 1e-9)."""
    w, d = 0.02, d_over_w * 0.02
    t = np.linspace(-10 * w, d + 10 * w, 200_001)
    window = expit(t / w) - expit((t - d) / w)
    assert math.isclose(phase_peak(d, w), window.max(), rel_tol=1e-9)


@pytest.mark.parametrize(
    "widths", [[1.0, 1.0], [0.05, 0.05, 0.05], [2.0, 0.5, 3.0], [5.9] * 4]
)
def test_a_periodic_phases_peak_is_its_normalised_windows(widths):
    """The largest value of each phase's window of a periodic table, against the
    windows (`phase_windows`, float64) on a grid of 40,001 times over the whole period:
    within 1e-3 of full (the 65 points across the phase); at periods of a few widths it
    is above tanh(d / 4w) (a 2-phase table of 1 w phases: 52 % against 24 %)."""
    w, dur = 0.02, np.array(widths)[:, None] * 0.02
    edges = np.concatenate([[[0.0]], np.cumsum(dur, axis=0)])
    t = np.linspace(0.0, edges[-1, 0], 40_001)
    windows = np.asarray(phase_windows(t, edges, w), float)  # (n, 40_001)
    for j in range(len(widths)):
        peak = periodic_peak(dur, j, np.array([w]))
        assert abs(peak[0] - windows[j].max()) < 1e-3
        assert peak[0] >= phase_peak(dur[j, 0], w) - 1e-12
    if widths == [1.0, 1.0]:
        assert round(100 * peak[0]) == 52 and round(100 * phase_peak(0.02, w)) == 24


def test_the_threshold_is_90_percent_at_2_ln_19_widths():
    assert math.isclose(SHORT_PHASE_WIDTHS, 2 * math.log(19), rel_tol=1e-15)
    assert math.isclose(phase_peak(SHORT_PHASE_WIDTHS, 1.0), SHORT_PHASE_PEAK)


def test_a_phase_is_noted_where_it_is_short_and_played_before_t_end():
    """Three phases played in turn (table indices 0, 1, 0): phase 0 lasts 0.05 s in
    design 0 and 0.5 s in design 1; phase 1 is 0.06 s in both, starting at 0.05 and
    0.5 s, so t_end = 0.3 s plays it in design 0 only. w is one value for both."""
    durations = np.array([[0.05, 0.5], [0.06, 0.06], [0.05, 0.5]])
    found = short_played(durations, [0, 1, 0], 0.02, 0.3, 2)
    assert [k for k, *_ in found] == [0, 1]
    (_, d0, peak0, w0, short0), (_, d1, _, _, short1) = found
    assert short0.tolist() == [True, False] and short1.tolist() == [True, False]
    assert d0.tolist() == [0.05, 0.5] and d1.tolist() == [0.06, 0.06]
    assert w0.tolist() == [0.02, 0.02]
    assert np.allclose(peak0, np.tanh(d0 / 0.08), rtol=1e-15)
    # phase 1 in both once t_end passes 0.5 s; nothing when every phase is long
    assert short_played(durations, [0, 1, 0], 0.02, 0.6, 2)[1][4].tolist() == [True] * 2
    assert short_played(durations, [0, 1, 0], 0.001, 10.0, 2) == []
    # shared durations and w broadcast to the designs asked for
    assert short_played([[0.05]], [0], 0.02, 1.0, 3)[0][4].tolist() == [True] * 3


def test_the_note_shows_one_value_or_the_range():
    assert span([0.1, 0.1], ".3g") == "0.1" and span([0.05, 0.1], ".3g") == "0.05 to 0.1"
    note = short_phase_note(
        "phase 2",
        np.array([0.03, 0.05]),
        np.array([0.36, 0.55]),
        np.array([0.02, 0.02]),
        "lengthen it",
    )
    assert note == (
        "phase 2 lasts 0.03 to 0.05 s, less than 5.9 w = 0.118 s (w = 0.02 s, the width"
        " of the smoothed signals): what it alone switches on or off reaches 36 to 55 %"
        " of full at most; lengthen it"
    )
