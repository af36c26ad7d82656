"""Speed and accuracy of caterjax against scipy and diffrax, side by side in one run.

    python benchmarks/bench.py [--designs 100000] [--quick]

The task is the issue-5 sweep: the default 6 s crawl (two segments, instant activation)
over designs with k_E_hot in [5, 20] N/m and delta_E in [0.05, 0.15] m. Every tool is
held to the same accuracy: final positions within 1e-4 m of scipy Radau at rtol 1e-10,
checked on ACCURACY_DESIGNS designs. Throughput is designs per second after
compilation, median of REPEATS runs (the machine is shared: compare ratios).
Also: gradient of a fit loss (10 parameters) against one forward run, compilation time
per model, and `caterjax fit fit/prototype_lift.toml` end to end, cold and warm cache.
Needs the `bench` extra (scipy, diffrax).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

import caterjax as cj  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import reference  # noqa: E402  (the independent numpy model of the tests)

T_END = 6.0
TOL = 1e-4  # m
ACCURACY_DESIGNS = 4
REPEATS = 3


def designs(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(5, 20, n), rng.uniform(0.05, 0.15, n)])


def params_of(d) -> cj.CrawlParams:
    return cj.CrawlParams(k_E_hot=float(d[0]), delta_E=float(d[1]))


def median_time(fn, repeats=REPEATS) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def radau_positions(ds) -> np.ndarray:
    out = []
    for d in ds:
        rhs = reference.crawl_rhs(params_of(d).as_dict(), 2)
        out.append(reference.radau(rhs, np.zeros(4), T_END).y[:2, -1])
    return np.array(out)


# --- caterjax -----------------------------------------------------------------------


def caterjax_sweep(dt, dtype, chunk, batched=True):
    """caterjax on chunks of designs: simulate_batch, or jax.vmap(simulate)."""
    model, base = cj.CrawlModel(), cj.CrawlParams()
    n_steps = round(T_END / dt)

    @jax.jit
    def run(k, delta):
        if batched:
            p = base.replace(k_E_hot=k, delta_E=delta)
            traj = cj.simulate_batch(model, p, T_END, dt, save_every=n_steps, dtype=dtype)
            return cj.displacement(traj)

        def one(k, delta):
            p = base.replace(k_E_hot=k, delta_E=delta)
            traj = cj.simulate(model, p, T_END, dt, save_every=n_steps, dtype=dtype)
            return cj.displacement(traj)

        return jax.vmap(one)(k, delta)

    def sweep(ds):
        parts = []
        for i in range(0, len(ds), chunk):
            block = jnp.asarray(ds[i : i + chunk], dtype)
            if len(block) < chunk:  # keep one compiled shape
                block = jnp.concatenate(
                    [block, jnp.repeat(block[-1:], chunk - len(block), 0)]
                )
            parts.append(run(block[:, 0], block[:, 1]))
        return jnp.concatenate(parts)[: len(ds)]

    return sweep


# --- diffrax ------------------------------------------------------------------------


def diffrax_sweep(solver, rtol):
    p0 = cj.CrawlParams()
    g, w, period = 9.81, p0.w, 2 * p0.t_phase

    def box(t, t_on, t_off):
        tau = jnp.mod(t, period)
        return sum(
            jax.nn.sigmoid((tau + k * period - t_on) / w)
            - jax.nn.sigmoid((tau + k * period - t_off) / w)
            for k in (-1, 0, 1)
        )

    def rhs(t, y, args):
        k_E_hot, delta_E = args
        x1, x2, v1, v2 = y
        a_E, a_C = box(t, 0.0, p0.t_phase), box(t, p0.t_phase, period)
        k_E = p0.k_E_cold + a_E * (k_E_hot - p0.k_E_cold)
        k_C = p0.k_C_cold + a_C * (p0.k_C_hot - p0.k_C_cold)
        e = x1 - x2
        F = -k_E * (e - a_E * delta_E) - k_C * (e - a_C * p0.delta_C) - p0.b * (v1 - v2)
        mu1 = p0.mu_off + (p0.mu_on - p0.mu_off) * a_C  # segment 1 anchored in phase B
        mu2 = p0.mu_off + (p0.mu_on - p0.mu_off) * a_E  # segment 2 anchored in phase A
        R1 = mu1 * p0.m * g * jnp.tanh(v1 / p0.v_s)
        R2 = mu2 * p0.m * g * jnp.tanh(v2 / p0.v_s)
        return jnp.stack([v1, v2, (F - R1) / p0.m, (-F - R2) / p0.m])

    term = diffrax.ODETerm(rhs)
    controller = diffrax.PIDController(rtol=rtol, atol=rtol * 1e-3)

    @jax.jit
    def run(k, delta):
        def one(k, delta):
            sol = diffrax.diffeqsolve(
                term,
                solver,
                0.0,
                T_END,
                1e-4,
                jnp.zeros(4),
                args=(k, delta),
                stepsize_controller=controller,
                max_steps=200_000,
                saveat=diffrax.SaveAt(t1=True),
            )
            return sol.ys[-1, :2]

        return jax.vmap(one)(k, delta)

    return lambda ds: run(jnp.asarray(ds[:, 0]), jnp.asarray(ds[:, 1]))


# --- scipy --------------------------------------------------------------------------


def scipy_sweep(method, rtol):
    def sweep(ds):
        out = []
        for d in ds:
            rhs = reference.crawl_rhs(params_of(d).as_dict(), 2)
            sol = solve_ivp(
                rhs, (0.0, T_END), np.zeros(4), method=method, rtol=rtol, atol=rtol * 1e-3
            )
            out.append(sol.y[:2, -1])
        return np.array(out)

    return sweep


def loosest(label, make, settings, ref_designs, ref_positions):
    """The first (loosest) setting whose sweep meets TOL on the reference designs."""
    for setting in settings:
        sweep = make(setting)
        err = float(np.max(np.abs(np.asarray(sweep(ref_designs)) - ref_positions)))
        print(f"  {label} at {setting:g}: error {err:.1e} m", flush=True)
        if err <= TOL:
            return setting, sweep
    return setting, sweep


def measure(name, sweep, n_designs, ref_designs, ref_positions, rows, repeats=REPEATS):
    err = float(np.max(np.abs(np.asarray(sweep(ref_designs)) - ref_positions)))
    ds = designs(n_designs, seed=1)
    if n_designs > len(ref_designs):
        jax.block_until_ready(sweep(ds))  # compile the batch shape
    seconds = median_time(lambda: sweep(ds), repeats)
    rows.append((name, n_designs, err, n_designs / seconds))
    print(
        f"  {name}: {n_designs} designs in {seconds:.3f} s, error {err:.1e} m", flush=True
    )


def gradient_cost(n_params=10):
    """Fit-loss gradient (forward-mode, custom VJP) against one forward simulation."""
    from caterjax.inference.measurements import Experiment, PointValue
    from caterjax.inference.problem import Problem
    from caterjax.optim.bounds import FreeParameter, Transform
    from caterjax.optim.engine import least_squares_loss

    names = [
        "k_E_hot",
        "k_C_hot",
        "delta_E",
        "b",
        "mu_off",
        "mu_on",
        "k_E_cold",
        "k_C_cold",
        "m",
        "t_phase",
    ][:n_params]
    base = cj.CrawlParams()
    exp = Experiment("c", cj.CrawlModel(), base, T_END, 1e-2)
    meas = tuple(PointValue("c", c, T_END, 0.2, 0.01, c) for c in ("x1", "x2"))
    free = tuple(FreeParameter(n, float(getattr(base, n)), 0.0) for n in names)
    problem = Problem((exp,), meas, free)
    tr = Transform(free)
    z = jnp.asarray(tr.to_unconstrained([f.init for f in free]))
    loss = least_squares_loss(lambda z, aux: problem.residuals(tr.to_physical(z)))
    aux = jnp.zeros(0)
    forward = jax.jit(lambda z: loss(z, aux))
    grad = jax.jit(jax.value_and_grad(lambda z: loss(z, aux)))
    reverse = jax.jit(
        jax.value_and_grad(
            lambda z: 0.5 * jnp.sum(problem.residuals(tr.to_physical(z)) ** 2)
        )
    )
    for f in (forward, grad, reverse):
        jax.block_until_ready(f(z))
    t_f = median_time(lambda: forward(z), 20)
    t_g = median_time(lambda: grad(z), 20)
    t_r = median_time(lambda: reverse(z), 20)
    return n_params, t_f, t_g, t_r


def compile_times():
    out = {}
    for name, model, params in (
        ("crawl", cj.CrawlModel(), cj.CrawlParams()),
        ("lift", cj.LiftModel(), cj.LiftParams()),
    ):
        f = jax.jit(lambda p, model=model: cj.simulate(model, p, T_END).q)
        t0 = time.perf_counter()
        jax.block_until_ready(f(params))
        first = time.perf_counter() - t0
        run = median_time(lambda f=f, params=params: f(params), 5)
        out[name] = first - run
    return out


def fit_wall_times():
    """Wall time of `caterjax fit fit/prototype_lift.toml` in a fresh process."""
    recipe = ROOT / "fit" / "prototype_lift.toml"
    cmd = [
        sys.executable,
        "-m",
        "caterjax.cli",
        "fit",
        str(recipe),
        "--out",
        "/tmp/caterjax-bench",
    ]
    cache = tempfile.mkdtemp(prefix="caterjax-bench-xla-")
    out = {}
    for label, env in (
        ("cold (no cache)", {"CATERJAX_CACHE_DIR": ""}),
        ("warm (cache filled)", {"CATERJAX_CACHE_DIR": str(cache)}),
    ):
        env = {**os.environ, **env}
        if label.startswith("warm"):  # fill the cache first
            subprocess.run(cmd, env=env, capture_output=True, check=True)
        t0 = time.perf_counter()
        subprocess.run(cmd, env=env, capture_output=True, check=True)
        out[label] = time.perf_counter() - t0
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--designs", type=int, default=100_000)
    parser.add_argument("--quick", action="store_true", help="fewer designs everywhere")
    args = parser.parse_args()
    n_big = 10_000 if args.quick else args.designs
    print(f"jax {jax.__version__}, {os.cpu_count()} CPU(s), devices {jax.devices()}")
    ref_designs = designs(ACCURACY_DESIGNS)
    print("reference: scipy Radau rtol 1e-10 ...", flush=True)
    ref = radau_positions(ref_designs)
    print("loosest setting of each tool that keeps the error within 1e-4 m:")
    rows = []
    chunk = min(20_000, n_big)
    steps = (1e-2, 5e-3, 4e-3, 2.5e-3, 2e-3, 1e-3)
    dt, _ = loosest(
        "caterjax dt", lambda d: caterjax_sweep(d, jnp.float32, 4), steps, ref_designs, ref
    )
    for dtype, label in ((jnp.float32, "float32"), (jnp.float64, "float64")):
        for batched, how in ((True, "simulate_batch"), (False, "vmap")):
            sweep = caterjax_sweep(dt, dtype, chunk, batched)
            measure(
                f"caterjax {how} dt={dt:g} {label}", sweep, n_big, ref_designs, ref, rows
            )
    n_diffrax = 64 if args.quick else 256
    rtols = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7)
    for solver in (diffrax.Tsit5(), diffrax.Kvaerno5()):
        label = f"diffrax {type(solver).__name__} rtol"
        rtol, sweep = loosest(
            label, lambda r, s=solver: diffrax_sweep(s, r), rtols, ref_designs, ref
        )
        measure(
            f"{label} {rtol:g}, PID, vmapped", sweep, n_diffrax, ref_designs, ref, rows, 1
        )
    for method in ("LSODA", "Radau"):
        label = f"scipy {method} rtol"
        rtol, sweep = loosest(
            label, lambda r, m=method: scipy_sweep(m, r), rtols, ref_designs, ref
        )
        measure(
            f"{label} {rtol:g}, loop", sweep, ACCURACY_DESIGNS, ref_designs, ref, rows, 1
        )

    best = rows[0][3]
    print("\nSweep of the default 6 s crawl; error = max |final position - Radau| (m)")
    head = f"{'tool':52s} {'designs':>8s} {'error':>8s} {'designs/s':>11s}"
    print(f"{head} {'caterjax f32 batch / tool':>26s}")
    for name, n, err, rate in rows:
        flag = "" if err <= TOL else "  (misses 1e-4 m)"
        print(f"{name:52s} {n:8d} {err:8.1e} {rate:11.1f} {best / rate:26.1f}{flag}")
    diffrax_best = max(rate for name, _, _, rate in rows if name.startswith("diffrax"))
    print(
        f"\ncaterjax float32: 100,000 designs in {100_000 / best:.2f} s after compilation"
        f" (target <= 10 s); {best / diffrax_best:.0f}x the fastest diffrax"
        " (target >= 50x)"
    )
    n, t_f, t_g, t_r = gradient_cost()
    print(
        f"\nfit-loss gradient, {n} parameters (crawl 6 s, dt 1e-2): forward run"
        f" {t_f * 1e3:.2f} ms; forward-mode gradient {t_g * 1e3:.2f} ms"
        f" ({t_g / t_f:.1f}x, target <= 4x); reverse mode {t_r * 1e3:.2f} ms"
        f" ({t_r / t_f:.1f}x)"
    )
    for name, seconds in compile_times().items():
        print(
            f"compilation, {name} model (6 s, default step): {seconds:.2f} s, target <= 3 s"
        )
    for label, seconds in fit_wall_times().items():
        print(
            f"caterjax fit fit/prototype_lift.toml, {label}: {seconds:.1f} s wall"
            " (target <= 15 s)"
        )


if __name__ == "__main__":
    main()
