"""`simulate_batch`'s (channels, designs) layout against `jax.vmap(simulate)`.

    python benchmarks/batch_layout.py [--designs 4000] [--repeats 5]

(about 1 minute on 2 cores; needs no extra.)

Both run the same designs of bench.py's task (`crawl_space`: the 6 s two-segment
instant crawl, random k_E_hot, k_C_hot, delta_E, mu_off) with ARS(2,2,2) at the
crawl's default step, on one CPU device, samples every SAMPLE s: `simulate_batch`
integrates the state as (channels, designs) arrays and computes the shared gait signals
once per step; `jax.vmap(simulate)` vmaps one design's run. Each is compiled first, then
the two are timed in turn --repeats times (load that changes falls on both alike). It
prints their largest difference in the saved positions (m), each one's designs/s
(median) and the ratio, in float32 and float64.
"""

from __future__ import annotations

import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from crawl_space import NAMES, SAMPLE, columns, count_options, designs  # noqa: E402

import caterjax as cj  # noqa: E402

T_END = 6.0  # s


def programs(model, dt, dtype):
    """The two compiled runs, each params -> saved positions (designs, samples, n)."""
    every = round(SAMPLE / dt)
    axes = cj.CrawlParams(
        **{k: (0 if k in NAMES else None) for k in cj.CrawlParams.names()}
    )

    def one(p):
        return cj.simulate(model, p, T_END, dt, save_every=every, dtype=dtype).q

    def batch(p):
        return cj.simulate_batch(model, p, T_END, dt, save_every=every, dtype=dtype).q

    return jax.jit(batch), jax.jit(jax.vmap(one, in_axes=(axes,)))


def timed(f, p):
    start = time.perf_counter()
    jax.block_until_ready(f(p))
    return time.perf_counter() - start


def main():
    args = count_options(__doc__, designs=4000, repeats=5)
    n = args.designs
    model = cj.CrawlModel()
    rows = designs(n, seed=3)
    print(f"{n} designs, ARS(2,2,2) at dt {model.default_dt} s, one device,", end=" ")
    print(f"median of {args.repeats}")
    for dtype in (jnp.float32, jnp.float64):
        values = columns(rows, dtype)
        params = cj.CrawlParams().replace(**values)
        batch, vmapped = programs(model, model.default_dt, dtype)
        gap = np.abs(np.asarray(batch(params)) - np.asarray(vmapped(params))).max()
        times = {"batch": [], "vmap": []}
        for _ in range(args.repeats):
            times["batch"].append(timed(batch, params))
            times["vmap"].append(timed(vmapped, params))
        b, v = (statistics.median(times[k]) for k in ("batch", "vmap"))
        print(
            f"{jnp.dtype(dtype).name}: simulate_batch {n / b:,.0f} designs/s,"
            f" vmap(simulate) {n / v:,.0f} designs/s, ratio {v / b:.2f};"
            f" largest difference of the positions {gap:.1e} m"
        )


if __name__ == "__main__":
    main()
