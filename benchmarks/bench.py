"""Speed and accuracy of caterjax against scipy and diffrax, side by side in one run.

    python benchmarks/bench.py [--designs 100000] [--chunk 20000] [--repeats 3]
                               [--check 10000] [--quick] [--sweep-only] [--t-end 6]

The task: the 6 s crawl (two segments, instant activation) over random designs with
k_E_hot, k_C_hot in [5, 20] N/m, delta_E in [0.05, 0.15] m and mu_off in [0.05, 0.2].
Accuracy: final positions against scipy Radau at rtol 1e-10 on ACCURACY_DESIGNS (50)
random designs of that space, and on --check (10,000) more against ARS(2,2,2) at
2.5e-5 s in float64 (whose own error against Radau on the 50 is printed). caterjax is
run with each of SCHEME_NAMES (ARS(2,2,2), the default, and the exact friction flow,
docs/model.md 8.6), with the tolerance mechanism (`simulate_batch_to_tol`, tol =
1e-4 m: every design's step-doubling error estimate within tol, only the designs that
need it re-run at halved steps) and at the loosest fixed step whose error on both sets
is within 1e-4 m, in float32 and float64; diffrax Tsit5 (PID, vmapped, float64) at the
loosest rtol whose error on both sets is within 1e-4 m. Also: the error estimate's
cost against a plain fixed-step run (the two timed in turn within each repeat), and
the fixed-step rows timed in turn with diffrax (their ratios free of the load's drift
over the run).
Throughput is designs per second after compilation, median of --repeats runs (the
machine is shared: compare ratios measured in one run), caterjax in calls of --chunk
designs (a batched step costs less per design in larger batches: see CHUNK), diffrax
in one call of 1,024. Every
batched run, caterjax's and diffrax's, is split over one CPU device per core (as the
command line does; XLA_FLAGS=--xla_force_host_platform_device_count=1 for one device).
Without --sweep-only also: the gradient of a fit loss, compilation time per model, and
`caterjax fit fit/prototype_lift.toml` end to end.
Needs the `bench` extra (scipy, diffrax).
"""

from __future__ import annotations

import argparse
import itertools
import math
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

import caterjax as cj  # noqa: E402
from caterjax.cli.main import one_device_per_core  # noqa: E402
from caterjax.solvers import split_over  # noqa: E402
from caterjax.solvers.schemes import SCHEMES  # noqa: E402
from caterjax.solvers.tolerance import MAX_REFINEMENTS as MAX_LEVELS  # noqa: E402

# One CPU device per core, as `caterjax` on the command line gives itself (unless
# XLA_FLAGS sets the count; XLA_FLAGS=--xla_force_host_platform_device_count=1 for one):
# every batched run, caterjax's and diffrax's alike, is split over all of them.
one_device_per_core()

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import reference  # noqa: E402  (the independent numpy model of the tests)
from crawl_space import NAMES, SAMPLE, TOL, designs  # noqa: E402  (the task)

