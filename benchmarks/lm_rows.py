"""What a fit's evaluation costs with fewer rows: would the Levenberg–Marquardt
iterations gain by not evaluating the starts that have stopped?

    python benchmarks/lm_rows.py fit/paper_crawl.toml [REPEATS]

`optim.levenberg_marquardt.minimize` evaluates every row of the fit's one compiled
program (`Problem.linearized`, `profile_batch` rows: one per start, two per free
parameter) at every iteration, the stopped ("frozen") starts' rows too. Fewer rows
would need programs of other shapes. This compiles the fit's program at its own rows
and at 4, 2 and 1 rows (no compilation cache from Python: each compiles), times them in
turn (interleaved: the machine's load affects all alike) and prints the medians, and
checks whether a row evaluated alone is bitwise the row evaluated among the others
(what a change that keeps the fitted values bitwise the same would need).
"""

from __future__ import annotations

import dataclasses
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from caterjax.inference.uncertainty import profile_batch  # noqa: E402
from caterjax.io.recipe import load_recipe  # noqa: E402
from caterjax.optim.bounds import Transform  # noqa: E402
from caterjax.optim.engine import start_points  # noqa: E402


def main(recipe: str, repeats: int = 10) -> None:
    problem, settings, _ = load_recipe(recipe)
    full = profile_batch(problem, settings)
    sizes = sorted({full, 4, 2, 1}, reverse=True)
    n_aux = 2 * len(problem.free)
    z = np.asarray(start_points(Transform(problem.free), settings))
    z = np.concatenate([z, np.repeat(z[:1], max(0, full - len(z)), 0)])[:full]
    problems = {r: dataclasses.replace(problem, rows=r) for r in sizes}
    for r in sizes:
        t = time.perf_counter()
        problems[r].fit_jacobian(z[:r], np.zeros((r, n_aux)))
        print(f"rows {r}: compile and first call {time.perf_counter() - t:.2f} s")
    times = {r: [] for r in sizes}
    for _ in range(repeats):
        for r in sizes:
            t = time.perf_counter()
            problems[r].fit_jacobian(z[:r], np.zeros((r, n_aux)))
            times[r].append(time.perf_counter() - t)
    base = np.median(times[full])
    for r in sizes:
        med = np.median(times[r])
        print(f"rows {r}: median {1e3 * med:.1f} ms ({med / base:.2f}x rows {full})")
    r_all, J_all = problems[full].fit_jacobian(z, np.zeros((full, n_aux)))
    same = []
    for i in range(min(full, 4)):
        r1, J1 = problems[1].fit_jacobian(z[i : i + 1], np.zeros((1, n_aux)))
        same.append(
            bool(np.array_equal(r1[0], r_all[i]) and np.array_equal(J1[0], J_all[i]))
        )
        diff = np.max(np.abs(J1[0] - J_all[i])) / max(np.max(np.abs(J_all[i])), 1e-300)
        print(
            f"row {i} alone: bitwise {same[-1]}, Jacobian off by {diff:.2g} of its largest"
        )


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 10)
