"""The exact-flow scheme at the fixed steps that hold on 1,200 designs, against ARS(2,2,2).

    python benchmarks/flow_steps.py [--designs 20000] [--repeats 3]

(about 8 minutes on 2 cores; needs the `bench` extra, as bench.py.)

bench.py picks each scheme's loosest fixed step on its 50 Radau designs and its larger
check (10,000 designs since 2026-12-24); on 50 alone `exact_flow` passes at 4e-3 s,
which 7 of 200 and 25 of 1,000 designs miss (docs/model.md 8.6). This times the steps
that keep all of the 200 of docs/model.md 8.6 and bench.py's 1,000 within 1e-4 m
(2e-3 s, and 2.5e-3 s, which also holds on 20,000 more), `exact_flow` at
2.5e-3 and 2e-3 s (the latter also with the error estimate), in turn with ARS(2,2,2)
at its 2.5e-4 s, in bench.py's layout (`caterjax_sweep`: one call of --designs random
designs of the 6 s crawl split over one CPU device per core, median of --repeats after
a compiling run), float32 and float64, and in the same turns diffrax Tsit5 (float64,
rtol 3e-6, its loosest within 1e-4 m on bench.py's 10,050 designs,
benchmarks/diffrax_loosest.py) on 512 of the designs. It prints designs/s
and each rate's ratio to ARS(2,2,2)'s and to diffrax's in the same pass.
"""

from __future__ import annotations

import diffrax
import jax.numpy as jnp
from bench import (  # noqa: E402  (float64 on)
    TSIT5_LOOSEST_RTOL,
    caterjax_sweep,
    diffrax_sweep,
    seconds_in_turn,
)
from crawl_space import count_options, designs

DIFFRAX_DESIGNS = 512


def main():
    args = count_options(__doc__, designs=20_000, repeats=3)
    n = args.designs
    ds = designs(n, seed=1)  # bench.py's timing designs
    # diffrax at bench.py's loosest rtol within 1e-4 m, on DIFFRAX_DESIGNS of the same
    # designs (its vmapped rate does not depend on the batch), timed in the same turns
    tsit5 = diffrax_sweep(diffrax.Tsit5(), TSIT5_LOOSEST_RTOL)
    few = ds[:DIFFRAX_DESIGNS]
    for dtype, label in ((jnp.float32, "float32"), (jnp.float64, "float64")):
        flow = "exact_flow"
        sweeps = {
            "ars222 at 2.5e-4 s": caterjax_sweep(2.5e-4, dtype, n)[0],
            "exact_flow at 2.5e-3 s": caterjax_sweep(2.5e-3, dtype, n, scheme=flow)[0],
            "exact_flow at 2e-3 s": caterjax_sweep(2e-3, dtype, n, scheme=flow)[0],
            "exact_flow at 2e-3 s + err_est": caterjax_sweep(
                2e-3, dtype, n, estimate=True, scheme=flow
            )[0],
        }
        runs = {name: (sweep, ds) for name, sweep in sweeps.items()}
        seconds = seconds_in_turn(runs | {"diffrax": (tsit5, few)}, args.repeats)
        base = seconds["ars222 at 2.5e-4 s"]
        rate = len(few) / seconds.pop("diffrax")
        print(f"{label}, {n} designs, median of {args.repeats}:", flush=True)
        for name, s in seconds.items():
            print(
                f"  {name:32s} {n / s:10,.0f} designs/s  {base / s:5.2f}x ars222"
                f"  {n / s / rate:6.1f}x diffrax"
            )
        print(
            f"  diffrax Tsit5 rtol {TSIT5_LOOSEST_RTOL:g} (float64) {rate:10,.0f}"
            f" designs/s ({len(few)} designs)"
        )


if __name__ == "__main__":
    main()
