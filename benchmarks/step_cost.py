"""Where exact_flow's step spends its time: an experiment, not a caterjax setting.

    python benchmarks/step_cost.py [--designs 20000] [--dt 2.5e-3] [--rounds 5]

(about 6 minutes on 2 cores; needs no extra.)

On bench.py's task (the 6 s two-segment instant crawl, random k_E_hot, k_C_hot,
delta_E, mu_off; `crawl_space`), one `simulate_batch` call of --designs designs on one
CPU device, float32 and float64, it times exact_flow's step as shipped and with the
friction flow (`models.crawl.friction_flow.flow_u`) or the midpoint's backward Euler
(`models.crawl.model.solve_friction`) changed:

- "1 Halley step", "0 Halley steps": HALLEY_STEPS lowered (the final Newton step kept);
- "midpoint: 0 Halley": the backward Euler's HALLEY_ITERATIONS set to 0 (its Newton
  step from the lower bound alone), a bound on what a cheaper midpoint solve could give;
- "no friction flow": the flow replaced by the frictionless update u0 + alpha tau, a
  bound on what any cheaper flow could give (its positions are not the model's);
- "no stroke stops": the links' stop force (`models.crawl.stops.stop_force`, two
  softplus and sigmoid terms per link, evaluated twice per step) replaced by zero, a
  bound on what a cheaper stop law could give: on this task the links stay 0.04 m or
  more inside the stops (40 smoothing lengths), where the stops' force is below e^-40
  of its scale and the positions should not move;
- "float32 expm1, log inline": the flow's float32 expm1 and log (in float64 runs, those
  of its float32 root) computed by range reduction and polynomials in jax.numpy
  (`expm1_f32`, within 1.6 ulp for |x| > 1e-36; `log_f32`, Cephes' logf, within 0.9
  ulp), which XLA compiles into the fused kernels, instead of XLA's own (measured
  2026-12-23, one device, a loop over 40,000 float32 numbers: XLA's expm1 1.5, log 1.0,
  exp 0.62, tanh 0.70 ns per element, a multiply-add 0.12);
- "the three together": midpoint 0 Halley, no stroke stops and the inline float32
  functions at once; "the three, 1 Halley step": and HALLEY_STEPS 1 as well.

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
from crawl_space import SAMPLE, columns, designs, positive_counts  # noqa: E402

import caterjax as cj  # noqa: E402
from caterjax.solvers import SCHEMES  # noqa: E402

T_END = 6.0  # s
# the module, not the function the crawl package re-exports under the same name
flow = importlib.import_module("caterjax.models.crawl.friction_flow")
crawl = importlib.import_module("caterjax.models.crawl.model")
CHANGED = {"flow_u": flow, "HALLEY_STEPS": flow, "HALLEY_ITERATIONS": crawl, "jnp": flow}
CHANGED["stop_force"] = crawl
SHIPPED = {name: getattr(module, name) for name, module in CHANGED.items()}


def _frictionless(u0, alpha, tau):
    return u0 + alpha * tau


def _no_stops(e, de, params):
    return jnp.zeros_like(e)


def expm1_f32(x):
    """e^x - 1 in float32: x = n ln 2 + r (Cody and Waite), e^r - 1 by its Taylor
    polynomial to r^7 (|r| <= ln 2 / 2), then 2^n (e^r - 1) + (2^n - 1)."""
    x = jnp.clip(x, -30.0, 88.0)
    n = jnp.round(x * 1.4426950408889634)
    r = (x - n * 0.693145751953125) - n * 1.428606765330187e-06
    p = r + r * r * (
        0.5 + r * (1 / 6 + r * (1 / 24 + r * (1 / 120 + r * (1 / 720 + r / 5040))))
    )
    two_n = jax.lax.bitcast_convert_type((n.astype(jnp.int32) + 127) << 23, jnp.float32)
    return two_n * p + (two_n - 1.0)


LOGF = (7.0376836292e-2, -1.1514610310e-1, 1.1676998740e-1, -1.2420140846e-1)
LOGF += (1.4249322787e-1, -1.6668057665e-1, 2.0000714765e-1, -2.4999993993e-1)
LOGF += (3.3333331174e-1,)


def log_f32(x):
    """ln x in float32 for x >= 0 (Cephes' logf: x = m 2^e, m in [sqrt(1/2), sqrt(2))),
    ln 0 = -inf and ln inf = inf."""
    bits = jax.lax.bitcast_convert_type(x, jnp.int32)
    m = jax.lax.bitcast_convert_type((bits & 0x7FFFFF) | 0x3F000000, jnp.float32)
    small = m < 0.70710678
    e = jnp.where(small, (bits >> 23) - 127, (bits >> 23) - 126).astype(jnp.float32)
    f = jnp.where(small, m + m, m) - 1.0
    poly = LOGF[0]
    for coefficient in LOGF[1:]:
        poly = poly * f + coefficient
    z = f * f
    out = f + (f * z * poly - 2.12194440e-4 * e - 0.5 * z) + 0.693359375 * e
    return jnp.where(x == 0, -jnp.inf, jnp.where(x == jnp.inf, jnp.inf, out))


class InlineMath:
    """jax.numpy with float32 expm1 and log replaced by `expm1_f32` and `log_f32`."""

    def __getattr__(self, name):
        return getattr(jnp, name)

    @staticmethod
    def expm1(x):
        return expm1_f32(x) if jnp.result_type(x) == jnp.float32 else jnp.expm1(x)

    @staticmethod
    def log(x):
        return log_f32(x) if jnp.result_type(x) == jnp.float32 else jnp.log(x)


VARIANTS = {
    "exact_flow as shipped": {},
    "1 Halley step": {"HALLEY_STEPS": 1},
    "0 Halley steps": {"HALLEY_STEPS": 0},
    "midpoint: 0 Halley": {"HALLEY_ITERATIONS": 0},
    "no friction flow": {"flow_u": _frictionless},
    "no stroke stops": {"stop_force": _no_stops},
    "float32 expm1, log inline": {"jnp": InlineMath()},
}
# the three levers that keep the positions within 2e-6 m, together, then with one
# Halley step too: whether their gains multiply
LEVERS = {"HALLEY_ITERATIONS": 0, "stop_force": _no_stops, "jnp": InlineMath()}
VARIANTS["the three together"] = LEVERS
VARIANTS["the three, 1 Halley step"] = LEVERS | {"HALLEY_STEPS": 1}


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
        values = columns(rows, dtype)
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
                f"  {n:26s} {s / args.designs / steps * 1e9:7.1f} ns per design-step"
                f"  {base / s:5.2f}x  positions differ by up to {diff:.1e} m"
            )


if __name__ == "__main__":
    main()
