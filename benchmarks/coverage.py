"""Are a fit's stated 95 % intervals calibrated on caterjax's own nonlinear models?

    python benchmarks/coverage.py [RECIPE:N ...] [--first-seed S] [--json PATH]
    python benchmarks/coverage.py --from-json PATH     (the summary of a saved run)

(default: fit/synthetic_lift_thermal.toml:100 fit/synthetic_crawl_instant.toml:40,
seeds 1000, 1001, ...; 15-20 min on the 2-core machine; needs scipy, the `bench`
or `test` extra.)

For each recipe, whose measurements are traces with a JSON sidecar naming the truth
(`true_params`, data/make_synthetic.py), the noiseless truth is the recipe's own model
at the true values, read at the shipped trace's sample times. N data sets are made from
it with the shipped sigma and the generator's noise model, independent Gaussian noise
per sample (numpy default_rng(seed), a new seed per data set), and each is fitted with
`caterjax.identify` and the recipe's settings (its starts, profiles on), exactly as
`caterjax fit` would. Per parameter it counts how often the truth lies inside the 95 %
standard-error interval (estimate +- 1.96 s.e., as reported: scaled on a misfit) and
inside the 95 % profile interval (an open end counts as unbounded on its side), with a
Wilson 95 % confidence interval for each coverage; and it compares the mean standard
error with the standard deviation of the estimates over the data sets. Fits that do
not converge are counted as they come out (the user would be warned, but a data set
that the fit cannot handle is part of the method's coverage) and also listed.

Cost: each data set is a new Problem, and the data are constants of the fit's compiled
programs (`Problem.linearized` and the step-error program, `numerical_error.program`),
so the API cannot reuse one compiled program across data sets: every fit compiles
those two (measured on the 2-core machine, 2026-12-25, load 4-5: ~4-6 s of each fit).
The data-independent programs (the figures' every-step runs) are compiled once and
reused through a temporary on-disk compilation cache. The seconds per fit printed
include the compilation.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
from scipy.stats import binomtest  # noqa: E402

from caterjax import identify, load_recipe  # noqa: E402
from caterjax.io.files import atomic_path  # noqa: E402

DEFAULT = ("fit/synthetic_lift_thermal.toml:100", "fit/synthetic_crawl_instant.toml:40")
Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def truth_of(recipe: Path, doc: dict) -> dict:
    """The true values of the recipe's traces, from their JSON sidecars (one truth)."""
    truths = []
    for table in doc["measurement"]:
        sidecar = (recipe.parent / table["file"]).with_suffix(".json")
        truths.append(json.loads(sidecar.read_text())["true_params"])
    if any(t != truths[0] for t in truths):
        raise SystemExit(f"{recipe}: its traces' sidecars state different truths")
    return truths[0]


def wilson(k: int, n: int) -> tuple[float, float]:
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return ci.low, ci.high


def run_recipe(recipe: Path, n: int, first_seed: int) -> dict:
    """Fit n synthetic data sets of `recipe`; return the per-seed records and summary."""
    problem, settings, doc = load_recipe(recipe)
    settings = dataclasses.replace(settings, progress=False)
    truth = truth_of(recipe, doc)
    names = problem.names
    true_p = np.array([truth[name] for name in names])
    # the noiseless data: the fit's own model at the truth (float64, the recipe's step)
    clean = [np.asarray(c, dtype=float) for c in problem.evaluate(true_p)[-1]]
    shipped = [
        np.max(np.abs(m.values - c) / m.sigma)
        for m, c in zip(problem.measurements, clean, strict=True)
    ]
    print(
        f"\n{recipe}: free {', '.join(names)}; truth "
        + ", ".join(f"{k} = {truth[k]:g}" for k in names)
        + f"; {sum(m.values.size for m in problem.measurements)} residuals; shipped"
        f" data's largest |data - model(truth)| = {max(shipped):.2f} sigma",
        flush=True,
    )
    records = []
    for i in range(n):
        seed = first_seed + i
        rng = np.random.default_rng(seed)
        measurements = tuple(
            dataclasses.replace(m, values=c + m.sigma * rng.normal(0.0, 1.0, c.shape))
            for m, c in zip(problem.measurements, clean, strict=True)
        )
        t0 = time.perf_counter()
        fit = identify(dataclasses.replace(problem, measurements=measurements), settings)
        seconds = time.perf_counter() - t0
        rec = {
            "seed": seed,
            "seconds": seconds,
            "converged": fit.converged,
            "chi2": fit.chi2,
            "dof": fit.dof,
            "misfit": bool(fit.misfit and fit.misfit.misfit),
            "params": {},
        }
        cells = []
        for name, t in zip(names, true_p, strict=True):
            est, se = fit.params[name], fit.stderr[name]
            lo, hi = fit.profile.get(name) or (None, None)
            in_se = se is not None and abs(est - t) <= Z95 * se
            in_prof = (lo is None or lo <= t) and (hi is None or t <= hi)
            rec["params"][name] = {
                "value": est,
                "stderr": se,
                "profile": [lo, hi],
                "in_se": bool(in_se),
                "in_profile": bool(in_prof),
            }
            mark = ("" if in_se else " SE-MISS") + ("" if in_prof else " PROFILE-MISS")
            cells.append(f"{name} {est:.6g} +- {se if se is None else f'{se:.3g}'}{mark}")
        records.append(rec)
        print(
            f"  [{i + 1}/{n}] seed {seed}: {seconds:.1f} s,"
            f" {'converged' if fit.converged else 'NOT converged'},"
            f" chi2 {fit.chi2:.1f}/{fit.dof}{' misfit' if rec['misfit'] else ''}; "
            + "; ".join(cells),
            flush=True,
        )
    return {"recipe": str(recipe), "truth": truth, "records": records}


