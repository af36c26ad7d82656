"""Is an implicit or IMEX diffrax solver a stronger baseline than Tsit5 on bench.py's task?

    python benchmarks/diffrax_implicit.py [--designs 1024] [--repeats 3]

(needs the `bench` extra, as bench.py; about 20 minutes on 2 cores when no candidate
is faster than Tsit5, longer when one is.)

The friction's slope mu g / v_s (up to 9.8e3 1/s) makes the task stiff, which explicit
Tsit5 can only follow with steps of about 3 / 9.8e3 s wherever a segment is anchored;
an implicit solver is not bound so. The candidates (CANDIDATES): diffrax's Kvaerno5
and Kvaerno3 (ESDIRK, the whole right-hand side implicit, the default VeryChord root
finder) and KenCarp4 (IMEX: springs and damping explicit, the friction implicit), each
with the PID controller as Tsit5 (rtol, atol = rtol * 1e-3), vmapped in float64 and
split over one CPU device per core.

First each candidate at PRECHECK_RTOLS (1e-2, bench.py's loosest, and 1e-3) is timed
in turn with Tsit5 at rtol 3e-6 (its loosest within 1e-4 m on bench.py's 10,050
designs; benchmarks/diffrax_loosest.py) on --designs designs, and its error on the 50
Radau designs printed. At both every candidate measured so far is more than 1e-3 m off
there, so its rtol for 1e-4 m is tighter, and a tighter rtol costs it more steps: a
candidate slower than Tsit5 at both cannot be the stronger baseline. (Measured
2026-12-24 at 1e-4 as well: Kvaerno5 and Kvaerno3 slower still, KenCarp4 more than 25
minutes for its four runs of 1,024 designs; docs/performance.md.) Any candidate that
is faster at one is then searched for its loosest rtol within 1e-4 m on the 10,050
designs (as diffrax_loosest.py searches Tsit5's) and timed in turn with Tsit5 there.
"""

from __future__ import annotations

import diffrax
import numpy as np
from bench import (  # noqa: E402  (float64 on)
    ACCURACY_DESIGNS,
    CHECK_DESIGNS,
    RTOLS,
    TSIT5_LOOSEST_RTOL,
    diffrax_sweep,
    print_rates_in_turn,
    reference_sets,
)
from crawl_space import TOL, count_options
from diffrax_loosest import errors, loosest_rtol

PRECHECK_RTOLS = (1e-2, 1e-3)  # both far looser than 1e-4 m needs (docstring)
CANDIDATES = {  # name -> (solver, IMEX split)
    "Kvaerno5": (diffrax.Kvaerno5(), False),
    "Kvaerno3": (diffrax.Kvaerno3(), False),
    "KenCarp4 (IMEX)": (diffrax.KenCarp4(), True),
}


def compare(label, sweep, tsit5, n, repeats) -> float:
    """Rate of `sweep` over Tsit5's on n designs, the two timed in turn; prints both."""
    base = f"Tsit5 rtol {TSIT5_LOOSEST_RTOL:g}"
    rates = print_rates_in_turn({base: (tsit5, n), label: (sweep, n)}, repeats)
    return rates[label] / rates[base]


def main():
    args = count_options(__doc__, designs=1024, repeats=3)
    refs = reference_sets(CHECK_DESIGNS)[0]
    (radau_ds, radau), _ = refs
    ds = np.concatenate([d for d, _ in refs])
    ref = np.concatenate([y for _, y in refs])
    tsit5 = diffrax_sweep(diffrax.Tsit5(), TSIT5_LOOSEST_RTOL)
    for name, (solver, imex) in CANDIDATES.items():
        ratios = []
        for r in PRECHECK_RTOLS:
            sweep = diffrax_sweep(solver, r, imex)
            err = errors(sweep, radau_ds, radau)
            print(
                f"{name} at rtol {r:g}: worst {np.nanmax(err):.1e} m on the"
                f" {ACCURACY_DESIGNS} Radau designs ({np.isnan(err).sum()} failed)",
                flush=True,
            )
            ratio = compare(f"{name} rtol {r:g}", sweep, tsit5, args.designs, args.repeats)
            ratios.append(ratio)
        if max(ratios) < 1:
            print(f"  {name} is slower than Tsit5 at rtol {PRECHECK_RTOLS}: not searched")
            continue
        print(f"  {name}: searching its loosest rtol within {TOL:g} m on {len(ds)} designs")
        rtol, sweep = loosest_rtol(
            lambda r, s=solver, i=imex: diffrax_sweep(s, r, i), RTOLS, ds, ref
        )
        if rtol is None:
            print(f"  {name}: no rtol of {RTOLS} keeps every design within {TOL:g} m")
            continue
        compare(f"{name} rtol {rtol:g}", sweep, tsit5, args.designs, args.repeats)


if __name__ == "__main__":
    main()
