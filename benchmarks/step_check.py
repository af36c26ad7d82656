"""How many random designs each of bench.py's fixed steps keeps within 1e-4 m.

    python benchmarks/step_check.py [--designs 10000] [--seed 3]

(about 7 minutes on 2 cores for 10,000 designs; needs the `bench` extra, as bench.py.)

The final positions of the 6 s two-segment crawl (bench.py's task, `crawl_space`) of
--designs random designs drawn with --seed, by `exact_flow` at each of bench.py's
fixed steps from 4e-3 to 2.5e-3 s in float32 and float64, against ARS(2,2,2) at
2.5e-5 s in float64 (bench.py's larger-check reference), in bench.py's layout (calls
of 2,000 designs split over one CPU device per core). It prints, per step and dtype,
the designs above 1e-4 m, the worst and the median error: a fixed step is only as
good as the designs it was checked on (docs/model.md 8.6).
"""

from __future__ import annotations

import time

import jax.numpy as jnp
import numpy as np
from bench import FINE_DT, FIXED_STEPS, caterjax_sweep  # noqa: E402  (float64 on)
from crawl_space import TOL, count_options, designs

CHUNK = 2000  # designs per call (memory: the reference saves 61 samples of 10,000)


def main():
    args = count_options(__doc__, designs=10_000, seed=3)
    ds = designs(args.designs, seed=args.seed)
    t0 = time.perf_counter()
    ref = np.asarray(caterjax_sweep(FINE_DT, jnp.float64, CHUNK)[0](ds))
    print(
        f"reference: ARS(2,2,2) at {FINE_DT:g} s, float64, {args.designs} designs"
        f" (seed {args.seed}), {time.perf_counter() - t0:.0f} s",
        flush=True,
    )
    for dt in (h for h in FIXED_STEPS if h >= 2.5e-3):
        for dtype in (jnp.float32, jnp.float64):
            sweep = caterjax_sweep(dt, dtype, CHUNK, scheme="exact_flow")[0]
            err = np.max(np.abs(np.asarray(sweep(ds)) - ref), axis=1)
            above = int(np.sum(err > TOL))
            print(
                f"exact_flow dt {dt:.4g} s {jnp.dtype(dtype).name}: {above} of"
                f" {args.designs} above {TOL:g} m, worst {err.max():.2e} m, median"
                f" {np.median(err):.1e} m",
                flush=True,
            )


if __name__ == "__main__":
    main()
