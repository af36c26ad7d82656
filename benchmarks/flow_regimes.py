"""How often a whole batch of exact_flow's friction flows could take a cheap branch.

    python benchmarks/flow_regimes.py [--designs 10000] [--dt 2.5e-3]

(about 20 seconds on 2 cores; needs no extra.)

A vectorised step evaluates every branch of a `where`, so a cheap closed form for some
flows saves nothing unless a whole batch takes it: a `lax.cond` on a batch-wide
predicate runs one branch only. This counts, on bench.py's task (the 6 s two-segment
instant crawl, random designs of `crawl_space`, one `simulate_batch` call, exact_flow at
--dt), for each step and segment, the flows (u0, alpha, tau of
`models.crawl.friction_flow.flow_u`) in one of two regimes whose flow is exact without
the root:

- settled: sticking (|alpha| < 1), within 0.1 of the equilibrium u = atanh alpha, and
  0.8 (1 - alpha^2) tau >= 18 (float32) or 40 (float64). Within 0.1 of it the decay
  rate is at least e^-0.2 = 0.82 of its linear value (1 - alpha^2), so the flow ends at
  the equilibrium to e^-18 (float32's eps) or e^-40: u(tau) = atanh alpha;
- saturated: sliding with |u| >= 9 (float32) or 19 (float64) at both ends of the
  frictionless-slope update u0 + (alpha -+ 1) tau, where tanh u is +-1 to the float's
  eps: u(tau) = u0 + (alpha -+ 1) tau.

It prints, per segment, the share of flows in each regime and, over the steps, the
share of blocks of 100 and 1,000 designs (and of the whole batch) whose every flow is in
it: the share of the steps' work a batch-wide branch could take (float32 and float64).
"""

from __future__ import annotations

import argparse
import importlib

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from crawl_space import SAMPLE, columns, designs, positive_counts  # noqa: E402

import caterjax as cj  # noqa: E402
from caterjax.solvers import SCHEMES  # noqa: E402

T_END = 6.0  # s
BLOCKS = (100, 1000)  # designs per block whose flows must all be in the regime
flow = importlib.import_module("caterjax.models.crawl.friction_flow")
SHIPPED = flow.flow_u


def regimes(u0, alpha, tau, decay, u_sat):
    """(settled, saturated) booleans of each flow, shapes as u0's."""
    deviation = jnp.abs(u0 - jnp.arctanh(jnp.clip(alpha, -1 + 1e-6, 1 - 1e-6)))
    settled = (jnp.abs(alpha) < 1) & (deviation <= 0.1)
    settled &= 0.8 * (1 - alpha**2) * tau >= decay
    sign = jnp.sign(u0)
    saturated = (jnp.abs(u0) >= u_sat) & (sign * (u0 + (alpha - sign) * tau) >= u_sat)
    return settled, saturated


def counted(values, dt, dtype):
    """(regime, statistic, segment) shares over the run's steps: statistic 0 the
    share of flows, then of the blocks of BLOCKS designs and of the whole batch whose
    every flow is in the regime."""
    decay, u_sat = (18.0, 9.0) if dtype == jnp.float32 else (40.0, 19.0)
    rows = []

    def record(u0, alpha, tau):
        shares = []
        for p in regimes(u0, alpha, tau, decay, u_sat):
            blocks = [p.reshape(p.shape[0], -1, b).all(-1).mean(-1) for b in BLOCKS]
            shares.append(jnp.stack([p.mean(-1), *blocks, p.all(-1)]))
        jax.debug.callback(lambda s: rows.append(np.asarray(s)), jnp.stack(shares))
        return SHIPPED(u0, alpha, tau)

    flow.flow_u = record
    try:
        jax.clear_caches()
        traj = cj.simulate_batch(
            cj.CrawlModel(), cj.CrawlParams().replace(**values), T_END, dt,
            save_every=round(SAMPLE / dt), dtype=dtype, scheme=SCHEMES["exact_flow"],
        )  # fmt: skip
        jax.block_until_ready(traj.q)
    finally:
        flow.flow_u = SHIPPED
    return np.mean(rows, axis=0)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--designs", type=int, default=10_000)
    parser.add_argument("--dt", type=float, default=2.5e-3)
    args = parser.parse_args()
    positive_counts(parser, args, ("designs",))
    if args.designs % max(BLOCKS):
        parser.error(f"--designs = {args.designs} is not allowed: a multiple of 1000")
    if not 0 < args.dt <= SAMPLE:
        parser.error(f"--dt = {args.dt} is not allowed: it must be in (0, {SAMPLE}] s")
    rows = designs(args.designs, seed=1)
    for dtype in (jnp.float32, jnp.float64):
        values = columns(rows, dtype)
        shares = counted(values, args.dt, dtype)
        print(f"{jnp.dtype(dtype).name}, {args.designs} designs, dt {args.dt:g} s:")
        for name, s in zip(("settled", "saturated"), shares, strict=True):
            for seg in range(s.shape[1]):
                print(
                    f"  {name:9s} segment {seg + 1}: {s[0, seg]:6.1%} of flows;"
                    f" wholly in it: blocks of 100 {s[1, seg]:6.2%},"
                    f" of 1000 {s[2, seg]:6.2%}, the batch {s[3, seg]:6.2%}"
                )


if __name__ == "__main__":
    main()
