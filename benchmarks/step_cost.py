"""Where exact_flow's step spends its time: an experiment, not a caterjax setting.

    python benchmarks/step_cost.py [--designs 20000] [--dt 2.5e-3] [--rounds 5]

(about 4 minutes on 2 cores; needs no extra.)

On bench.py's task (the 6 s two-segment instant crawl, random k_E_hot, k_C_hot,
delta_E, mu_off; `crawl_space`), one `simulate_batch` call of --designs designs on one
CPU device, float32 and float64, it times exact_flow's step as shipped and with the
friction flow (`models.crawl.friction_flow.flow_u`) or the midpoint's backward Euler
(`models.crawl.model.solve_friction`) changed:

- "1 Halley step", "0 Halley steps": HALLEY_STEPS lowered (the final Newton step kept);
- "midpoint: 0 Halley": the backward Euler's HALLEY_ITERATIONS set to 0 (its Newton
  step from the lower bound alone), a bound on what a cheaper midpoint solve could give;
- "no friction flow": the flow replaced by the frictionless update u0 + alpha tau, a
  bound on what any cheaper flow could give (its positions are not the model's).

Each variant is compiled ahead, then all are timed in turn, --rounds times (a change of
load falls on all alike); it prints the median ns per design-step, the speed-up over
the shipped step and the largest difference of the saved positions from it (m).
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from crawl_space import NAMES, SAMPLE, designs, positive_counts  # noqa: E402

import caterjax as cj  # noqa: E402
from caterjax.solvers import SCHEMES  # noqa: E402

T_END = 6.0  # s
# the module, not the function the crawl package re-exports under the same name
flow = importlib.import_module("caterjax.models.crawl.friction_flow")
crawl = importlib.import_module("caterjax.models.crawl.model")
CHANGED = {"flow_u": flow, "HALLEY_STEPS": flow, "HALLEY_ITERATIONS": crawl}
SHIPPED = {name: getattr(module, name) for name, module in CHANGED.items()}


def _frictionless(u0, alpha, tau):
    return u0 + alpha * tau


VARIANTS = {
    "exact_flow as shipped": {},
    "1 Halley step": {"HALLEY_STEPS": 1},
    "0 Halley steps": {"HALLEY_STEPS": 0},
    "midpoint: 0 Halley": {"HALLEY_ITERATIONS": 0},
    "no friction flow": {"flow_u": _frictionless},
}


def _set(names: dict) -> None:
    """Set these names of the modules in CHANGED to these values."""
    for name, value in names.items():
        setattr(CHANGED[name], name, value)


def compiled(change: dict, values: dict, dt: float, dtype):
    """The run's program, traced and compiled with the modules changed."""
    _set(SHIPPED | change)
    jax.clear_caches()  # simulate_batch's jit would otherwise reuse the shipped trace
    model, base = cj.CrawlModel(), cj.CrawlParams()

    def run(v):
        traj = cj.simulate_batch(
            model, base.replace(**v), T_END, dt, save_every=round(SAMPLE / dt),
            dtype=dtype, scheme=SCHEMES["exact_flow"],
        )  # fmt: skip
        return traj.q

    try:
        return jax.jit(run).lower(values).compile()
    finally:
        _set(SHIPPED)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--designs", type=int, default=20_000)
    parser.add_argument("--dt", type=float, default=2.5e-3)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    positive_counts(parser, args, ("designs", "rounds"))
    if not 0 < args.dt <= SAMPLE:
        parser.error(f"--dt = {args.dt} is not allowed: it must be in (0, {SAMPLE}] s")
    steps = round(T_END / args.dt)
    rows = designs(args.designs, seed=1)
    for dtype in (jnp.float32, jnp.float64):
        values = {k: jnp.asarray(rows[:, j], dtype) for j, k in enumerate(NAMES)}
        programs = {n: compiled(c, values, args.dt, dtype) for n, c in VARIANTS.items()}
        q = {n: np.asarray(p(values)) for n, p in programs.items()}
        times = {n: [] for n in programs}
        for _ in range(args.rounds):
            for n, p in programs.items():
                t0 = time.perf_counter()
                jax.block_until_ready(p(values))
                times[n].append(time.perf_counter() - t0)
        base = statistics.median(times["exact_flow as shipped"])
        print(
            f"{jnp.dtype(dtype).name}, {args.designs} designs, dt {args.dt:g} s, one"
            f" device, median of {args.rounds}:",
            flush=True,
        )
        for n, t in times.items():
            s = statistics.median(t)
            diff = float(np.max(np.abs(q[n] - q["exact_flow as shipped"])))
            print(
                f"  {n:24s} {s / args.designs / steps * 1e9:7.1f} ns per design-step"
                f"  {base / s:5.2f}x  positions differ by up to {diff:.1e} m"
            )


if __name__ == "__main__":
    main()
