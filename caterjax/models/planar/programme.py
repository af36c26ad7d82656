"""Programmes: what the planar body's magnets and heaters do, phase by phase.

A programme is a table of phases. Each phase has a name, a duration (s), the segments
whose magnets are on, and the links whose expander, contractor and lift tendon are
heated. Phases come in blocks, each
played `repeat` times in a row; the whole table is played once (or, `periodic`,
repeated forever, like the crawl's gait). Phase k of the table (1-based, in the order
defined, all repeats of a block sharing it) lasts t_phase * d_k, where d_k is the
parameter phase_k (s) when it is > 0 and the programme's duration_k when it is 0 (the
default), so the parameters t_phase and phase_1 ... phase_12 make every duration
differentiable (phases beyond the twelfth keep the programme's duration).

Signals. Played once, phase j (start t_j, end t_{j+1}) has the window
sig((t - t_j)/w) - sig((t - t_{j+1})/w): the first phase is at 1/2 at t = 0, like the
lift model's heater, and everything is off after the end. Periodic programmes use
gait.py's box windows. Each channel is the 0/1 table weighted by the windows: smooth in
every phase boundary. Tables are static (they fix the compiled program); files are read
by caterjax.io.programme (format: programmes/README.md).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from ...errors import InputError
from ..gait import Gait, check_n_segments, wave_gait
from ..phase_notes import short_played
from ..smoothing import phase_windows, sigmoid

CHANNELS = ("magnets", "expanders", "contractors", "lifts")


@dataclasses.dataclass(frozen=True)
class Phase:
    """One phase: name, duration (s), and 0/1 per segment (magnets) or per link."""

    name: str
    duration: float
    magnets: tuple
    expanders: tuple
    contractors: tuple
    lifts: tuple

    def __post_init__(self):
        # Phase(...) from Python stores its tables as tuples of 0/1: lists failed deep
        # in the run ("Non-hashable static arguments") and an entry 2 was taken, until
        # 2026-12-25; magnets one per segment (n >= 2), the others one per link
        n = np.size(self.magnets)
        for field in CHANNELS:
            width, what = (n, "segment") if field == "magnets" else (n - 1, "link")
            given = getattr(self, field)
            try:
                arr = np.asarray(given, dtype=float)
            except (TypeError, ValueError):
                arr = None
            if (
                arr is None
                or n < 2
                or arr.shape != (width,)
                or not np.all((arr == 0) | (arr == 1))
            ):
                raise InputError(
                    f"phase {self.name!r}: {field} = {given!r} is not allowed: one 0 or 1"
                    f" per {what}" + (f", {width} of them" if n >= 2 else ", at least 2")
                )
            object.__setattr__(self, field, tuple(int(v) for v in arr))

    @property
    def n_segments(self) -> int:
        return len(self.magnets)


def phase(name, duration, n_segments, magnets=(), expanders=(), contractors=(), lifts=()):
    """A Phase from 1-based lists: anchored segments (1..n), heated links (1..n-1) per
    element. InputError for an index outside those (0 would have switched the last)."""
    n = check_n_segments(n_segments)

    def bits(field, indices, width, what):
        out = [0] * width
        for i in indices:
            whole = isinstance(i, (int, np.integer)) and not isinstance(i, bool)
            if not whole or not 1 <= i <= width:
                raise InputError(
                    f"phase {name!r}: {field} = {list(indices)!r} is not allowed: a list"
                    f" of {what} numbers 1..{width} (counted from 1)"
                )
            out[int(i) - 1] = 1
        return tuple(out)

    return Phase(
        str(name),
        float(duration),
        bits("magnets", magnets, n, "segment"),
        bits("expanders", expanders, n - 1, "link"),
        bits("contractors", contractors, n - 1, "link"),
        bits("lifts", lifts, n - 1, "link"),
    )


# Every played phase is a window the signals sum at every step: 1,982 of them take
# 12.5 s and 745 MB for a 1 s run of `caterjax simulate planar` (the programme of
# programmes/crawl_lift_roll.toml with both crawl blocks' repeat = 495; its own 14
# played phases 6-10 s), and when
# each was also a term of the traced program (until 2026-12-24) 2,000 took 62 s and
# 0.9 GB for a 0.2 s run and 200,000 ran out of 23 GB after 4 minutes. A longer play
# repeats the table: periodic = true.
MAX_PLAYED_PHASES = 2000


def check_played(repeat, played: int) -> None:
    """InputError when a block's repeat makes the programme play more than
    MAX_PLAYED_PHASES phases (counted before any is made)."""
    if played > MAX_PLAYED_PHASES:
        raise InputError(
            f"repeat = {repeat!r} is not allowed: the programme would play {played:,}"
            f" phases; allowed: at most {MAX_PLAYED_PHASES:,} played phases in all"
            " (periodic = true repeats the whole table forever)"
        )


@dataclasses.dataclass(frozen=True)
class Programme:
    """phases: the defined phases (phase k of the table is phases[k-1]);
    sequence: the 0-based indices of the phases in the order they are played;
    periodic: repeat the played sequence forever (else once, then all off)."""

    phases: tuple
    sequence: tuple
    periodic: bool = False
    title: str = ""

    def __post_init__(self):
        # lists are stored as tuples (a list failed deep in the run: "Non-hashable
        # static arguments"), and a played index outside the table is refused (it was
        # an IndexError, or -1 played the last phase), until 2026-12-25
        object.__setattr__(self, "phases", tuple(self.phases))
        object.__setattr__(self, "sequence", tuple(self.sequence))
        if not self.phases or not self.sequence:
            raise InputError("a programme needs at least one phase")
        bad = next((p for p in self.phases if not isinstance(p, Phase)), None)
        if bad is not None:
            raise InputError(
                f"programme phases holds a {type(bad).__name__}; allowed: Phase items"
                " (caterjax.models.planar.programme.phase(...))"
            )
        count = len(self.phases)
        for i in self.sequence:
            whole = isinstance(i, (int, np.integer)) and not isinstance(i, bool)
            if not whole or not 0 <= i < count:
                raise InputError(
                    f"programme sequence = {list(self.sequence)!r} is not allowed: the"
                    f" 0-based indices of its phases, 0..{count - 1}"
                )
        n = self.phases[0].n_segments
        for k, p in enumerate(self.phases, 1):  # counted from 1, as phase_k
            if p.n_segments != n:
                raise InputError(
                    f"programme phase {k} ({p.name!r}) is for {p.n_segments} segments;"
                    f" allowed: {n} segments, as phase 1 is"
                )
            if not p.duration > 0:
                raise InputError(
                    f"programme phase {k} ({p.name!r}): duration = {p.duration!r} s is"
                    " not allowed: it must be > 0"
                )

    @staticmethod
    def from_blocks(blocks, periodic: bool = False, title: str = "") -> Programme:
        """blocks: (list of Phase, repeat count) in playing order."""
        phases, sequence = [], []
        for block_phases, repeat in blocks:
            if int(repeat) != repeat or repeat < 1:
                raise InputError(f"repeat = {repeat!r} is not allowed: an integer >= 1")
            check_played(repeat, len(sequence) + len(block_phases) * int(repeat))
            first = len(phases)
            phases.extend(block_phases)
            sequence.extend(list(range(first, len(phases))) * int(repeat))
        return Programme(tuple(phases), tuple(sequence), bool(periodic), title)

    @staticmethod
    def from_gait(gait: Gait, periodic: bool = True) -> Programme:
        """A gait's phases (lift tendons off), repeated forever by default."""
        n = gait.n_segments
        phases = tuple(
            Phase(f"gait {k + 1}", d, m, e, c, (0,) * (n - 1))
            for k, (d, m, e, c) in enumerate(
                zip(
                    gait.durations,
                    gait.magnets,
                    gait.expanders,
                    gait.contractors,
                    strict=True,
                )
            )
        )
        return Programme(phases, tuple(range(len(phases))), periodic, "gait")

    @property
    def n_segments(self) -> int:
        return self.phases[0].n_segments

    @property
    def n_phases(self) -> int:
        """Number of defined phases (each with its duration parameter, up to phase_12)."""
        return len(self.phases)

    @property
    def duration(self) -> float:
        """Length of the played sequence at the nominal durations, s."""
        return float(sum(self.phases[k].duration for k in self.sequence))

    def played_durations(self, t_phase, durations=()):
        """(n_played, *b) durations in s of the played phases; durations[k] (s) replaces
        phase k's own where it is > 0 (a phase_k parameter; 0: the programme's)."""
        # per defined phase, then indexed by the played sequence: as many operations
        # as the table has phases, whatever the number played. With one `where` per
        # played phase (until 2026-12-24), programmes/crawl_lift_roll.toml with both
        # crawl blocks' repeat = 200 (802 played phases) took 10.7-17.4 s for a 1 s
        # run against 6.2-6.8 s now, the time of its own 14; with repeat = 495 (1,982)
        # 32.8 s and 1.0 GB against 12.5 s and 745 MB (the same trajectory, byte for
        # byte).
        per_phase = []
        for k, p in enumerate(self.phases):
            given = jnp.asarray(durations[k] if k < len(durations) else 0.0)
            per_phase.append(jnp.where(given > 0, given, p.duration))
        dur = jnp.stack(jnp.broadcast_arrays(*per_phase))[np.asarray(self.sequence)]
        # the batch axes b of t_phase and of the durations line up behind the phase
        # axis: (n_played, *b). (Until 2026-12-18 a t_phase of shape (B,) met the
        # phase axis instead: simulate_batch with one t_phase per design failed, or,
        # with B = n_played designs, gave every design the durations of all of them.)
        t_phase = jnp.asarray(t_phase)
        batch = jnp.broadcast_shapes(dur.shape[1:], t_phase.shape)
        lead = (1,) * (len(batch) - dur.ndim + 1)
        return jnp.reshape(dur, dur.shape[:1] + lead + dur.shape[1:]) * t_phase

    def channels(self, t, t_phase, w, durations=()):
        """(magnets (n, *b), expanders, contractors, lifts (n-1, *b)) at time t (s);
        b is the broadcast shape of t, t_phase, w and the durations (played_durations)."""
        t = jnp.asarray(t)
        dur = self.played_durations(t_phase, durations)
        batch = jnp.broadcast_shapes(t.shape, dur.shape[1:], jnp.shape(w))
        dur = jnp.broadcast_to(
            jnp.reshape(
                dur, dur.shape[:1] + (1,) * (len(batch) - dur.ndim + 1) + dur.shape[1:]
            ),
            dur.shape[:1] + batch,
        )
        edges = jnp.concatenate([jnp.zeros_like(dur[:1]), jnp.cumsum(dur, axis=0)])
        if self.periodic:
            windows = phase_windows(t, edges, w)
        else:
            windows = sigmoid((t - edges[:-1]) / w) - sigmoid((t - edges[1:]) / w)
        out = []
        for channel in CHANNELS:
            table = np.asarray(
                [getattr(self.phases[k], channel) for k in self.sequence], float
            )
            out.append(jnp.tensordot(jnp.asarray(table.T, windows.dtype), windows, axes=1))
        return tuple(out)

    def short_phases(self, t_phase, w, durations=(), t_end=math.inf, n_designs=1):
        """[(k, name, duration s, peak, w s, short bool), ...], each value an
        (n_designs,) array, of each phase played before t_end (s) that lasts less than
        SHORT_PHASE_WIDTHS signal widths w (s) in at least one design
        (`phase_notes.short_played`), k counted from 1, as phase_k. Concrete values
        (plain numbers, or numpy (n_designs,) arrays with one value per design), not
        traced."""
        dur = np.asarray(self.played_durations(t_phase, durations), float)
        return [
            (k + 1, self.phases[k].name, *values)
            for k, *values in short_played(
                dur, self.sequence, w, t_end, n_designs, self.periodic
            )
        ]

    def spans(self, t_phase=1.0, durations=()) -> list[tuple[float, float, str]]:
        """(start, end, phase name) of each played phase, s (concrete values)."""
        dur = np.asarray(self.played_durations(t_phase, durations), float)
        dur = dur.reshape(dur.shape[0], -1)[:, 0]
        edges = np.concatenate([[0.0], np.cumsum(dur)])
        return [
            (float(edges[j]), float(edges[j + 1]), self.phases[k].name)
            for j, k in enumerate(self.sequence)
        ]


