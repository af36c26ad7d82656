"""`caterjax compare RECIPE_A.toml RECIPE_B.toml [--out DIR]`: which model the data prefer.

Fits both recipes (profiles off), which must fit the same data (the same kinds,
columns, times and measured values), and prints for each: chi^2, the number of data
points n, the number of fitted parameters k, AIC = D + 2k and BIC = D + k ln n, its
fitted values in their units (as `caterjax fit` prints them), then dAIC and dBIC
(B - A) and the verdict: the lower AIC is preferred, "not
distinguishable" when |dAIC| < 2.

D is -2 ln L of the Gaussian likelihood minus n ln(2 pi), which both share:
D = chi^2 + sum 2 ln sigma_k over the points (missing ones left out), so recipes that
state other sigmas for the same data are compared right (until 2026-12-24 the sigma
term was dropped, which holds only when both state the same sigmas). A sigma = "fit"
column counts as one more parameter in k, its fitted sigma in the sum. With a robust
loss chi^2 is still the plain sum of squared normalised residuals (a Gaussian
likelihood).
Writes DIR/compare.json with the same numbers.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import InputError
from .common import prepare_out


def add_parser(sub) -> None:
    p = sub.add_parser("compare", help="compare two recipes' models on the same data")
    p.add_argument("recipe_a", metavar="RECIPE_A.toml")
    p.add_argument("recipe_b", metavar="RECIPE_B.toml")
    p.add_argument("--out", default=None, help="output folder for compare.json")
    p.set_defaults(func=run)


def _data(problem) -> list:
    """Every measured point as (kind, column, time or level, value), sorted: two
    recipes fit the same data when these are equal (the experiments' names and the
    sigmas may differ). Until 2026-12-24 only the sorted values were compared, so a
    trace of phi and one of omega with the same numbers counted as the same data."""
    from ..inference.measurements import data_values

    points = []
    for m in problem.measurements:
        single = m.level if m.kind == "event" else getattr(m, "time", None)
        where = m.times if m.kind == "trace" else [single]
        values = data_values(m)
        points += [
            (m.kind, m.column, float(t), float(v))
            for t, v in zip(where, values, strict=True)
        ]
    return sorted(points)


def _point(point) -> str:
    """One point of `_data` in words: an event's level, a trace's or point's time (s).
    (Until 2026-12-25 both read "at 1.5708", an event's level as if a time.)"""
    kind, column, where, value = point
    at = f"level {where:g}" if kind == "event" else f"t = {where:g} s"
    return f"{kind} {column!r} at {at}, value {value:g}"


def _first_difference(da: list, db: list) -> str:
    """The first point where the sorted data of A and B differ, named with each
    recipe's side (until 2026-12-25 B's point alone, not saying whose, and nothing
    where one recipe's points were the other's first ones)."""
    for a, b in zip(da, db, strict=False):
        if a != b:
            return f"B's {_point(b)} where A has {_point(a)}"
    longer, name, other = (da, "A", "B") if len(da) > len(db) else (db, "B", "A")
    return f"{name}'s {_point(longer[min(len(da), len(db))])}, which {other} lacks"


def _kept(row) -> np.ndarray:
    """The points of a residual row that count (not missing)."""
    return np.isfinite(np.asarray(row["normalized"], float))


def statistics(result) -> dict:
    """chi2, n, k, D, AIC, BIC of a FitResult, with its fitted values."""
    n = int(sum(len(r["data"]) for r in result.residuals))
    k = len(result.names) + len(result.noise)
    deviance = result.chi2 + sum(
        float(np.sum(2 * np.log(np.asarray(r["sigma"], float)[_kept(r)])))
        for r in result.residuals
    )
    return {
        "chi2": result.chi2,
        "n": n,
        "k": k,
        "deviance": deviance,
        "aic": deviance + 2 * k,
        "bic": deviance + k * math.log(n),
        "converged": result.converged,
        "params": result.params,
        "stderr": result.stderr,
        "units": {
            n: result.problem.unit(n) if result.problem else "" for n in result.names
        },
        # the fitted sigma's (value, stderr, n, unit, ...: result.json's), counted in k
        # and in D (until 2026-12-25 compare.json had k = 4 beside 3 params, and D
        # without the sigma it was computed with)
        "noise_sigma": result.noise,
    }


def verdict(a: dict, b: dict, name_a: str, name_b: str) -> str:
    d = b["aic"] - a["aic"]
    if abs(d) < 2:
        return "not distinguishable (|dAIC| < 2)"
    better = name_a if d > 0 else name_b
    return f"the data prefer {better} (dAIC = {d:+.3g})"


def run(args) -> int:
    from ..inference.identify import identify
    from ..io.files import write_json
    from ..io.recipe import load_recipe
    from ..report.fit_report import value_lines

    loaded = []
    for text in (args.recipe_a, args.recipe_b):
        problem, settings, doc = load_recipe(text)
        loaded.append((text, problem, settings, doc))
    da, db = _data(loaded[0][1]), _data(loaded[1][1])
    if da != db:
        differs = f"; the first that differs: {_first_difference(da, db)}"
        raise InputError(
            f"RECIPE_B = {args.recipe_b!r} fits other data than RECIPE_A ="
            f" {args.recipe_a!r} ({len(db)} against {len(da)} points{differs});"
            " allowed: two recipes with the same measurements (kind, column, time and"
            " value)"
        )
    out = prepare_out(args.out) if args.out is not None else None
    stats, results = [], []
    for text, problem, settings, _ in loaded:
        print(f"fitting {text}: {', '.join(problem.names)}")
        quiet = dataclasses.replace(settings, profile=False, progress=False)
        results.append(identify(problem, quiet))
        stats.append(statistics(results[-1]))
    a, b = stats
    labels = ["A", "B"]
    print(f"{'':3s} {'chi^2':>12s} {'n':>6s} {'k':>3s} {'AIC':>12s} {'BIC':>12s}  recipe")
    for label, s, (text, *_) in zip(labels, stats, loaded, strict=True):
        print(
            f"{label:3s} {s['chi2']:12.5g} {s['n']:6d} {s['k']:3d} {s['aic']:12.5g}"
            f" {s['bic']:12.5g}  {text}"
        )
    # the values each comparison runs under, in their units (as `caterjax fit` prints
    # them; until 2026-12-25 compare showed none)
    for label, result in zip(labels, results, strict=True):
        print(f"{label} fitted:")
        for line in value_lines(result, indent="    "):
            print(line)
    d_aic, d_bic = b["aic"] - a["aic"], b["bic"] - a["bic"]
    text = verdict(a, b, "A", "B")
    # a fit that did not converge may lie anywhere above its optimum: its AIC is no
    # model's, and a verdict on it says nothing about the models
    failed = [label for label, s in zip(labels, stats, strict=True) if not s["converged"]]
    if failed:
        which = " and ".join(failed)
        text += (
            f"; but the fit of {which} did NOT converge, so its chi^2 and AIC are not its"
            " model's best and the verdict cannot be trusted (raise max_iter or starts)"
        )
    print(f"dAIC (B - A) = {d_aic:+.4g}, dBIC (B - A) = {d_bic:+.4g}: {text}")
    if out is not None:
        write_json(
            out / "compare.json",
            {
                "a": dict(a, recipe=args.recipe_a),
                "b": dict(b, recipe=args.recipe_b),
                "delta_aic": d_aic,
                "delta_bic": d_bic,
                "preferred": None if abs(d_aic) < 2 else ("a" if d_aic > 0 else "b"),
                "verdict": text,
                "note": "AIC = D + 2k, BIC = D + k ln n; D = chi^2 + sum 2 ln sigma_k"
                " over the points (a sigma = 'fit' column's fitted sigma), -2 ln L of"
                " the Gaussian likelihood less the constant n ln(2 pi), which is"
                " dropped",
            },
        )
        print(f"wrote {out}/compare.json")
    return 0
