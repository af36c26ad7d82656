"""Which steps make a variant's worst errors: the steps of one kind replaced by exact
ones, an experiment (an oracle, not a scheme).

    python benchmarks/error_budget.py [--designs 1000] [--seed 2] [--steps-per-sample 20]
        [--variant NAME] [--mask NAME]

(about 40 s per variant and mask for 1,000 designs on 2 cores; needs no extra.)

On scheme_variants' task and reference (the 6 s two-segment instant crawl of
`crawl_space`, float64, positions every SAMPLE s against exact_flow at REFERENCE_DT),
each variant named (scheme_variants' names; default "shipped" and "linear load + stop +
phase") runs at each step SAMPLE / k with every step that the mask selects replaced by
FINE steps of exact_flow from the same state, which are exact to the reference's
accuracy. Where the variant's worst errors are made, the mask of those steps removes
them. Masks, per design and step (u = v / v_s of each segment at the step's two ends,
the end from the variant's own step; default all of them):

- "all": every step (a check: the reference's own error);
- "switch": a gait signal (the magnets and heaters switch together) is between 0.02 and
  0.98 at the step's start or middle;
- "transition": a segment's friction changes regime (|u| crosses 3, or u changes sign
  at |u| > 3);
- "transition or switch": either;
- "slide": a segment slides through the step (|u| > 3 at both ends);
- "both slide": every segment does;
- "one slides": some segment does, not every one;
- "slide, no switch": a segment slides and no signal switches.

It prints each variant's worst and median error (m) and the designs above TOL under
each mask: docs/numerics_log.md (xxii).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
from crawl_space import TOL, designs
from scheme_variants import (
    REFERENCE_DT,
    VARIANTS,
    cell,
    checked_steps,
    positions,
    variant_parser,
)

from caterjax.models.state import State
from caterjax.solvers import SCHEMES

FINE = 40  # exact_flow steps per replaced step (5e-3 / 40 = REFERENCE_DT)
EDGE = 0.02  # a gait signal between EDGE and 1 - EDGE is switching
STICK = 3.0  # |u| at or below this: the friction is near its sticking equilibrium


def _switching(drive) -> jnp.ndarray:
    """() True where any of the drive's shared gait signals is switching."""
    return jnp.any(jnp.stack([jnp.any((c > EDGE) & (c < 1 - EDGE)) for c in drive]))


def masks(u0, u1, switching) -> dict:
    """Each mask (per design, broadcasting against the state's (channels, ...) arrays)
    from the segments' u at the step's ends and whether a signal switches."""
    slides = (jnp.abs(u0) > STICK) & (jnp.abs(u1) > STICK)
    changes = ((jnp.abs(u0) > STICK) != (jnp.abs(u1) > STICK)) | (u0 * u1 < -(STICK**2))

    def some(x):
        return jnp.any(x, axis=0, keepdims=True)

    every = jnp.all(slides, axis=0, keepdims=True)
    return {
        "all": jnp.ones_like(every),
        "switch": switching & jnp.ones_like(every),
        "transition": some(changes),
        "transition or switch": some(changes) | switching,
        "slide": some(slides),
        "both slide": every,
        "one slides": some(slides) & ~every,
        "slide, no switch": some(slides) & ~switching,
    }


MASKS = tuple(masks(jnp.zeros((2, 1)), jnp.zeros((2, 1)), jnp.asarray(False)))


@dataclasses.dataclass(frozen=True)
class Oracle:
    """`base`'s step, replaced by FINE steps of exact_flow where `mask` selects."""

    base: object
    mask: str
    name = "oracle"
    order = 2

    def unsupported(self, model):
        return None

    def stage_times(self, t, h):
        fine = h / FINE
        own = tuple(self.base.stage_times(t, h))
        return own + tuple(t + (i + f) * fine for i in range(FINE) for f in (0.0, 0.5))

    def step(self, model, params, drives, y, h):
        n_own = len(self.base.stage_times(0.0, h))
        coarse, _ = self.base.step(model, params, drives[:n_own], y, h)
        exact, fine = y, h / FINE
        for i in range(FINE):
            at = n_own + 2 * i
            exact, _ = SCHEMES["exact_flow"].step(
                model, params, drives[at : at + 2], exact, fine
            )
        switching = _switching(drives[0]) | _switching(drives[n_own - 1])
        chosen = masks(y.v / params.v_s, coarse.v / params.v_s, switching)[self.mask]
        q = jnp.where(chosen, exact.q, coarse.q)
        v = jnp.where(chosen, exact.v, coarse.v)
        return State(q, v, coarse.T), q - y.q


def main():
    parser = variant_parser(__doc__, designs=1000, seed=2, steps="20")
    parser.add_argument("--mask", action="append", choices=MASKS)
    args = parser.parse_args()
    steps = checked_steps(parser, args)
    rows = designs(args.designs, seed=args.seed)
    ref = positions(rows, REFERENCE_DT, SCHEMES["exact_flow"])
    print(
        f"{args.designs} designs (seed {args.seed}), worst / median error (m), designs"
        f" above {TOL:g} m, the masked steps replaced by {FINE} exact_flow steps"
    )
    print(f"{'variant, mask':60s}" + "".join(f"{f'dt {dt:.4g} s':>28s}" for dt in steps))
    for name in args.variant or ("shipped", "linear load + stop + phase"):
        for mask in (None, *(args.mask or MASKS)):
            scheme = VARIANTS[name] if mask is None else Oracle(VARIANTS[name], mask)
            errs = [
                np.abs(positions(rows, dt, scheme) - ref).max(axis=(1, 2)) for dt in steps
            ]
            label = name if mask is None else f"  exact where: {mask}"
            print(f"{label:60s}" + "".join(f"{cell(e):>28s}" for e in errs), flush=True)


if __name__ == "__main__":
    main()
