"""The models' notes on a sweep's designs (`Model.batch_notes`: what a user should know
that is no error, such as a planar phase too short for its signals' smoothing), worked
out from their plain values before the run; `run_sweep` records them in sweep.json's
`notes` and reports them through its progress callback (`SweepNotes`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from .spec import SweepSpec


@dataclasses.dataclass(frozen=True)
class SweepNotes:
    """Event before the first chunk: the models' notes on the sweep's designs
    (`design_notes`; only when there are some, and only in process 0)."""

    notes: list  # of {"note", "designs", "n_segments"}
    n_designs: int  # the sweep's designs, all n_segments together
    n_segments: tuple = ()  # the sweep's n_segments values

    def lines(self) -> list[str]:
        """One line per note, with how many of the designs it applies to (and at
        which n_segments, where the sweep has several)."""
        several = len(self.n_segments) > 1
        return [
            f"{e['note']} ({e['designs']:,} of {self.n_designs:,} designs"
            + (f", n_segments {', '.join(map(str, e['n_segments']))})" if several else ")")
            for e in self.notes
        ]

    def __str__(self) -> str:
        return "\n".join(f"sweep: note: {line}" for line in self.lines())


def design_notes(spec: SweepSpec) -> list[dict]:
    """The models' notes on the spec's designs, from their plain values before the run
    (never traced): {note, designs (how many it applies to, all n_segments together),
    n_segments (those it applies to)}, in the order the model gives them, a text that
    several n_segments give listed once.

    With `Model.batch_notes` over all the designs at once, not `run_notes` once per
    design: the planar body's took 0.35 ms a design that way (35 s for 100,000
    designs), this 15-25 ms for 100,000 (0.4-0.8 s the first time, JAX dispatching its
    array operations for the first time); a model without notes (crawl, lift) computes
    nothing. Not on each axis's distinct values either: a note depends on several axes
    together (a phase's duration is t_phase x phase_k, and whether it is played before
    t_end on the phases before it), and its numbers on each design's values."""
    setup = spec.setup
    params = setup.with_values(setup.base_params(), spec.points())
    merged: dict[str, dict] = {}
    for n in setup.n_segments:
        for note, mask in setup.model(n).batch_notes(params, setup.t_end):
            entry = merged.setdefault(note, {"note": note, "designs": 0, "n_segments": []})
            entry["designs"] += int(np.count_nonzero(mask))
            entry["n_segments"].append(n)
    return list(merged.values())
