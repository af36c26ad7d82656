"""`caterjax fit RECIPE.toml --out DIR`: fit a recipe, write and print what it found.

Writes DIR/result.json (params, stderr, residuals, converged, and uncertainty,
identifiability and profile intervals, and the model's notes at the fitted values),
prints a residual table and the notes (`note: ...`), and draws DIR/fit.png
(data against the fitted model), DIR/residuals.png and DIR/correlation.png.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from .common import preload, prepare_out, report_progress, show_notes

# Every file a fit can write (posterior.png with a [posterior] table only): a fit
# removes those of them it did not write (io.files.staged).
FIT_OUTPUTS = (
    "result.json",
    "fit.png",
    "residuals.png",
    "correlation.png",
    "posterior.png",
)


def add_parser(sub) -> None:
    fit = sub.add_parser("fit", help="fit parameters to measurements (a TOML recipe)")
    fit.add_argument("recipe")
    fit.add_argument("--out", required=True, help="output folder")
    fit.set_defaults(func=run)


def run(args) -> int:
    from ..inference.identify import identify
    from ..io.files import staged, write_json
    from ..io.recipe import load_recipe
    from ..report.fit_report import (
        numerics_lines,
        parameter_lines,
        residual_lines,
        result_document,
        search_hint,
    )

    start = time.perf_counter()
    problem, settings, doc = load_recipe(args.recipe)
    title = doc.get("title", Path(args.recipe).stem)
    out = prepare_out(args.out)
    preload("caterjax.report.fit_figures")
    print(f"fitting {', '.join(problem.names)}: {title}")
    result = identify(problem, dataclasses.replace(settings, progress=report_progress))
    from ..report.fit_figures import plot_correlation, plot_fit, plot_residuals

    document = result_document(args.recipe, title, problem, settings, result)
    post, written = None, "fit.png, residuals.png, correlation.png"
    with staged(out, FIT_OUTPUTS) as stage:
        if settings.posterior is not None:
            from ..inference.posterior import document as posterior_document
            from ..inference.posterior import sample
            from ..report.fit_figures import plot_corner
            from ..report.fit_report import posterior_lines

            post = sample(
                result.problem or problem,
                result,
                settings.posterior,
                progress=report_progress,
            )
            document["posterior"] = posterior_document(post)
            truth = _truth(doc, args)
            plot_corner(problem, result, post, stage / "posterior.png", truth=truth)
            written += ", posterior.png"
        write_json(stage / "result.json", document)
        plot_fit(result.problem or problem, result, stage / "fit.png", posterior=post)
        plot_residuals(result, stage / "residuals.png")
        plot_correlation(result, stage / "correlation.png")
    lines = parameter_lines(result) + [""] + residual_lines(result)
    lines += [""] + numerics_lines(result)
    if post is not None:
        lines += [""] + posterior_lines(post, result.problem or problem)
    for line in lines:
        print(line)
    show_notes(document["notes"])  # at the fitted values (Problem.run_notes)
    kinds = [s["status"].split(":")[0] for s in result.starts]
    counts = ", ".join(f"{kinds.count(k)} {k}" for k in dict.fromkeys(kinds))
    print(f"{len(kinds)} starts: {counts} (result.json lists each)")
    for line in search_hint(result, settings):
        print(line)
    if result.refits:
        last = result.refits[-1]
        print(
            f"{len(result.refits)} refit(s) from the best start (result.json 'refits');"
            f" the last: {last['status']} after {last['iterations']} iteration(s)"
        )
    status = "converged" if result.converged else "NOT converged"
    print(
        f"{status}; wrote {out}/result.json, {written}"
        f" ({time.perf_counter() - start:.1f} s)"
    )
    return 0


def _truth(doc, args) -> dict | None:
    """True values of a synthetic trace (its JSON sidecar's true_params), if any."""
    import json

    truth = {}
    for m in doc.get("measurement", []):
        if m.get("type") != "trace" or "file" not in m:
            continue
        sidecar = (Path(args.recipe).parent / m["file"]).with_suffix(".json")
        try:
            meta = json.loads(sidecar.read_text())
            truth.update(meta.get("all_params", {}), **meta.get("true_params", {}))
        except (OSError, ValueError, AttributeError):
            continue
    return truth or None
