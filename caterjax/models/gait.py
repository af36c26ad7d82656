"""Gait tables and the smoothed magnet and heater signals they produce (docs/model.md).

A gait is a table of phases repeated with period P = sum of durations. Each phase lists
which segments are anchored (magnet on) and which links have their expander and their
contractor heated. Each on/off channel is the sum of the `box` windows of the phases in
which it is on: adjacent on-phases merge exactly because the sigmoid edges telescope.

Tables are static (they fix the compiled program); phase lengths scale with the traced
parameter `t_phase`, so gait timing can be fitted and swept.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from .smoothing import phase_windows


def _table(name: str, rows, n_phases: int, width: int) -> tuple:
    arr = np.asarray(rows, dtype=float)
    if arr.shape != (n_phases, width):
        raise InputError(
            f"gait {name} has shape {arr.shape}; allowed: (n_phases, {width}) = "
            f"({n_phases}, {width}), one row per phase of 0/1 entries"
        )
    if not np.all((arr == 0) | (arr == 1)):
        raise InputError(f"gait {name} has entries {np.unique(arr)}; allowed: 0 or 1")
    return tuple(tuple(int(v) for v in row) for row in arr)


_TABLES = ("magnets", "expanders", "contractors")


def _checked_tables(durations, magnets, expanders, contractors) -> tuple:
    """The gait's tables validated (shapes, 0/1 entries, positive durations), as
    tuples: (durations, magnets, expanders, contractors)."""
    dur = np.atleast_1d(np.asarray(durations, dtype=float))
    if dur.ndim != 1 or dur.size == 0:
        raise InputError(f"gait durations has shape {dur.shape}; allowed: a non-empty list")
    if not np.all(np.isfinite(dur) & (dur > 0)):
        raise InputError(
            f"gait durations = {dur.tolist()} is not allowed: each must be > 0"
        )
    mag = np.asarray(magnets, dtype=float)
    if mag.ndim != 2 or mag.shape[1] < 2:
        raise InputError(
            f"gait magnets has shape {mag.shape}; allowed: (n_phases, n_segments)"
            " with n_segments >= 2"
        )
    n_phases, n = len(dur), mag.shape[1]
    return (
        tuple(float(d) for d in dur),
        _table("magnets", mag, n_phases, n),
        _table("expanders", expanders, n_phases, n - 1),
        _table("contractors", contractors, n_phases, n - 1),
    )


@dataclasses.dataclass(frozen=True)
class Gait:
    """A static gait table for a chain of `n_segments`.

    durations:   (n_phases,) relative phase lengths; phase k lasts t_phase*durations[k] s
                 (with the default t_phase = 1 s these are seconds).
    magnets:     (n_phases, n_segments) 1 where the segment is anchored in that phase.
    expanders:   (n_phases, n_segments-1) 1 where the link's expander is heated.
    contractors: (n_phases, n_segments-1) 1 where the link's contractor is heated.
    """

    durations: tuple
    magnets: tuple
    expanders: tuple
    contractors: tuple

    def __post_init__(self):
        # Gait(...) itself validates and stores tuples, as from_tables did alone: until
        # 2026-12-25 Gait(lists or numpy arrays) failed deep in the run ("Non-hashable
        # static arguments"), and a magnet entry 2 or a duration -1 were taken
        tables = _checked_tables(
            self.durations, self.magnets, self.expanders, self.contractors
        )
        for field, value in zip(("durations", *_TABLES), tables, strict=True):
            object.__setattr__(self, field, value)

    @staticmethod
    def from_tables(durations, magnets, expanders, contractors) -> Gait:
        """Validate the tables (shapes, 0/1 entries, positive durations) and build (as
        Gait(...) does)."""
        return Gait(durations, magnets, expanders, contractors)

    @property
    def n_segments(self) -> int:
        return len(self.magnets[0])

    @property
    def n_phases(self) -> int:
        return len(self.durations)

    def channels(self, t, t_phase, w):
        """Smoothed signals, channel axis first: (magnets (n, *b), expanders (n-1, *b),
        contractors (n-1, *b)), b the broadcast shape of t, t_phase and w (s).

        The batched simulation keeps channels first and designs last, so arrays are
        contiguous over designs.
        """
        t, t_phase = jnp.asarray(t), jnp.asarray(t_phase)
        batch = jnp.broadcast_shapes(t.shape, t_phase.shape, jnp.shape(w))
        lead = (slice(None),) + (None,) * len(batch)
        dur = jnp.asarray(self.durations, jnp.result_type(t_phase))[lead] * t_phase
        edges = jnp.concatenate([jnp.zeros_like(dur[:1]), jnp.cumsum(dur, axis=0)])
        # (n_phases, *b): the window of each phase, then weighted by the 0/1 tables
        windows = phase_windows(t, edges, w)
        return tuple(
            _switched(table, windows)
            for table in (self.magnets, self.expanders, self.contractors)
        )

    def signals(self, t, t_phase, w):
        """Smoothed signals at time(s) t (s).

        Returns (magnets, expanders, contractors) with shapes t.shape + (n,),
        t.shape + (n-1,), t.shape + (n-1,), each in [0, 1].
        """
        return tuple(jnp.moveaxis(c, 0, -1) for c in self.channels(t, t_phase, w))


# Tables with more selections than this are applied as one matrix product: traced as
# sums, a 100-segment wave gait's magnet table (9,900 selections) made 280,000
# operations, 70 s of tracing and 77 s of compiling for one run (2026-12-18)
MAX_SUMMED = 16


def _switched(table, windows):
    """(channels, *b): per channel, the sum of the windows (n_phases, *b) of the phases
    whose table entry is 1. Sums of the static 0/1 table's selections, not a matrix
    product: they fuse with the windows (a dot is one more kernel call per evaluation,
    and the signals are evaluated a few times per step). A table with more than
    MAX_SUMMED selections (a wave gait of 5 or more segments) is one product."""
    if int(np.sum(table)) > MAX_SUMMED:
        weights = np.asarray(table, float).T  # (channels, n_phases)
        return jnp.tensordot(jnp.asarray(weights, windows.dtype), windows, axes=1)
    zero = jnp.zeros_like(windows[0])
    rows = []
    for channel in zip(*table, strict=True):
        on = [windows[k] for k, entry in enumerate(channel) if entry]
        rows.append(sum(on[1:], on[0]) if on else zero)
    return jnp.stack(rows)


MAX_SEGMENTS = 1000  # a chain's state and gait tables grow as n^2: keep them small


def check_n_segments(n_segments, field: str = "n_segments") -> int:
    """Return n_segments as an int; raise `InputError` (naming `field`) unless it is an
    integer from 2 to MAX_SEGMENTS."""
    try:
        number = float(n_segments)
    except (TypeError, ValueError):
        number = math.nan
    bad = isinstance(n_segments, (bool, str)) or not number.is_integer()
    if bad or not 2 <= number <= MAX_SEGMENTS:
        raise InputError(
            f"{field} = {n_segments!r} is not allowed: it must be an integer >= 2"
            f" and <= {MAX_SEGMENTS}"
        )
    return int(number)


def wave_gait(n_segments: int) -> Gait:
    """The default wave gait (docs/model.md): n phases of one t_phase each.

    In phase k exactly segment k is free, link k-1's contractor and link k's expander
    are heated. For n = 2 it is the paper's cycle (Section 4): phase A anchors segment 2
    and heats the expander (segment 1 moves forward); phase B anchors segment 1 and
    heats the contractor (segment 2 follows).
    """
    n = check_n_segments(n_segments)
    magnets = 1 - np.eye(n)
    expanders = np.zeros((n, n - 1))
    contractors = np.zeros((n, n - 1))
    for k in range(n):
        if k < n - 1:
            expanders[k, k] = 1
        if k >= 1:
            contractors[k, k - 1] = 1
    return Gait.from_tables(np.ones(n), magnets, expanders, contractors)