T_END = 6.0
ACCURACY_DESIGNS = 50
# The larger check: CHECK_DESIGNS (--check) random designs of another seed against
# ARS(2,2,2) at FINE_DT in float64 (its error against Radau on the 50 is printed). On
# 50 designs alone `exact_flow` passes at 4e-3 s, which 25 of 1,000 miss; on 1,000
# (until 2026-12-24) at 0.1/36 s (9.2e-5 m), which 2 of 10,000 more miss (1.07e-4 m).
CHECK_DESIGNS, CHECK_SEED, FINE_DT = 10_000, 2, 2.5e-5
# The fixed steps tried, loosest first: SAMPLE / k, each a divisor of SAMPLE and of
# t_phase (1 s), 11-14 % apart where the loosest passing step lies (until 2026-12-24
# 4e-3, 3.125e-3, 2.5e-3: 25 % apart, which can leave a tool a step short of its
# loosest setting; diffrax's rtols below were refined alike).
FIXED_STEPS = tuple(SAMPLE / k for k in (25, 28, 32, 36, 40, 50, 100, 200, 400))
# diffrax's rtols, loosest first: 1.25-1.5x apart from 5e-4 to 1e-6 (Tsit5 is fifth
# order, so its steps are at most 1.09x apart there, finer than FIXED_STEPS). On the
# 10,050 designs its error is not monotone in rtol: 2.1e-3 m at 3e-5, 5.5e-4 m at 1e-5
# (2026-12-24; benchmarks/diffrax_loosest.py searches below 1e-5 alone)
RTOLS = (1e-2, 3e-3, 1e-3, 5e-4, 3e-4, 2e-4, 1.5e-4, 1e-4, 7e-5, 5e-5, 4e-5, 3e-5)
RTOLS += (2e-5, 1e-5, 7e-6, 5e-6, 3e-6, 2e-6, 1.5e-6, 1e-6, 5e-7)
# Tsit5's loosest rtol within 1e-4 m on the 10,050 designs of both sets (2026-12-24,
# benchmarks/diffrax_loosest.py; 3e-5, the loosest on 1,050, is 2.1e-3 m off on one):
# the baseline's setting for the scripts that do not search it themselves
TSIT5_LOOSEST_RTOL = 3e-6
REPEATS = 3
# Designs per caterjax call. A batched step's cost per design falls with the batch up to
# about 20,000, as XLA's CPU kernels spread large arrays over both cores and share their
# fixed overhead: measured (2026-12-17, 6 s crawl, float32, median of 3, one process per
# step) at dt 1e-3 s 50.5, 47.6, 38.2, 29.4, 21.6, 23.1 ns per design-step at 2,000,
# 5,000, 10,000, 20,000, 50,000, 100,000 designs; at dt 2.5e-4 s 42.2, 28.8, 33.6 ns at
# 2,000, 20,000, 50,000 (one device; split over 2 devices, exact_flow's rate at 2.5e-3 s
# was the same from 4,000 to 100,000 designs, 2026-12-18). On one device diffrax's
# vmapped rate does not depend on the batch (105-109 designs/s at 256, 1,024, 4,096
# designs, rtol 3e-5); on two it does (see n_diffrax).
CHUNK = 20_000
# the schemes compared (caterjax.solvers.SCHEMES): the default and the exact friction flow
SCHEME_NAMES = ("ars222", "exact_flow")


def params_of(d) -> cj.CrawlParams:
    return cj.CrawlParams(**{k: float(x) for k, x in zip(NAMES, d, strict=True)})


