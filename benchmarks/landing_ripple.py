"""How much the lift's landing makes a fit's chi^2 ripple along the step grid.

    python benchmarks/landing_ripple.py [--dt 5e-3] [--scheme ars222]
                                        [--lo 0.6] [--hi 1.4] [--step DT/10]

(about 20 s on 2 cores at the default step and range, 1,601 offsets.)

The example of fit/README.md ("A time offset that trades off with a parameter"): the
synthetic thermal lift trace (data/traces/synthetic_lift_thermal.csv) with its times
shifted by 1.3 s, R_s, M_max and the trace's time offset free. R_s and the offset
trade off along a valley; this follows its floor: for each offset from --lo to --hi s
in steps of --step s (default a tenth of dt: the ripple's period is dt, and offsets
dt apart all sample it at one phase) it minimises chi^2 over (R_s, M_max) by 6
Gauss-Newton steps (all offsets vmapped, from a straight line through the README's
two fitted points), then prints chi^2 along it, the smooth trend (a polynomial of
degree 6 in the offset) and the ripple about it: the largest |chi^2 - trend| and the
peak-to-peak of chi^2 - trend in each window of dt of offsets (max and median). A
fit converges along the valley only when that ripple is well below the trend's
change over a window (docs/numerics_log.md, "The lift's landing").
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from caterjax.io.recipe import load_recipe  # noqa: E402
from caterjax.solvers.schemes import scheme_named  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TRACE = ROOT / "data" / "traces" / "synthetic_lift_thermal.csv"
SHIFT = 1.3  # s, added to the trace's times
RECIPE = """
[fit]
starts = 1

[free.R_s]
init = 1.62
lower = 0.0
upper = 5.0

[free.M_max]
init = 1.9
lower = 1.6
upper = 5.0

[[experiment]]
name = "synthetic"
model = "lift"
preset = "prototype"
t_end = 7.3

[[measurement]]
type = "trace"
file = "shifted.csv"
columns = ["phi"]
time_offset = { init = 1.0, lower = 0.0, upper = 2.0 }
"""


def shifted_problem(folder: Path, dt: float, scheme: str):
    """The README's example problem, its trace shifted by SHIFT s, run at dt with
    `scheme`."""
    rows = []
    for line in TRACE.read_text().splitlines():
        if line.startswith("#") or line.startswith("t "):
            rows.append(line)
            continue
        t, rest = line.split(",", 1)
        rows.append(f"{round(float(t) + SHIFT, 6)!r},{rest}")
    (folder / "shifted.csv").write_text("\n".join(rows) + "\n")
    (folder / "shifted.toml").write_text(RECIPE)
    problem, _, _ = load_recipe(folder / "shifted.toml")
    model = problem.experiments[0].model
    run = {"dt": dt, "scheme": scheme_named("--scheme", scheme, model)}
    exps = tuple(dataclasses.replace(e, **run) for e in problem.experiments)
    return dataclasses.replace(problem, experiments=exps)


def valley(problem, offsets):
    """(chi^2 (n,), (R_s, M_max) (n, 2)) minimised over (R_s, M_max) at each offset."""
    names = problem.names
    i_r, i_m, i_o = (names.index(n) for n in ("R_s", "M_max", "time_offset.synthetic"))

    def residuals(pf, offset):
        p = jnp.zeros(len(names)).at[i_r].set(pf[0]).at[i_m].set(pf[1])
        return problem.residuals(p.at[i_o].set(offset))

    @jax.jit
    def gauss_newton(pf, offset):
        def one(pf, offset):
            r = residuals(pf, offset)
            J = jax.jacfwd(residuals)(pf, offset)
            return pf + jnp.linalg.lstsq(J, -r)[0]

        return jax.vmap(one)(pf, offset)

    chi2 = jax.jit(jax.vmap(lambda pf, o: jnp.sum(residuals(pf, o) ** 2)))
    # README: R_s 1.62 Ohm at 1.3 s (the truth), 1.83 Ohm at 0.55 s
    r_s = 1.62 + (SHIFT - offsets) * (1.83 - 1.62) / (SHIFT - 0.55)
    pf = jnp.asarray(np.stack([r_s, np.full_like(offsets, 1.9)], 1))
    o = jnp.asarray(offsets)
    for _ in range(6):
        pf = gauss_newton(pf, o)
    return np.asarray(chi2(pf, o)), np.asarray(pf)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dt", type=float, default=5e-3, help="step, s")
    parser.add_argument("--scheme", default="ars222")
    parser.add_argument("--lo", type=float, default=0.6, help="first offset, s")
    parser.add_argument("--hi", type=float, default=1.4, help="last offset, s")
    parser.add_argument("--step", type=float, help="offset step, s (default dt/10)")
    args = parser.parse_args()
    args.step = args.step or args.dt / 10
    offsets = np.arange(args.lo, args.hi + args.step / 2, args.step)
    with tempfile.TemporaryDirectory() as tmp:
        problem = shifted_problem(Path(tmp), args.dt, args.scheme)
        start = time.perf_counter()
        chi2, pf = valley(problem, offsets)
    seconds = time.perf_counter() - start
    x = (offsets - offsets.mean()) / (np.ptp(offsets) / 2)
    dev = chi2 - np.polyval(np.polyfit(x, chi2, 6), x)
    width = max(1, int(round(args.dt / args.step)))  # one period of the ripple
    p2p = [np.ptp(dev[i : i + width + 1]) for i in range(len(dev) - width)]
    best = int(np.argmin(chi2))
    print(
        f"dt {args.dt:g} s, {args.scheme}: {len(offsets)} offsets in {seconds:.0f} s;"
        f" chi^2 {chi2.min():.3f}..{chi2.max():.3f} along the valley, least at offset"
        f" {offsets[best]:.4f} s (R_s {pf[best, 0]:.4f} Ohm, M_max {pf[best, 1]:.4f} N m)"
    )
    print(
        f"ripple about the trend: max |chi^2 - trend| {np.abs(dev).max():.4f};"
        f" peak-to-peak per {args.dt * 1e3:g} ms of offset: max {max(p2p):.4f},"
        f" median {np.median(p2p):.4f}"
    )


if __name__ == "__main__":
    main()
