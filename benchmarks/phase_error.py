"""Where in each gait phase exact_flow makes its error: an experiment, not a setting.

    python benchmarks/phase_error.py [--designs 200]

(about a minute on 2 cores; needs no extra.)

On bench.py's task (the 6 s two-segment instant crawl, random k_E_hot, k_C_hot,
delta_E, mu_off; `crawl_space`, seed 1), float64: the positions every WINDOW / 10 s at
--dt against the same scheme at REFERENCE_DT. It prints, for each window of WINDOW s
into the gait's 1 s phase, its share of the summed growth of the error (the largest
change of a coordinate's error over each sample interval, summed over designs and
phases), and the median and largest speed of any segment in it (m/s, from the
reference). A step graded within the phase (small after the gait's switches, larger
later) can only pay where the error is not made: docs/numerics_log.md, item (x).

Then, for the --worst designs (those whose error sets the fixed step), it bounds what a
step chosen per design could save: one step of --dt from the reference's state at
each step's start gives the local errors l_k (m) of position and velocity, measured as
|dq| + tau |dv| (the largest over segments) for a few tau (s); with l = c(t) h^3
(second order) and the global error taken as the sum of the local ones, the fewest
steps for the same error (h proportional to c^-1/3) are fewer than the fixed step's by
T sqrt(integral of c) / (integral of c^1/3)^3/2. Lockstep steps over a batch (the
(channels, designs) layout) take as many steps as the most demanding design, so this
ratio on the worst designs bounds the gain of adaptive steps there, before the cost of
an error estimate, rejected steps and a drive per design.
"""

from __future__ import annotations

import argparse

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from crawl_space import NAMES, columns, designs, positive_counts  # noqa: E402

import caterjax as cj  # noqa: E402
from caterjax.models.state import State  # noqa: E402
from caterjax.solvers import SCHEMES  # noqa: E402

T_END, PHASE = 6.0, 1.0  # s: the run and the default gait's phase (t_phase)
WINDOW = 0.05  # s
SAMPLE = WINDOW / 10  # s, between the compared positions
REFERENCE_DT = 1.25e-4  # s: 1/1,600 of the error at 5e-3 s (second order)


TAUS = (0.0, 0.05, 0.2)  # s: the weights of the velocity's local error


@jax.jit
def _one_steps(params, q, v, T, t, h):
    """One exact_flow step of h (s) from each of the states (q, v, T) at times t (s),
    stacked on a leading axis; params traced, so every design shares the program."""
    model, scheme = cj.CrawlModel(), SCHEMES["exact_flow"]

    def one(q, v, T, t):
        drives = tuple(model.drive(s, params) for s in scheme.stage_times(t, h))
        return scheme.step(model, params, drives, State(q, v, T), h)[0]

    return jax.vmap(one)(q, v, T, t)


def adaptivity_bound(row: np.ndarray, dt: float) -> list[float]:
    """For one design (a row of NAMES' values): the ratio of the fixed step's count to
    the fewest steps of the same summed local error, per tau in TAUS (module doc)."""
    model, scheme = cj.CrawlModel(), SCHEMES["exact_flow"]
    params = cj.CrawlParams().replace(
        **{k: float(v) for k, v in zip(NAMES, row, strict=True)}
    )
    ref = cj.simulate(
        model, params, T_END, REFERENCE_DT, save_every=round(dt / REFERENCE_DT),
        dtype=jnp.float64, scheme=scheme,
    )  # fmt: skip
    h = jnp.asarray(dt, jnp.float64)
    end = _one_steps(params, ref.q[:-1], ref.v[:-1], ref.T[:-1], ref.t[:-1], h)
    lq = np.abs(np.asarray(end.q - ref.q[1:])).max(axis=1)
    lv = np.abs(np.asarray(end.v - ref.v[1:])).max(axis=1)
    ratios = []
    for tau in TAUS:
        c = (lq + tau * lv) / dt**3
        ratios.append(T_END * np.sqrt((c * dt).sum()) / ((c ** (1 / 3)) * dt).sum() ** 1.5)
    return ratios


def positions(rows: np.ndarray, dt: float) -> np.ndarray:
    """The saved positions (samples, designs, segments) of exact_flow at step dt (s),
    every SAMPLE s after the start."""
    values = columns(rows)
    traj = cj.simulate_batch(
        cj.CrawlModel(), cj.CrawlParams().replace(**values), T_END, dt,
        save_every=round(SAMPLE / dt), dtype=jnp.float64, scheme=SCHEMES["exact_flow"],
    )  # fmt: skip
    return np.moveaxis(np.asarray(traj.q), 1, 0)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--designs", type=int, default=200)
    parser.add_argument("--dt", type=float, default=5e-3)
    parser.add_argument("--worst", type=int, default=6)
    args = parser.parse_args()
    positive_counts(parser, args, ("designs", "worst"))
    if not 0 < args.dt <= SAMPLE or abs(SAMPLE / args.dt - round(SAMPLE / args.dt)) > 1e-9:
        parser.error(f"--dt = {args.dt} is not allowed: it must divide {SAMPLE} s")
    rows = designs(args.designs, seed=1)
    ref = positions(rows, REFERENCE_DT)
    err = positions(rows, args.dt) - ref
    growth = np.abs(np.diff(err, axis=0)).max(axis=2)  # (intervals, designs)
    speed = np.abs(np.diff(ref, axis=0)).max(axis=2) / SAMPLE
    # the window of the phase each sample interval lies in
    start = np.arange(growth.shape[0]) * SAMPLE
    window = np.floor((start % PHASE) / WINDOW + 1e-9).astype(int)
    total = growth.sum()
    worst = np.abs(err).max(axis=(0, 2))
    print(
        f"{args.designs} designs at dt {args.dt:g} s against {REFERENCE_DT:g} s: worst"
        f" {worst.max():.2e} m, median {np.median(worst):.2e} m"
    )
    print("  window (s)   share of the error's growth   speed (m/s): median    max")
    for w in range(round(PHASE / WINDOW)):
        here = window == w
        print(
            f"  {w * WINDOW:4.2f}-{(w + 1) * WINDOW:4.2f}"
            f"  {growth[here].sum() / total * 100:27.1f} %"
            f"  {np.median(speed[here]):24.3f}  {speed[here].max():5.3f}"
        )
    print(
        "  the worst designs: fixed steps / fewest steps of the same summed local error,"
        " for tau = " + ", ".join(f"{tau:g}" for tau in TAUS) + " s"
    )
    for i in np.argsort(worst)[::-1][: args.worst]:
        ratios = ", ".join(f"{r:.2f}" for r in adaptivity_bound(rows[i], args.dt))
        values = ", ".join(f"{k} {v:.3g}" for k, v in zip(NAMES, rows[i], strict=True))
        print(f"  {worst[i]:.2e} m ({values}): {ratios}")


if __name__ == "__main__":
    main()
