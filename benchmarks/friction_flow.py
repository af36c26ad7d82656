"""What limits the crawl's step: an experiment, not a caterjax scheme.

    python benchmarks/friction_flow.py [--designs 200] [--batch 20000]

(about 22 minutes on 2 cores, most of it the 256-substep runs; needs no extra.)

On random designs of the benchmark's space (bench.py: the 6 s two-segment instant
crawl, k_E_hot, k_C_hot in [5, 20] N/m, delta_E in [0.05, 0.15] m, mu_off in
[0.05, 0.2]) it compares, in float64, the final and sampled positions (every 0.1 s) of
three schemes against ARS(2,2,2) at 2.5e-5 s (which agrees with scipy Radau on
bench.py's 50 designs):

- ars222: caterjax's default scheme;
- frozen-load midpoint + BE substeps: the link forces are evaluated at the start and
  at a midpoint predictor and held over the step; the velocity then follows
  v' = A + friction(v) with that frozen load A, integrated by m backward-Euler
  substeps (positions by the trapezoid of the step's end velocities);
- frozen-load midpoint + exact flow: the same, with the frozen-load flow solved
  exactly (docs/model.md 8.4.1: the closed-form travel time of
  u' = kappa (alpha - tanh u), inverted by Newton from the backward-Euler solution).

It also runs ARS(2,2,2) on a grid fine only around the gait's switches (every t_phase,
the magnets and heaters; 0.1 s before to 0.2 s after each) and coarse elsewhere, to show
that the error is not made at the switches alone. It then times ars222 and the exact
flow in float32 on --batch designs (ns per design-step, median of 3 after
compilation). It shows that the error comes from the
friction's sign switch inside a step, and that solving it exactly costs too much per
step to pay for itself (docs/model.md 8.4.1).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from crawl_space import SAMPLE, TOL, columns, designs  # noqa: E402  (bench.py's task)

import caterjax as cj  # noqa: E402
from caterjax.models.crawl.model import solve_friction  # noqa: E402
from caterjax.models.parameters import G_GRAVITY  # noqa: E402
from caterjax.models.state import State, like  # noqa: E402
from caterjax.solvers.ars222 import ARS222  # noqa: E402

T_END = 6.0  # s
SEED = 1  # of the accuracy designs (bench.py's 50 are seed 0)
NEWTON = 10  # iterations of the exact flow (with 6, one design in 200 is 1.05e-4 m off)


def friction_scale(params, d, v):
    """mu_i(t) g (m/s^2), shaped like v: the crawl model's friction law (docs/model.md
    3)."""
    return (params.mu_off + (params.mu_on - params.mu_off) * like(d[0], v)) * G_GRAVITY


def flow_substeps(m):
    def flow(model, params, d, q, v, A, h):
        for _ in range(m):
            v = model.implicit_solve(d, q, v + (h / m) * A, h / m, params)
        return v

    return flow


def flow_exact(model, params, d, q, v, A, h):
    """v(h) of v' = A - c tanh(v / v_s) (c = mu g): in u = v / v_s and time kappa t
    (kappa = c / v_s) the travel time from u0 to u under alpha = A / c is
        Phi(u) = (ln|y0| - ln|y|) / (1 - alpha^2) + (sp(2 u0) - sp(2 u)) / (2 (1 - alpha))
                 + (sp(-2 u0) - sp(-2 u)) / (2 (1 + alpha)),   y = alpha - tanh u,
    sp the softplus. Newton on Phi(u) = kappa h from the backward-Euler solution, in u,
    or in w = ln|y| once an iterate would pass the equilibrium (sticking)."""
    c = friction_scale(params, d, v)
    u0, tau = v / params.v_s, c * h / params.v_s
    eps = jnp.sqrt(jnp.finfo(v.dtype).eps)  # keep |alpha| off 1, where Phi is 0/0
    al = A / c
    near = jnp.abs(jnp.abs(al) - 1) < eps
    al = jnp.where(near, jnp.sign(al) * jnp.where(jnp.abs(al) < 1, 1 - eps, 1 + eps), al)
    y0 = al - jnp.tanh(u0)
    sgn, stick = jnp.sign(y0), jnp.abs(al) < 1

    def phi(u, lny):
        sp = lambda x: jnp.logaddexp(x, 0.0)  # noqa: E731
        return (
            (jnp.log(jnp.abs(y0)) - lny) / (1 - al**2)
            + (sp(2 * u0) - sp(2 * u)) / (2 * (1 - al))
            + (sp(-2 * u0) - sp(-2 * u)) / (2 * (1 + al))
        )

    u = solve_friction(u0 + tau * al, tau, 1 / G_GRAVITY, 1.0)
    y = al - jnp.tanh(u)
    wmode = stick & (jnp.abs(y) < 0.5 * (1 - jnp.abs(al)))
    lny = jnp.log(jnp.abs(y))
    for _ in range(NEWTON):
        r = tau - phi(u, lny)
        un = u + r * (al - jnp.tanh(u))
        wmode = wmode | (stick & (jnp.sign(al - jnp.tanh(un)) != sgn))
        wn = lny - r / jnp.cosh(u) ** 2
        u = jnp.where(wmode, jnp.arctanh(al - sgn * jnp.exp(wn)), un)
        lny = jnp.where(wmode, wn, jnp.log(jnp.abs(al - jnp.tanh(u))))
    return u * params.v_s


@dataclasses.dataclass(frozen=True)
class FrozenLoadMidpoint:
    """Second order in the link forces; the friction as exact as `flow` is."""

    flow: object
    name = "frozen_load_midpoint"
    order = 2

    def unsupported(self, model):
        return None

    def stage_times(self, t, h):
        return t, t + 0.5 * h

    def step(self, model, params, drives, y, h):
        d1, d2 = drives
        a1, r1 = model.explicit_rates(d1, y, params)
        v_mid = self.flow(model, params, d1, y.q, y.v, a1, 0.5 * h)
        mid = State(y.q + 0.25 * h * (y.v + v_mid), v_mid, y.T + 0.5 * h * r1)
        a2, r2 = model.explicit_rates(d2, mid, params)
        v1 = self.flow(model, params, d2, y.q, y.v, a2, h)
        dq = 0.5 * h * (y.v + v1)
        return State(y.q + dq, v1, y.T + h * r2), (dq, h * r2)


def switch_grid(fine, coarse, before=0.1, after=0.2):
    """(step start times, steps, index of the last step of each 0.1 s sample) over
    T_END: a sample interval is split into steps of `fine` s if it overlaps [switch -
    before, switch + after] for a gait switch (every 1 s: the default t_phase), else of
    `coarse` s."""
    starts, steps, last = [], [], []
    per_switch = round(1.0 / SAMPLE)  # sample intervals from one switch to the next
    lo, hi = round(before / SAMPLE), round(after / SAMPLE)  # in sample intervals
    for i in range(round(T_END / SAMPLE)):
        a = i * SAMPLE
        offset = (i + lo) % per_switch - lo  # intervals since the nearest switch before
        n = round(SAMPLE / (fine if -lo <= offset < hi else coarse))
        starts += [a + j * SAMPLE / n for j in range(n)]
        steps += [SAMPLE / n] * n
        last.append(len(starts) - 1)
    return np.array(starts), np.array(steps), np.array(last)


def positions_on_grid(params, grid):
    """ARS(2,2,2) positions at the samples of `grid` (switch_grid), float64, (designs,
    samples after the start, segments)."""
    starts, steps, last = grid
    model, scheme = cj.CrawlModel(), ARS222()

    def one(p):
        def step(y, th):
            t, h = th
            drives = tuple(model.drive(s, p) for s in scheme.stage_times(t, h))
            y = scheme.step(model, p, drives, y, h)[0]
            return y, y.q

        y0 = model.initial_state(p, jnp.float64)
        return jax.lax.scan(step, y0, (jnp.asarray(starts), jnp.asarray(steps)))[1][last]

    axes = jax.tree.map(lambda x: 0 if jnp.ndim(x) else None, params)
    return jax.jit(jax.vmap(one, in_axes=(axes,)))(params)


def params_of(ds):
    return cj.CrawlParams(**columns(ds))


def positions(params, dt, scheme=None, dtype=jnp.float64):
    every = round(SAMPLE / dt)
    traj = cj.simulate_batch(
        cj.CrawlModel(), params, T_END, dt, save_every=every, dtype=dtype, scheme=scheme
    )
    return traj.q


def ns_per_design_step(params, n, dt, scheme):
    run = jax.jit(lambda p: positions(p, dt, scheme, jnp.float32))
    jax.block_until_ready(run(params))
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        jax.block_until_ready(run(params))
        times.append(time.perf_counter() - t0)
    return statistics.median(times) / (n * round(T_END / dt)) * 1e9


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--designs", type=int, default=200)
    parser.add_argument("--batch", type=int, default=20_000)
    args = parser.parse_args()
    for name, value in (("designs", args.designs), ("batch", args.batch)):
        if value < 1:
            parser.error(f"--{name} = {value} is not allowed: it must be >= 1")
    params = params_of(designs(args.designs, SEED))
    ref = np.asarray(positions(params, 2.5e-5))
    schemes = {
        "ars222": None,
        "frozen-load midpoint, 16 BE substeps": FrozenLoadMidpoint(flow_substeps(16)),
        "frozen-load midpoint, 256 BE substeps": FrozenLoadMidpoint(flow_substeps(256)),
        "frozen-load midpoint, exact flow": FrozenLoadMidpoint(flow_exact),
    }
    print(f"{args.designs} designs, float64, error of the positions every 0.1 s (m)")
    print(f"{'scheme':40s} {'dt (s)':>7s} {'worst':>8s} {'median':>8s} {'> 1e-4':>6s}")
    for name, scheme in schemes.items():
        for dt in (4e-3, 2e-3, 1e-3):
            err = np.abs(np.asarray(positions(params, dt, scheme)) - ref).max(axis=(1, 2))
            print(
                f"{name:40s} {dt:7.0e} {err.max():8.1e} {np.median(err):8.1e}"
                f" {int((err > TOL).sum()):6d}",
                flush=True,
            )
    print("ars222 on a grid fine only around the gait's switches (-0.1 s, +0.2 s)")
    for fine, coarse in ((2.5e-4, 2.5e-4), (2.5e-4, 2e-3), (2.5e-4, 1e-3)):
        grid = switch_grid(fine, coarse)
        q = np.asarray(positions_on_grid(params, grid))
        err = np.abs(q - ref[:, 1:]).max(axis=(1, 2))
        print(
            f"  {fine:.1e} s near the switches, {coarse:.1e} s elsewhere:"
            f" {len(grid[0])} steps, worst {err.max():.1e}, median {np.median(err):.1e},"
            f" {int((err > TOL).sum())} > 1e-4 m",
            flush=True,
        )
    big = params_of(designs(args.batch, seed=2))
    base = ns_per_design_step(big, args.batch, 1e-3, None)
    exact = ns_per_design_step(big, args.batch, 2e-3, schemes[list(schemes)[-1]])
    print(f"float32, {args.batch} designs: ns per design-step")
    print(f"  ars222 at 1e-3 s: {base:.1f}; exact flow at 2e-3 s: {exact:.1f}")
    print(f"  ratio {exact / base:.1f}")


if __name__ == "__main__":
    main()