def padded_to_devices(n: int) -> int:
    """n rounded up to a multiple of the device count (a split batch's size)."""
    return -(-n // jax.local_device_count()) * jax.local_device_count()


def padded(rows: np.ndarray, size: int) -> np.ndarray:
    """rows (n, ...) padded to size rows with copies of the last."""
    return np.concatenate([rows, np.repeat(rows[-1:], size - len(rows), 0)])


def median_time(fn, repeats=REPEATS) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _radau_one(job):
    d, t_end = job
    rhs = reference.crawl_rhs_fast(params_of(d).as_dict(), 2)
    t0 = time.perf_counter()
    y = reference.solve(rhs, np.zeros(4), t_end).y[:2, -1]
    return y, time.perf_counter() - t0


def radau_positions(ds) -> tuple[np.ndarray, float]:
    """Final positions by Radau rtol 1e-10 (two processes), and seconds per design."""
    from multiprocessing import get_context

    with get_context("spawn").Pool(2) as pool:
        out = pool.map(_radau_one, [(d, T_END) for d in ds])
    return np.array([y for y, _ in out]), float(np.median([s for _, s in out]))


# --- caterjax -----------------------------------------------------------------------


def caterjax_sweep(dt, dtype, chunk, tol=None, estimate=False, scheme="ars222"):
    """caterjax on chunks of designs with simulate_batch: at fixed dt (with or without
    the error estimate), or with `tol` (simulate_batch_to_tol: every design's error
    estimate within tol, refining only the designs that need it), with the scheme of
    that name. Returns (sweep, stats): stats["refined"] counts designs re-run at a
    smaller step in the last call."""
    model, base = cj.CrawlModel(), cj.CrawlParams()
    scheme = SCHEMES[scheme]
    every = round(SAMPLE / dt)  # the error estimate compares the runs at these samples
    stats = {}
    place = split_over(jax.local_devices())

    @jax.jit
    def run(block):
        p = base.replace(**{k: block[:, j] for j, k in enumerate(NAMES)})
        traj = cj.simulate_batch(
            model, p, T_END, dt, save_every=every, dtype=dtype, estimate_error=estimate,
            scheme=scheme,
        )  # fmt: skip
        # the estimate is returned, so XLA cannot drop it as unused: measured with only
        # the displacement returned, an estimate "cost" 0.97-1.02x the plain run
        return cj.displacement(traj), traj.err_est

    def run_tol(block):
        p = base.replace(**{k: block[:, j] for j, k in enumerate(NAMES)})
        traj = cj.simulate_batch_to_tol(
            model, p, T_END, dt, tol=tol, save_every=every, dtype=dtype, scheme=scheme,
            devices=jax.local_devices(),
        )  # fmt: skip
        stats["refined"] = stats.get("refined", 0) + int(np.sum(traj.h < 0.75 * dt))
        stats["missed"] = stats.get("missed", 0) + int(np.sum(~traj.checks["tol"]))
        # a design flagged as missing tol is reported as such, not as a result
        return np.where(traj.checks["tol"][:, None], cj.displacement(traj), np.nan)

    def sweep(ds):
        stats.clear()
        parts = []
        # the accuracy designs are not padded to a chunk, only to the devices
        size = padded_to_devices(min(chunk, len(ds)))
        for i in range(0, len(ds), size):
            block = padded(np.asarray(ds[i : i + size], dtype), size)  # one shape
            parts.append(run(place(block))[0] if tol is None else run_tol(block))
        return jnp.concatenate(parts)[: len(ds)]

    return sweep, stats


def reference_sets(n_check: int):
    """The two accuracy sets, ((designs, final positions) of the ACCURACY_DESIGNS by
    Radau, the same of n_check designs of CHECK_SEED by ARS(2,2,2) at FINE_DT in
    float64), and Radau's seconds per design; prints their cost and agreement."""
    ref_designs = designs(ACCURACY_DESIGNS)
    print(
        f"reference: scipy Radau rtol 1e-10 on {ACCURACY_DESIGNS} designs ...", flush=True
    )
    t0 = time.perf_counter()
    ref, radau_s = radau_positions(ref_designs)
    print(f"  {time.perf_counter() - t0:.0f} s; {radau_s:.2f} s per design (median)")
    check_designs = designs(n_check, seed=CHECK_SEED)
    fine = caterjax_sweep(FINE_DT, jnp.float64, n_check)[0]
    err_fine = float(np.max(np.abs(np.asarray(fine(ref_designs)) - ref)))
    print(
        f"larger check: {n_check} designs against ARS(2,2,2) at {FINE_DT:g} s, float64,"
        f" which is within {err_fine:.1e} m of Radau on the {ACCURACY_DESIGNS}",
        flush=True,
    )
    refs = ((ref_designs, ref), (check_designs, np.asarray(fine(check_designs))))
    return refs, radau_s


# --- diffrax ------------------------------------------------------------------------


def diffrax_terms(imex: bool = False):
    """The task's right-hand side for diffrax, y = (x1, x2, v1, v2), args the design
    (k_E_hot, k_C_hot, delta_E, mu_off): one ODETerm, or with imex the MultiTerm of
    the non-stiff part (springs, damping) and the stiff friction that IMEX solvers
    (KenCarp) take in that order."""
    p0 = cj.CrawlParams()
    g, w, period = 9.81, p0.w, 2 * p0.t_phase

    def box(t, t_on, t_off):
        tau = jnp.mod(t, period)
        return sum(
            jax.nn.sigmoid((tau + k * period - t_on) / w)
            - jax.nn.sigmoid((tau + k * period - t_off) / w)
            for k in (-1, 0, 1)
        )

    def forces(t, y, args):
        """(link force F on segment 1, friction forces R1, R2), N."""
        k_E_hot, k_C_hot, delta_E, mu_off = args
        x1, x2, v1, v2 = y
        a_E, a_C = box(t, 0.0, p0.t_phase), box(t, p0.t_phase, period)
        k_E = p0.k_E_cold + a_E * (k_E_hot - p0.k_E_cold)
        k_C = p0.k_C_cold + a_C * (k_C_hot - p0.k_C_cold)
        e = x1 - x2
        F = -k_E * (e - a_E * delta_E) - k_C * (e - a_C * p0.delta_C) - p0.b * (v1 - v2)
        mu1 = mu_off + (p0.mu_on - mu_off) * a_C  # segment 1 anchored in phase B
        mu2 = mu_off + (p0.mu_on - mu_off) * a_E  # segment 2 anchored in phase A
        R1 = mu1 * p0.m * g * jnp.tanh(v1 / p0.v_s)
        R2 = mu2 * p0.m * g * jnp.tanh(v2 / p0.v_s)
        return F, R1, R2

    def rhs(t, y, args):
        F, R1, R2 = forces(t, y, args)
        return jnp.stack([y[2], y[3], (F - R1) / p0.m, (-F - R2) / p0.m])

    if not imex:
        return diffrax.ODETerm(rhs)

    def links(t, y, args):
        F = forces(t, y, args)[0]
        return jnp.stack([y[2], y[3], F / p0.m, -F / p0.m])

    def friction(t, y, args):
        _, R1, R2 = forces(t, y, args)
        zero = jnp.zeros_like(R1)
        return jnp.stack([zero, zero, -R1 / p0.m, -R2 / p0.m])

    return diffrax.MultiTerm(diffrax.ODETerm(links), diffrax.ODETerm(friction))


def diffrax_sweep(solver, rtol, imex: bool = False, controller=None):
    """Final positions (n, 2) of designs (n, 4) by diffrax's `solver` (vmapped, float64,
    split over the devices), at rtol with atol = rtol * 1e-3 (PID, or `controller`)."""
    term = diffrax_terms(imex)
    controller = controller or diffrax.PIDController(rtol=rtol, atol=rtol * 1e-3)

    @jax.jit
    def run(ds):
        def one(d):
            sol = diffrax.diffeqsolve(
                term,
                solver,
                0.0,
                T_END,
                1e-4,
                jnp.zeros(4),
                args=tuple(d),
                stepsize_controller=controller,
                max_steps=400_000,
                saveat=diffrax.SaveAt(t1=True),
            )
            return sol.ys[-1, :2]

        return jax.vmap(one)(ds)

    place = split_over(jax.local_devices())
    return lambda ds: run(place(padded(np.asarray(ds), padded_to_devices(len(ds)))))[
        : len(ds)
    ]


def max_error(sweep, refs) -> tuple[float, float, int]:
    """(max error on the Radau designs, on the larger check, both over the designs with
    a result; designs without one, flagged as missing the tolerance) for refs =
    ((designs, positions) of the Radau references, of the larger check)."""
    out, flagged = [], 0
    for ref_designs, ref_positions in refs:
        err = np.abs(np.asarray(sweep(ref_designs)) - ref_positions)
        missing = np.isnan(err).any(axis=1)
        flagged += int(np.sum(missing))
        out.append(float(np.nanmax(err)) if not missing.all() else float("nan"))
    return out[0], out[1], flagged


def loosest(label, make, settings, refs):
    """The first (loosest) setting whose sweep meets TOL on both reference sets, its
    sweep, and True; or the last setting, its sweep, and False when none does."""
    for setting in settings:
        sweep = make(setting)
        err, err_check, _ = max_error(sweep, refs)
        print(
            f"  {label} at {setting:g}: error {err:.1e} m ({ACCURACY_DESIGNS} Radau),"
            f" {err_check:.1e} m (larger check)",
            flush=True,
        )
        if max(err, err_check) <= TOL:
            return setting, sweep, True
    return setting, sweep, False


def measure(name, sweep, n_designs, refs, rows, repeats):
    return measure_together({name: sweep}, n_designs, refs, rows, repeats)[name]


def seconds_in_turn(runs, repeats) -> dict[str, float]:
    """runs: name -> (sweep, designs). Each is compiled for its designs' shape (and
    refinements) by a first call, then all are timed in turn within each of `repeats`
    rounds, so that a change of the shared machine's load falls on all alike. Returns
    name -> median seconds."""
    for sweep, ds in runs.values():
        jax.block_until_ready(sweep(ds))
    times = {name: [] for name in runs}
    for _ in range(repeats):
        for name, (sweep, ds) in runs.items():
            times[name].append(median_time(lambda s=sweep, d=ds: s(d), 1))
    return {name: statistics.median(t) for name, t in times.items()}


def print_rates_in_turn(runs, repeats) -> dict[str, float]:
    """runs: name -> (sweep, designs); the first is the baseline. Times them in turn
    (`seconds_in_turn`, on `designs(n, seed=1)`), prints each one's designs/s and its
    ratio to the baseline in the same rounds, and returns name -> designs/s."""
    seconds = seconds_in_turn(
        {n: (sweep, designs(k, seed=1)) for n, (sweep, k) in runs.items()}, repeats
    )
    rates = {n: runs[n][1] / t for n, t in seconds.items()}
    base = rates[next(iter(runs))]
    for n, rate in rates.items():
        print(f"  {n:56s} {rate:10.1f} designs/s {rate / base:7.1f}x", flush=True)
    return rates


def measure_together(sweeps, n_designs, refs, rows, repeats):
    """Rows for several sweeps (name -> sweep) timed in turn within each repeat, so a
    change of the shared machine's load falls on all of them alike: their ratio is
    what one pass measures. Returns name -> median seconds."""
    ds = designs(n_designs, seed=1)
    errors = {n: max_error(s, refs) for n, s in sweeps.items()}
    times = seconds_in_turn({n: (s, ds) for n, s in sweeps.items()}, repeats)
    out = {}
    for name, (err, err_check, flagged) in errors.items():
        out[name] = seconds = times[name]
        rows.append((name, n_designs, err, err_check, n_designs / seconds, flagged))
        print(
            f"  {name}: {n_designs} designs in {seconds:.3f} s, error {err:.1e} m"
            f" (Radau), {err_check:.1e} m (larger check); {flagged} of the reference"
            " designs flagged",
            flush=True,
        )
    return out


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
    parser.add_argument("--chunk", type=int, default=CHUNK, help="designs per call")
    parser.add_argument(
        "--repeats", type=int, default=REPEATS, help="timed runs per setting (median)"
    )
    parser.add_argument(
        "--check",
        type=int,
        default=CHECK_DESIGNS,
        help="designs of the larger accuracy check (against ARS(2,2,2) at 2.5e-5 s)",
    )
    parser.add_argument("--quick", action="store_true", help="fewer designs everywhere")
    parser.add_argument(
        "--sweep-only",
        action="store_true",
        help="only the accuracy and sweep comparison (no gradient, compile, fit timings)",
    )
    parser.add_argument(
        "--t-end", type=float, default=6.0, help="horizon, s (default 6: the task)"
    )
    args = parser.parse_args()
    for name in ("designs", "chunk", "repeats", "check"):
        value = getattr(args, name)
        if value < 1:
            parser.error(f"--{name} = {value} is not allowed: it must be >= 1")
    if not (math.isfinite(args.t_end) and args.t_end > 0):
        parser.error(f"--t-end = {args.t_end} is not allowed: it must be > 0 (s)")
    global T_END
    T_END = args.t_end
    n_big = 10_000 if args.quick else args.designs
    print(f"jax {jax.__version__}, {os.cpu_count()} CPU(s), devices {jax.devices()}")
    print(f"load: {os.getloadavg()}")
    n_check = 100 if args.quick else args.check
    refs, radau_s = reference_sets(n_check)
    rows = []
    chunk, repeats = min(args.chunk, n_big), args.repeats
    fixed_rows, fixed_sweeps = {}, {}
    for scheme in SCHEME_NAMES:
        print(f"caterjax {scheme}, fixed step, float32: error on the reference designs")
        fixed_dt, _, met = loosest(
            "dt",
            lambda dt, s=scheme: caterjax_sweep(
                dt, jnp.float32, ACCURACY_DESIGNS, scheme=s
            )[0],
            FIXED_STEPS,
            refs,
        )
        which = "loosest within 1e-4 m" if met else "smallest tried"
        for dtype, label in ((jnp.float32, "f32"), (jnp.float64, "f64")):
            name = f"{scheme} fixed dt={fixed_dt:g} {label} ({which})"
            sweep = caterjax_sweep(fixed_dt, dtype, chunk, scheme=scheme)[0]
            measure(name, sweep, n_big, refs, rows, repeats)
            fixed_rows[scheme, label] = rows[-1]
            fixed_sweeps[scheme, label] = sweep
    print("cost of the error estimate, float32, dt 1e-3 (the two timed in turn):")
    plain, with_est = measure_together(
        {
            "caterjax fixed dt=1e-3 f32 (no estimate)": caterjax_sweep(
                1e-3, jnp.float32, chunk
            )[0],
            "caterjax fixed dt=1e-3 f32 + err_est": caterjax_sweep(
                1e-3, jnp.float32, chunk, estimate=True
            )[0],
        },
        n_big,
        refs,
        rows,
        repeats,
    ).values()
    print(f"  the error estimate costs {with_est / plain:.2f}x the plain run")
    print(f"caterjax with tol = {TOL:g} m (simulate_batch_to_tol), by starting step:")
    tol_rows = {}
    for scheme in SCHEME_NAMES:
        for dtype, label in ((jnp.float32, "f32"), (jnp.float64, "f64")):
            for dt in (2e-3, 1e-3):
                sweep, stats = caterjax_sweep(dt, dtype, chunk, tol=TOL, scheme=scheme)
                name = f"{scheme} tol=1e-4 start dt={dt:g} {label}"
                measure(name, sweep, n_big, refs, rows, repeats)
                print(
                    f"    refined {stats.get('refined', 0)} of {n_big}, estimate above"
                    f" tol after {MAX_LEVELS} halvings: {stats.get('missed', 0)}"
                )
                tol_rows.setdefault((scheme, label), []).append(
                    (*rows[-1], stats.get("missed", 0))
                )
    # split over 2 devices diffrax ran 117 designs/s at 256 designs and 188-201/s at 512
    # to 2,048 (2026-12-18): its batch must be large enough for the devices too
    n_diffrax = 128 if args.quick else 1024
    solver = diffrax.Tsit5()
    label = "diffrax Tsit5 rtol"
    rtol, sweep, _ = loosest(label, lambda r: diffrax_sweep(solver, r), RTOLS, refs)
    measure(f"{label} {rtol:g}, PID, vmapped f64", sweep, n_diffrax, refs, rows, repeats)
    diffrax_rate = rows[-1][4]
    # the rows above are timed one after another over the run's 45-54 minutes, in which
    # the shared machine's load drifts (diffrax, timed last, ran 149-205 designs/s in
    # three whole runs): the headline ratios again, timed in turn
    print(f"the fixed-step rows and diffrax, timed in turn, median of {repeats}:")
    in_turn = {f"{label} {rtol:g}, float64": (sweep, n_diffrax)}
    in_turn |= {row[0]: (fixed_sweeps[key], n_big) for key, row in fixed_rows.items()}
    print_rates_in_turn(in_turn, repeats)
    rows.append(
        (
            "scipy Radau rtol 1e-10 (the reference), loop",
            ACCURACY_DESIGNS,
            0.0,
            float("nan"),
            1 / radau_s,
            0,
        )
    )

    print(f"\nSweep of the {T_END:g} s crawl over {', '.join(NAMES)};")
    print(
        f"error = max |final position - reference| (m): Radau on the {ACCURACY_DESIGNS}"
        f" designs, and the larger check ({n_check} designs, ARS(2,2,2) at {FINE_DT:g}"
        " s), over those not flagged as missing tol (flagged: how many were);"
        f" {jax.local_device_count()} device(s)"
    )
    head = f"{'tool':46s} {'designs':>8s} {'error':>8s} {'check':>8s} {'flagged':>8s}"
    print(f"{head} {'designs/s':>11s} {'/ diffrax':>10s}")
    for name, n, err, err_check, rate, flagged in rows:
        flag = "" if not max(err, err_check) > TOL else "  (misses 1e-4 m)"
        print(
            f"{name:46s} {n:8d} {err:8.1e} {err_check:8.1e} {flagged:8d} {rate:11.1f}"
            f" {rate / diffrax_rate:10.1f}{flag}"
        )
    for scheme, (label, target) in itertools.product(
        SCHEME_NAMES, (("f32", 100), ("f64", 40))
    ):
        row = fixed_rows[scheme, label]
        held = "within" if max(row[2], row[3]) <= TOL else "NOT within"
        print(
            f"{scheme} {label} at a fixed step {held} 1e-4 m on the"
            f" {ACCURACY_DESIGNS + n_check} checked designs ({row[0]}): 100,000 designs in"
            f" {100_000 / row[4]:.2f} s; {row[4] / diffrax_rate:.0f}x diffrax Tsit5"
            " (no per-design guarantee)"
        )
        good = [r for r in tol_rows[scheme, label] if max(r[2], r[3]) <= TOL]
        if not good:
            print(f"{scheme} {label} with tol: no start step met 1e-4 m on the references")
            continue
        best = max(good, key=lambda r: r[4])
        print(
            f"{scheme} {label} with tol 1e-4 m, every design within it or flagged"
            f" ({best[0]}): 100,000 designs in"
            f" {100_000 / best[4]:.2f} s after compilation; {best[4] / diffrax_rate:.0f}x"
            f" diffrax Tsit5 (target >= {target}x{', <= 10 s' if label == 'f32' else ''});"
            f" {best[6]} of {n_big} flagged as missing it"
        )
    print(f"load: {os.getloadavg()}")
    if args.sweep_only:
        return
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
