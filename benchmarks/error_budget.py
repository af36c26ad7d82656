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
import types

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


def _some(x):
    return jnp.any(x, axis=0, keepdims=True)


# Each mask from the step's pieces k: k.slides and k.changes per segment (|u| > STICK at
# both ends; |u| crossing STICK or u changing sign), k.switching () whether a signal
# switches; a per-design mask broadcasting against the state's (channels, ...) arrays.
MASK_RULES = {
    "all": lambda k: _some(jnp.ones_like(k.slides)),
    "switch": lambda k: k.switching & _some(jnp.ones_like(k.slides)),
    "transition": lambda k: _some(k.changes),
    "transition or switch": lambda k: _some(k.changes) | k.switching,
    "slide": lambda k: _some(k.slides),
    "both slide": lambda k: jnp.all(k.slides, axis=0, keepdims=True),
    "one slides": lambda k: _some(k.slides) & ~jnp.all(k.slides, axis=0, keepdims=True),
    "slide, no switch": lambda k: _some(k.slides) & ~k.switching,
}
MASKS = tuple(MASK_RULES)


def mask(name: str, u0, u1, switching):
    """The mask `name` from the segments' u at the step's ends and whether a signal
    switches."""
    slides = (jnp.abs(u0) > STICK) & (jnp.abs(u1) > STICK)
    changes = ((jnp.abs(u0) > STICK) != (jnp.abs(u1) > STICK)) | (u0 * u1 < -(STICK**2))
    return MASK_RULES[name](
        types.SimpleNamespace(slides=slides, changes=changes, switching=switching)
    )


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
        chosen = mask(self.mask, y.v / params.v_s, coarse.v / params.v_s, switching)
        q = jnp.where(chosen, exact.q, coarse.q)
        v = jnp.where(chosen, exact.v, coarse.v)
        return State(q, v, coarse.T), (q - y.q, coarse.T - y.T)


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