def summarise(result: dict) -> None:
    records, truth = result["records"], result["truth"]
    n = len(records)
    ok = [r for r in records if r["converged"]]
    secs = [r["seconds"] for r in records]
    chi2 = (
        f"; mean chi^2/dof of the converged"
        f" {statistics.mean(r['chi2'] / r['dof'] for r in ok):.3f}"
        if ok
        else ""
    )
    print(
        f"\n{result['recipe']}: {n} data sets, {len(ok)} converged, "
        f"{sum(r['misfit'] for r in records)} flagged as misfit (chi^2 test at 1 %);"
        f" seconds per fit: first {secs[0]:.1f}, median {statistics.median(secs):.1f}"
        f" (compilation included){chi2}"
    )
    for r in records:
        if not r["converged"]:
            print(f"  NOT converged: seed {r['seed']}, chi2 {r['chi2']:.4g}")
    print(
        f"  {'param':<8} {'truth':>8} {'se cover (Wilson 95%)':>28}"
        f" {'profile cover (Wilson 95%)':>30} {'mean se':>10} {'sd est':>10}"
        f" {'se/sd':>6} {'sd of z':>7} {'mean z':>7}"
    )
    # all fits; those that converged; those whose chi^2 passes the test (at or near
    # the optimum, converged or stopped at max_iter there)
    plausible = [r for r in records if not r["misfit"]]
    subsets = {"all": records, "converged": ok, "chi^2 plausible (no misfit)": plausible}
    shown = []
    for subset in subsets.values():
        seeds = [r["seed"] for r in subset]
        if seeds in shown or not subset:
            continue
        shown.append(seeds)
        same = [k for k, v in subsets.items() if [r["seed"] for r in v] == seeds]
        print(f"  -- {' = '.join(same)} ({len(subset)})")
        for name, t in truth.items():
            rows = [r["params"][name] for r in subset]
            m = len(rows)
            k_se = sum(p["in_se"] for p in rows)
            k_pr = sum(p["in_profile"] for p in rows)
            se_lo, se_hi = wilson(k_se, m)
            pr_lo, pr_hi = wilson(k_pr, m)
            est = np.array([p["value"] for p in rows])
            se = np.array([np.nan if p["stderr"] is None else p["stderr"] for p in rows])
            z = (est - t) / se
            sd = float(np.std(est, ddof=1)) if m > 1 else math.nan
            print(
                f"  {name:<8} {t:>8.4g} {k_se:>4}/{m:<4} {k_se / m:.3f}"
                f" [{se_lo:.3f}, {se_hi:.3f}]  {k_pr:>4}/{m:<4} {k_pr / m:.3f}"
                f" [{pr_lo:.3f}, {pr_hi:.3f}] {np.nanmean(se):>10.4g} {sd:>10.4g}"
                f" {np.nanmean(se) / sd:>6.3f} {np.nanstd(z, ddof=1):>7.3f}"
                f" {np.nanmean(z):>7.3f}"
            )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="*", default=list(DEFAULT), help="RECIPE:N")
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--json", help="write every record here as well")
    parser.add_argument(
        "--from-json", help="summarise the records a run wrote with --json; fit nothing"
    )
    args = parser.parse_args(argv)
    if args.from_json:
        for result in json.loads(Path(args.from_json).read_text()):
            summarise(result)
        return
    results = []
    with tempfile.TemporaryDirectory(prefix="caterjax-coverage-") as cache:
        # data-independent programs (the figures' runs) compile once; see the docstring
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        for run in args.runs:
            recipe, _, count = run.rpartition(":")
            if not recipe or not count.isdigit() or int(count) < 2:
                raise SystemExit(f"{run!r}: allowed: RECIPE:N with N >= 2")
            results.append(run_recipe(Path(recipe), int(count), args.first_seed))
    print(f"\n{' '.join(sys.argv)}")
    for result in results:
        summarise(result)
    if args.json:
        with atomic_path(Path(args.json)) as tmp:
            tmp.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
