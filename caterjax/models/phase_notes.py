"""Notes on phases too short for the smoothed signals' width w: a gait's or a
programme's phase, or the lift's heating, switched on and off again within a few w is
smeared, and what it switches never reaches its full value (docs/model.md section 3.5).

Plain numpy on concrete values (numbers, or (B,) arrays with one value per design), for
the models' `batch_notes`: one computation over the designs, not a loop.

In a periodic table the windows are normalised to add up to 1 (`smoothing.phase_windows`),
and where the whole period is a few widths a short phase's window peaks above
tanh(d / 4w) (a 2-phase gait of 1 w phases at 52 %, not 24 %; at P -> 0 every window
tends to d / P): its peak is then taken from the windows themselves.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .smoothing import phase_windows

# A phase of duration d has the window sig((t - t_j)/w) - sig((t - t_j - d)/w), which
# peaks mid-phase at tanh(d / 4w): what the phase alone switches on (or off) reaches
# that fraction of its full change, and no more. Below SHORT_PHASE_PEAK = 90 %, i.e.
# d < 4 artanh(0.9) w = 2 ln 19 w (5.9 w, 0.118 s at the default w = 20 ms), the phase
# is noted as smeared (under 1/2, never across the switching level, below 2 ln 3 w =
# 2.2 w). A phase whose neighbours switch the same channels is not smeared (the edges
# telescope), but which channels that is depends on the table, so every short phase is
# noted.
SHORT_PHASE_PEAK = 0.9
SHORT_PHASE_WIDTHS = 4 * math.atanh(SHORT_PHASE_PEAK)  # d / w below which it is noted


def span(values, spec: str) -> str:
    """The values' range formatted with `spec`: one value when all show alike, else
    'lowest to highest' (a note covering several designs)."""
    low, high = format(float(np.min(values)), spec), format(float(np.max(values)), spec)
    return low if low == high else f"{low} to {high}"


def phase_peak(duration, w):
    """tanh(duration / 4w): the most of its full change that what a phase of
    `duration` (s) alone switches reaches, w (s) the signals' width; broadcasts."""
    # (d / w) / 4, not d / (4 w): 4 w overflows for w near the largest float; d / w
    # overflowing for a tiny w is inf, whose tanh is 1, rightly
    with np.errstate(over="ignore"):
        return np.tanh(np.asarray(duration, float) / np.asarray(w, float) / 4)


# times across a phase at which a periodic window's peak is sought: the peak is flat,
# and at 65 points it is found to < 0.1 % of full for phases below 5.9 w
PEAK_POINTS = 65
# periods (in widths w) from which a periodic window is its phase's single window:
# the normalisation is 1 in float64 beyond 38 w (`smoothing.phase_windows`)
FAR_PERIOD = 40


def periodic_peak(durations, j, w):
    """(B,) the largest value of phase j's window of a periodic table over
    PEAK_POINTS times across that phase (`smoothing.phase_windows`); durations
    (n_phases, B) s the table's period phase by phase, w (B,) s."""
    dur = np.asarray(durations, float)
    edges = np.concatenate([np.zeros((1, dur.shape[1])), np.cumsum(dur, axis=0)])
    t = edges[j] + np.linspace(0.0, 1.0, PEAK_POINTS)[:, None] * dur[j]  # (points, B)
    window = phase_windows(jnp.asarray(t), jnp.asarray(edges[:, None]), w, j)
    return np.max(np.asarray(window, float), axis=0)


def short_phase_note(what: str, duration, peak, w, remedy: str) -> str:
    """The note of a short phase: `what` names it ("phase 1 ('wave 1')"), duration, peak
    (`phase_peak`) and w the values (s, -, s) of the designs it is short in, shown as
    ranges where they differ; `remedy` ends the note ("lengthen it (t_phase) or give
    a smaller w")."""
    w = np.broadcast_to(np.asarray(w, float), np.shape(duration))
    with np.errstate(over="ignore"):  # a w near the largest float: inf s, shown so
        limit = SHORT_PHASE_WIDTHS * w
    return (
        f"{what} lasts {span(duration, '.3g')} s, less than {SHORT_PHASE_WIDTHS:.2g} w ="
        f" {span(limit, '.3g')} s (w = {span(w, 'g')} s, the width of"
        " the smoothed signals): what it alone switches on or off reaches"
        f" {span(100 * np.asarray(peak), '.0f')} % of full at most; {remedy}"
    )


def short_played(
    durations, sequence, w, t_end: float, n_designs: int, periodic: bool = False
) -> list[tuple]:
    """(k, duration, peak, w, short) of each phase k of a table (0-based) played
    before t_end (s) whose window peaks below SHORT_PHASE_PEAK (it lasts less than
    SHORT_PHASE_WIDTHS signal widths w, s) in at least one of n_designs designs, each
    value an (n_designs,) array: its duration (s), peak (`phase_peak`; `periodic_peak`
    where the table is periodic and the phase short), w (s), and short, the designs in
    which it is played before t_end and under the limit. `durations` (n_played, 1 or
    n_designs) s are the phases played in turn (one period when `periodic`),
    `sequence` (n_played,) their table indices; w a number or (n_designs,). Every
    repeat of a phase lasts as long as its first play, which starts first, so that
    play decides."""
    dur = np.asarray(durations, float)
    dur = np.broadcast_to(dur.reshape(dur.shape[0], -1), (dur.shape[0], n_designs))
    w = np.broadcast_to(np.asarray(w, float).reshape(-1), (n_designs,))
    starts = np.concatenate([np.zeros((1, n_designs)), np.cumsum(dur, axis=0)[:-1]])
    sequence = list(sequence)
    out = []
    for k in sorted(set(sequence)):
        j = sequence.index(k)
        peak = phase_peak(dur[j], w)
        # the normalised window is at least the box (their sum is <= 1), so only the
        # designs in which the box peaks below the limit can be short; over periods of
        # FAR_PERIOD widths or more it is the box, whose other images add < 1e-16
        with np.errstate(over="ignore"):  # a tiny w: inf periods, far, rightly
            some = (peak < SHORT_PHASE_PEAK) & (dur.sum(axis=0) / w < FAR_PERIOD)
        if periodic and some.any():
            peak = peak.copy()
            peak[some] = periodic_peak(dur[:, some], j, w[some])
        short = (starts[j] < t_end) & (peak < SHORT_PHASE_PEAK)
        if short.any():
            out.append((k, dur[j], peak, w, short))
    return out
