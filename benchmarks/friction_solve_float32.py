"""The backward-Euler friction solve with float32 iterations: an experiment, not a setting.

    python benchmarks/friction_solve_float32.py [--designs 20000] [--rounds 5]

(about 3 minutes on 2 cores; needs no extra.)

In a float64 run the crawl's solve of u + K tanh u = u* (`models.crawl.model.
solve_friction`: 3 Halley steps and a Newton step, 4 float64 tanh) is compared with a
variant that runs the Halley steps in float32 and follows them with one float64 Halley
step before the same Newton step (2 float64 tanh), as the friction flow does. It
prints the accuracy of both on ACCURACY_CASES random (K, u*) with K in [1e-3, 100] and
|u*| in [1e-6, 1e4] (log-uniform): the largest relative error of u against a
long-double Newton polish and of du/du* against the implicit-function 1/(1 + K
sech^2 u). Then, both compiled in one process and timed in turn (medians of --rounds
for the batched runs, of 8 --rounds for one design), float64: exact_flow and
ARS(2,2,2) on --designs designs of bench.py's task (`crawl_space`), one default 6 s
crawl and its forward-mode Jacobian in 2 parameters, with the speed-up and the largest
difference of the positions. docs/numerics_log.md, item (xii).
"""

from __future__ import annotations

import importlib
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from crawl_space import SAMPLE, columns, count_options, designs  # noqa: E402

import caterjax as cj  # noqa: E402
from caterjax.models.parameters import G_GRAVITY  # noqa: E402
from caterjax.solvers import SCHEMES  # noqa: E402

T_END = 6.0  # s
ACCURACY_CASES = 400_000
# the module, not the crawl package's re-exports
crawl = importlib.import_module("caterjax.models.crawl.model")
SHIPPED = crawl.solve_friction


def float32_iterations(v_hat, h, mu, v_s):
    """solve_friction for float64 inputs with its Halley steps in float32 and one
    float64 Halley step after them (float32's overflow range falls back to the float64
    lower bound)."""
    sg_ = jax.lax.stop_gradient
    K = h * mu * G_GRAVITY / v_s
    u_star = v_hat / v_s
    a, K_ = sg_(jnp.abs(u_star)), sg_(K)

    def halley(u, a, K):
        th = jnp.tanh(u)
        s = 1 - th * th
        g = u + K * th - a
        dg = 1 + K * s
        return u - g * dg / (dg * dg + g * K * th * s)

    inside = jnp.maximum(a, K_) < jnp.finfo(jnp.float32).max / 16
    a32 = jnp.where(inside, a, 0).astype(jnp.float32)
    K32 = jnp.where(inside, K_, 0).astype(jnp.float32)
    u = jnp.maximum(a32 / (1 + K32), a32 - K32)
    for _ in range(crawl.HALLEY_ITERATIONS):
        u = halley(u, a32, K32)
    u = jnp.where(inside, u.astype(a.dtype), jnp.maximum(a / (1 + K_), a - K_))
    u = halley(u, a, K_)
    u = sg_(jnp.where(u_star < 0, -u, u))
    th = jnp.tanh(u)
    u = u - (u + K * th - u_star) / sg_(1 + K * (1 - th * th))
    return u * v_s


VARIANTS = {"shipped": SHIPPED, "float32 iterations": float32_iterations}


def accuracy(solve) -> tuple[float, float]:
    """(largest relative error of u, of du/du*) of `solve` on the random cases."""
    rng = np.random.default_rng(0)
    K = 10 ** rng.uniform(-3, 2, ACCURACY_CASES)
    a = 10 ** rng.uniform(-6, 4, ACCURACY_CASES) * rng.choice([-1, 1], ACCURACY_CASES)
    v_s, mu = 1e-3, 1.0
    h = K * v_s / (mu * G_GRAVITY)
    value_and_slope = jax.jit(
        jax.vmap(jax.value_and_grad(lambda vh, hh: solve(vh, hh, mu, v_s)))
    )
    v, dv = (np.asarray(x) for x in value_and_slope(jnp.asarray(a * v_s), jnp.asarray(h)))
    u = v / v_s
    ref = np.longdouble(u)
    for _ in range(3):  # Newton in long double from the solution: quadratic, exact
        th = np.tanh(ref)
        ref = ref - (ref + K * th - a) / (1 + K * (1 - th * th))
    slope = 1 / (1 + K * (1 - np.tanh(u) ** 2))
    return float(np.max(np.abs(u - ref) / np.abs(ref))), float(
        np.max(np.abs(dv - slope) / slope)
    )


def tasks(n_designs: int) -> dict:
    """name: (function, its input, design-steps per call), all float64."""
    rows = designs(n_designs, seed=1)
    values = columns(rows)
    model, base = cj.CrawlModel(), cj.CrawlParams()

    def batch(scheme, dt):
        def run(v):
            return cj.simulate_batch(
                model, base.replace(**v), T_END, dt, save_every=round(SAMPLE / dt),
                scheme=SCHEMES[scheme],
            ).q  # fmt: skip

        return run, values, n_designs * round(T_END / dt)

    def one(k):
        return cj.simulate(model, base.replace(k_E_hot=k), T_END).q

    def jacobian(k):
        def moved(k):
            return cj.displacement(
                cj.simulate(model, base.replace(k_E_hot=k[0], k_C_hot=k[1]), T_END)
            )

        return jax.jacfwd(moved)(k)

    return {
        f"exact_flow, {n_designs} designs, dt 2.5e-3 s": batch("exact_flow", 2.5e-3),
        f"ARS(2,2,2), {n_designs} designs, dt 1e-3 s": batch("ars222", 1e-3),
        "ARS(2,2,2), one 6 s crawl": (one, jnp.asarray(10.0), 6000),
        "its forward-mode Jacobian, 2 parameters": (
            jacobian,
            jnp.asarray([10.0, 12.0]),
            6000,
        ),
    }


def compiled(fn, x, solve):
    """fn's program for input x, traced and compiled with `solve` as the crawl's solve."""
    crawl.solve_friction = solve
    jax.clear_caches()  # the integrator's jit would otherwise reuse the other trace
    try:
        return jax.jit(fn).lower(x).compile()
    finally:
        crawl.solve_friction = SHIPPED


def main():
    args = count_options(__doc__, designs=20_000, rounds=5)
    print(f"float64, {ACCURACY_CASES} random (K, u*): largest relative error")
    for name, solve in VARIANTS.items():
        err_u, err_slope = accuracy(solve)
        print(f"  {name:20s} of u {err_u:.1e}, of du/du* {err_slope:.1e}", flush=True)
    print("float64, median times, speed-up of the float32 iterations over the shipped:")
    for name, (fn, x, steps) in tasks(args.designs).items():
        programs = {n: compiled(fn, x, solve) for n, solve in VARIANTS.items()}
        out = {n: np.asarray(p(x)) for n, p in programs.items()}
        rounds = args.rounds if "designs" in name else 8 * args.rounds
        times = {n: [] for n in programs}
        for _ in range(rounds):
            for n, p in programs.items():
                t0 = time.perf_counter()
                jax.block_until_ready(p(x))
                times[n].append(time.perf_counter() - t0)
        old, new = (statistics.median(times[n]) for n in VARIANTS)
        diff = float(np.max(np.abs(out["shipped"] - out["float32 iterations"])))
        print(
            f"  {name:42s} {old / steps * 1e9:8.1f} -> {new / steps * 1e9:8.1f} ns per"
            f" design-step  {old / new:5.2f}x  outputs differ by up to {diff:.1e}",
            flush=True,
        )


if __name__ == "__main__":
    main()
