"""The planar body's true error and error estimate on random designs, against the
independent LSODA reference.

    python benchmarks/planar_accuracy.py [--activation instant|thermal|both]
        [--designs N] [--seed S]

(instant: about 45 s for 40 designs on 2 cores, thermal about 90 s for 30, nearly all
of it the reference solves; needs scipy, as the tests do.)

The task is tests/planar_space.py's: the one-cycle crawl-lift-roll programme on 2
segments, random designs uniform in its box per activation (its docstring states and
justifies the boxes), float64, the default step (5e-4 s), positions and angles saved
every SAMPLE = 20 ms, each design against tests/planar_reference.py (LSODA, rtol
1e-10) at the same samples. It prints, per activation, the worst and median over the
designs of

- the final position error (m, the largest over x_i, z_i at the end) and the final
  angle error (rad, over theta_i);
- the error along the run (the largest over every coordinate and saved sample: what
  err_est bounds, comparing every step, docs/planar.md section 8), the run's err_est,
  and their ratio (true / estimate; above 1: not bounded), with the count of designs
  not bounded;

each design that is not ok (a lift phase that ends mid-roll switches the rolling segment's
magnet on and slams it down: a corner more than 5 mm into the floor, the "floor" check;
the reference does the same, so it is compared all the same), and, for each design not
bounded, the sample where its error is largest: the time, the
coordinate, the programme's phase there, the rear segment's angle and angular speed,
and the error at that sample at twice, once and half the step; and, side by side,
the estimate compared at the saved samples only, as it was before it compared every
step of the run at twice the step (`Model.estimate_every_step`, docs/planar.md
section 8).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import planar_space  # noqa: E402  (the task: tests/planar_space.py)

import caterjax  # noqa: E402
from caterjax.solvers.integrate import SAFETY  # noqa: E402

COUNTS = {"instant": 40, "thermal": 30}
SEEDS = {"instant": 4, "thermal": 2}
COORDS = ("x1", "x2", "z1", "z2", "theta1", "theta2")


def run(model, base, values, t_end, dt, save_every):
    """q (B, samples, 6), t (samples,), err_est (B,), {check: (B,)} of one batched run."""
    traj = caterjax.simulate_batch(
        model,
        base.replace(**values),
        t_end,
        dt,
        save_every=save_every,
        estimate_error=True,
    )
    return (
        np.asarray(traj.q, dtype=float),
        np.asarray(traj.t[0], dtype=float),
        np.asarray(traj.err_est, dtype=float),
        {k: np.asarray(v) for k, v in traj.checks.items()},
    )


def phase_at(params, t: float) -> str:
    for start, end, name in planar_space.PROGRAMME.spans(
        float(params.t_phase), [float(d) for d in params.phase_durations()]
    ):
        if start <= t < end:
            return name
    return "after the programme"


def explain(activation, values, ref, t, k, dt):
    """One line on sample k of a design not bounded: where, and the step ladder there."""
    model = planar_space.model(activation)
    base, _, t_end = planar_space.BOXES[activation]
    p = base.replace(**values)
    save = round(planar_space.SAMPLE / dt)
    errs = []
    for h in (2 * dt, dt, dt / 2):
        traj = caterjax.simulate(model, p, t_end, h, save_every=round(save * dt / h))
        errs.append(np.max(np.abs(np.asarray(traj.q)[k] - ref[k, :6])))
    return (
        f"t = {t[k]:.2f} s ({phase_at(p, t[k])!r}), theta2 {ref[k, 5]:+.3f} rad,"
        f" omega2 {ref[k, 11]:+.2f} rad/s; error there at 2h, h, h/2:"
        f" {errs[0]:.2e}, {errs[1]:.2e}, {errs[2]:.2e}"
    )


def measure(activation: str, n: int, seed: int) -> None:
    model = planar_space.model(activation)
    base, box, t_end = planar_space.BOXES[activation]
    dt = model.default_dt
    values = planar_space.designs(activation, n, seed)
    print(f"\n{activation}: {n} designs (seed {seed}), {t_end:g} s, dt {dt:g} s, box:")
    print("  " + ", ".join(f"{k} {lo:g}-{hi:g}" for k, (lo, hi) in box.items()))
    start = time.perf_counter()
    q, t, est, checks = run(model, base, values, t_end, dt, round(planar_space.SAMPLE / dt))
    t_sim = time.perf_counter() - start
    start = time.perf_counter()
    refs = [
        planar_space.reference(activation, planar_space.design(values, i), t)
        for i in range(n)
    ]
    t_ref = time.perf_counter() - start
    err = np.abs(q - np.stack(refs)[..., :6])  # (B, samples, 6)
    final_x = err[:, -1, :4].max(axis=1)
    final_th = err[:, -1, 4:].max(axis=1)
    true = err.max(axis=(1, 2))
    ratio = true / est
    rolled = np.array([abs(r[-1, 5]) > 3.0 for r in refs])
    print(
        f"  ({rolled.sum()} of {n} rolled over; runs {t_sim:.1f} s,"
        f" references {t_ref:.1f} s)"
    )
    for name, a, unit in (
        ("final position error", final_x, "m"),
        ("final angle error", final_th, "rad"),
        ("error along the run", true, "m or rad"),
        ("err_est", est, "m or rad"),
        ("true / err_est", ratio, ""),
    ):
        print(f"  {name:22s} worst {a.max():.2e}  median {np.median(a):.2e} {unit}")
    w = int(final_x.argmax())
    print(
        f"  largest final position error: design {w} ("
        + ("rolled over" if rolled[w] else "did not roll over")
        + "), "
        + ", ".join(f"{a} {b:.4g}" for a, b in planar_space.design(values, w).items())
    )
    for i in range(n):
        failed = [k for k, v in checks.items() if not v[i]]
        if failed:
            print(f"  design {i} is not ok ({', '.join(failed)}), compared all the same")
    bad = np.nonzero(ratio > 1)[0]
    print(f"  not bounded: {len(bad)} of {n}")
    for i in bad:
        v = planar_space.design(values, i)
        k, c = np.unravel_index(err[i].argmax(), err[i].shape)
        print(
            f"  design {i}: true {true[i]:.2e} ({COORDS[c]}), err_est {est[i]:.2e},"
            f" ratio {ratio[i]:.2f}; " + ", ".join(f"{a} {b:.4g}" for a, b in v.items())
        )
        print("    " + explain(activation, v, refs[i], t, k, dt))
    # the estimate as it was before it compared every step: the same runs at h and 2h
    # compared at the saved samples only (solvers.integrate's SAFETY, order 2)
    coarse = run(model, base, values, t_end, 2 * dt, round(planar_space.SAMPLE / dt) // 2)
    est_s = SAFETY * np.abs(q - coarse[0]).max(axis=(1, 2)) / 3.0
    r = true / est_s
    print(
        f"  at the samples only (the estimate before 2026-12-24): true / estimate worst"
        f" {r.max():.2f}, median {np.median(r):.3f}, not bounded {np.sum(r > 1)} of {n};"
        f" estimate median {np.median(est_s):.2e} (reported: {np.median(est):.2e})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--activation", choices=["instant", "thermal", "both"], default="both"
    )
    parser.add_argument("--designs", type=int, default=None, help="default 40 / 30")
    parser.add_argument("--seed", type=int, default=None, help="default 4 / 2")
    args = parser.parse_args()
    if args.designs is not None and args.designs < 1:
        parser.error(f"--designs = {args.designs} is not allowed: it must be >= 1")
    acts = ["instant", "thermal"] if args.activation == "both" else [args.activation]
    for act in acts:
        n = args.designs or COUNTS[act]
        measure(act, n, SEEDS[act] if args.seed is None else args.seed)


if __name__ == "__main__":
    main()