def wave_programme(n_segments: int, periodic: bool = True) -> Programme:
    """The crawl's default wave gait (docs/model.md), lift tendons off."""
    prog = Programme.from_gait(wave_gait(n_segments), periodic)
    phases = tuple(
        dataclasses.replace(p, name=f"wave {k + 1}") for k, p in enumerate(prog.phases)
    )
    return dataclasses.replace(prog, phases=phases, title="wave gait")


def lift_phases(n_segments: int, duration: float = 1.5, settle: float = 0.5):
    """[lift, settle]: heat the last link's tendon with every magnet on but the rear
    segment's (the one that rolls over forwards); then all magnets on, nothing heated."""
    n = check_n_segments(n_segments)
    held = range(1, n)
    return [
        phase("lift rear", duration, n, magnets=held, lifts=[n - 1]),
        phase("settle", settle, n, magnets=range(1, n + 1)),
    ]


def roll_programme(
    n_segments: int,
    cycles_before: int = 3,
    cycles_after: int = 3,
    duration: float = 1.5,
    settle: float = 0.5,
) -> Programme:
    """Crawl `cycles_before` wave cycles, roll the rear segment over, crawl on."""
    wave = list(wave_programme(n_segments).phases)
    blocks = []
    if cycles_before:
        blocks.append(
            ([dataclasses.replace(p, name=f"crawl {p.name}") for p in wave], cycles_before)
        )
    blocks.append((lift_phases(n_segments, duration, settle), 1))
    if cycles_after:
        blocks.append(
            (
                [dataclasses.replace(p, name=f"crawl on {p.name}") for p in wave],
                cycles_after,
            )
        )
    return Programme.from_blocks(blocks, title="crawl, lift and roll, crawl")


def check_programme(programme, n_segments: int) -> Programme:
    """programme (a Programme or a Gait) for n_segments; InputError otherwise."""
    if isinstance(programme, Gait):
        programme = Programme.from_gait(programme)
    if not isinstance(programme, Programme):
        raise InputError(
            f"programme = {programme!r} is not allowed: a Programme (from a file:"
            " caterjax.io.programme.load_programme(path)) or a crawl Gait"
        )
    if programme.n_segments != n_segments:
        raise InputError(
            f"programme is for {programme.n_segments} segments; allowed: one for"
            f" n_segments = {n_segments}"
        )
    return programme
