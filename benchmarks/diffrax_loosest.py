"""diffrax's loosest rtol within 1e-4 m on bench.py's 10,050 designs, and the ratio.

    python benchmarks/diffrax_loosest.py [--designs 20000] [--repeats 3]

(about 25 minutes on 2 cores; needs the `bench` extra, as bench.py.)

bench.py's reference sets (50 designs against scipy Radau, its larger check of 10,000
against ARS(2,2,2) at 2.5e-5 s), then diffrax Tsit5 (PID, vmapped, float64, as in
bench.py) searched for its loosest rtol whose final positions are within 1e-4 m on
both, over FINE_RTOLS (bench.py's RTOLS from 1e-5 down, 1.3-1.5x apart): each
rtol is first tried on the designs that the rtol before it missed (cheap), and only
one that passes there is checked on all. Then, timed in turn within each of --repeats
rounds after a compiling run, diffrax at that rtol on 1,024 designs and `exact_flow`
at bench.py's fixed 2.5e-3 s (the loosest within 1e-4 m on both sets) on --designs,
float32 and float64, every run split over one CPU device per core; it prints designs/s
and each ratio to diffrax in the same rounds.
"""

from __future__ import annotations

import diffrax
import jax.numpy as jnp
import numpy as np
from bench import (  # noqa: E402  (float64 on)
    CHECK_DESIGNS,
    RTOLS,
    caterjax_sweep,
    diffrax_sweep,
    print_rates_in_turn,
    reference_sets,
)
from crawl_space import TOL, count_options

FINE_RTOLS = tuple(r for r in RTOLS if r <= 1e-5)  # 1e-5, 7e-6, ..., 1e-6, 5e-7
FIXED_DT = 2.5e-3  # s: exact_flow's loosest fixed step within 1e-4 m on both sets
DIFFRAX_DESIGNS = 1024  # bench.py's diffrax batch (split over 2 devices it needs ~512)


def errors(sweep, ds, ref) -> np.ndarray:
    """Each design's largest final-position error (m); NaN where the solve failed."""
    return np.max(np.abs(np.asarray(sweep(ds)) - ref), axis=1)


def loosest_rtol(make, rtols, ds, ref):
    """The loosest of `rtols` whose sweep make(rtol) keeps every design of ds within TOL
    of ref, and that sweep ((None, None) if none does). Each rtol is tried first on the
    designs that the first one missed (cheap), and only one that passes there on all."""
    suspects = np.arange(len(ds))
    for r in rtols:
        sweep = make(r)
        err = errors(sweep, ds[suspects], ref[suspects])
        bad = ~(err <= TOL)  # NaN (a failed solve) counts as a miss
        print(f"  rtol {r:g}: worst {np.nanmax(err):.1e} m on {len(suspects)} designs")
        if bad.any():
            if len(suspects) == len(ds):
                suspects = suspects[bad]
            continue
        if len(suspects) < len(ds):
            err = errors(sweep, ds, ref)
            bad = ~(err <= TOL)
            print(
                f"  rtol {r:g}: worst {np.nanmax(err):.1e} m on all {len(ds)}", flush=True
            )
            if bad.any():
                suspects = np.flatnonzero(bad)
                continue
        return r, sweep
    return None, None


def main():
    args = count_options(__doc__, designs=20_000, repeats=3)
    refs = reference_sets(CHECK_DESIGNS)[0]
    ds = np.concatenate([d for d, _ in refs])
    ref = np.concatenate([y for _, y in refs])
    solver = diffrax.Tsit5()
    rtol, sweep = loosest_rtol(lambda r: diffrax_sweep(solver, r), FINE_RTOLS, ds, ref)
    if rtol is None:
        print(f"no rtol of {FINE_RTOLS} keeps every design within {TOL:g} m")
        return
    runs = {f"diffrax Tsit5 rtol {rtol:g}, float64": (sweep, DIFFRAX_DESIGNS)}
    for dtype in (jnp.float32, jnp.float64):
        name = f"exact_flow fixed dt {FIXED_DT:g} s, {jnp.dtype(dtype).name}"
        runs[name] = (
            caterjax_sweep(FIXED_DT, dtype, args.designs, scheme="exact_flow")[0],
            args.designs,
        )
    print_rates_in_turn(runs, args.repeats)


if __name__ == "__main__":
    main()
