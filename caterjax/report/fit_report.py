"""`caterjax fit RECIPE.toml --out DIR`: run a recipe and write what it found.

Writes DIR/result.json (MODEL_SPEC section 6: params, stderr, residuals, converged, and
uncertainty, identifiability and profile intervals), prints a residual table, and draws
DIR/fit.png (data against the fitted model), DIR/residuals.png and DIR/correlation.png.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from ..inference.identify import FitResult, identify
from ..io.files import write_json
from ..io.recipe import load_recipe


def result_document(recipe, title, problem, settings, result: FitResult) -> dict:
    """The JSON document of a fit (arrays as lists, non-finite as null)."""
    ident = result.identifiability
    return {
        "recipe": str(recipe),
        "title": title,
        "params": result.params,
        "stderr": result.stderr,
        "profile_95": {k: list(v) if v else None for k, v in result.profile.items()},
        "converged": result.converged,
        "chi2": result.chi2,
        "dof": result.dof,
        "residuals": result.residuals,
        "correlation": {"names": list(result.names), "matrix": ident.correlation},
        "identifiability": {
            "singular_values": ident.singular_values,
            "weak_directions": ident.directions,
            "verdicts": ident.verdicts,
        },
        "starts": [
            dict(s, params=dict(zip(result.names, s["final"], strict=True)))
            for s in result.starts
        ],
        "experiments": {
            e.name: {
                "model": e.model.kind,
                "activation": e.model.activation,
                "n_segments": e.model.n_segments,
                "t_end": e.t_end,
                "dt": e.dt,
                "params": e.with_values(result.params).as_dict(),
            }
            for e in problem.experiments
        },
        "settings": dataclasses.asdict(settings),
    }


def residual_lines(result: FitResult) -> list[str]:
    """The residual table printed to the terminal, one line per measurement."""
    lines = [f"{'measurement':58s} {'data':>11s} {'model':>11s} {'sigma':>9s} {'z':>7s}"]
    for row in result.residuals:
        z = row["normalized"]
        label = row["label"][:58]
        if len(z) == 1:
            note = "" if row.get("reached", True) else "  (not reached)"
            lines.append(
                f"{label:58s} {row['data'][0]:11.5g} {row['model'][0]:11.5g}"
                f" {row['sigma'][0]:9.3g} {z[0]:7.2f}{note}"
            )
        else:
            rms = float(np.sqrt(np.mean(z**2)))
            lines.append(f"{label:58s} {'':>11s} {'':>11s} {'':>9s} rms {rms:.2f}")
    lines.append(f"chi^2 = {result.chi2:.4g} with {result.dof} degree(s) of freedom")
    return lines


def parameter_lines(result: FitResult) -> list[str]:
    lines = []
    for name in result.names:
        se = result.stderr[name]
        shown = f"+- {se:.3g}" if se is not None else "(not identifiable)"
        interval = result.profile.get(name)
        prof = ""
        if interval:
            lo, hi = (f"{x:.4g}" if x is not None else "open" for x in interval)
            prof = f"  95% profile [{lo}, {hi}]"
        lines.append(f"{name:>10s} = {result.params[name]:.6g} {shown}{prof}")
        lines.append(f"{'':>12s}{result.identifiability.verdicts[name]}")
    for d in result.identifiability.directions:
        lines.append(f"  direction (s = {d['singular_value']:.3g}): {d['text']}")
    return lines


def run_recipe(recipe, out) -> int:
    """Load, fit, report. Returns the exit status (0)."""
    from .fit_figures import plot_correlation, plot_fit, plot_residuals

    start = time.perf_counter()
    problem, settings, doc = load_recipe(recipe)
    title = doc.get("title", Path(recipe).stem)
    print(f"fitting {', '.join(problem.names)}: {title}")
    result = identify(problem, settings)
    out = Path(out)
    write_json(
        out / "result.json", result_document(recipe, title, problem, settings, result)
    )
    plot_fit(problem, result, out / "fit.png")
    plot_residuals(result, out / "residuals.png")
    plot_correlation(result, out / "correlation.png")
    for line in parameter_lines(result) + [""] + residual_lines(result):
        print(line)
    kinds = [s["status"].split(":")[0] for s in result.starts]
    counts = ", ".join(f"{kinds.count(k)} {k}" for k in dict.fromkeys(kinds))
    print(f"{len(kinds)} starts: {counts} (result.json lists each)")
    status = "converged" if result.converged else "NOT converged"
    print(
        f"{status}; wrote {out}/result.json, fit.png, residuals.png, correlation.png"
        f" ({time.perf_counter() - start:.1f} s)"
    )
    return 0
