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

import statistics

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from bench import (  # noqa: E402  (float64 on)
    CHECK_DESIGNS,
    RTOLS,
    caterjax_sweep,
    diffrax_sweep,
    median_time,
    reference_sets,
)
from crawl_space import TOL, count_options, designs

FINE_RTOLS = tuple(r for r in RTOLS if r <= 1e-5)  # 1e-5, 7e-6, ..., 1e-6, 5e-7
FIXED_DT = 2.5e-3  # s: exact_flow's loosest fixed step within 1e-4 m on both sets
DIFFRAX_DESIGNS = 1024  # bench.py's diffrax batch (split over 2 devices it needs ~512)


def errors(sweep, ds, ref) -> np.ndarray:
    """Each design's largest final-position error (m)."""
    return np.max(np.abs(np.asarray(sweep(ds)) - ref), axis=1)


def main():
    args = count_options(__doc__, designs=20_000, repeats=3)
    refs = reference_sets(CHECK_DESIGNS)[0]
    ds = np.concatenate([d for d, _ in refs])
    ref = np.concatenate([y for _, y in refs])
    solver, suspects, rtol = diffrax.Tsit5(), np.arange(len(ds)), None
    for r in FINE_RTOLS:
        sweep = diffrax_sweep(solver, r)
        err = errors(sweep, ds[suspects], ref[suspects])
        print(f"  rtol {r:g}: worst {err.max():.1e} m on {len(suspects)} designs")
        if err.max() > TOL:
            if len(suspects) == len(ds):
                suspects = suspects[err > TOL]
            continue
        if len(suspects) < len(ds):
            err = errors(sweep, ds, ref)
            print(f"  rtol {r:g}: worst {err.max():.1e} m on all {len(ds)}", flush=True)
            if err.max() > TOL:
                suspects = np.flatnonzero(err > TOL)
                continue
        rtol = r
        break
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
    timing = {n: designs(k, seed=1) for n, (_, k) in runs.items()}
    for n, (run, _) in runs.items():
        jax.block_until_ready(run(timing[n]))  # compile
    times = {n: [] for n in runs}
    for _ in range(args.repeats):
        for n, (run, _) in runs.items():
            times[n].append(median_time(lambda r=run, d=timing[n]: r(d), 1))
    rates = {n: len(timing[n]) / statistics.median(t) for n, t in times.items()}
    base = rates[next(iter(runs))]
    for n, rate in rates.items():
        print(f"{n:40s} {rate:10.1f} designs/s {rate / base:7.1f}x diffrax")


if __name__ == "__main__":
    main()
