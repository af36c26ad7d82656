"""The report of a fit: its result.json document and the terminal's text tables."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np

from ..inference.identify import FitResult


def result_document(recipe, title, problem, settings, result: FitResult) -> dict:
    """The JSON document of a fit (arrays as lists, non-finite as null)."""
    ident = result.identifiability
    problem = result.problem or problem
    return {
        "recipe": str(recipe),
        "recipe_path": str(Path(recipe).resolve()),
        # what `caterjax predict` checks: the recipe it re-reads is the one fitted
        "recipe_sha256": hashlib.sha256(Path(recipe).read_bytes()).hexdigest(),
        "title": title,
        "params": result.params,
        "stderr": result.stderr,
        "covariance": {"names": list(result.names), "matrix": ident.covariance},
        "bounds": {f.name: [f.lower, f.upper] for f in problem.free},
        "noise_sigma": result.noise,
        "downweighted": result.downweighted,
        "n_data": int(sum(len(r["data"]) for r in result.residuals)),
        "missing": int(sum(r.get("missing", 0) for r in result.residuals)),
        "profile_95": {k: list(v) if v else None for k, v in result.profile.items()},
        "converged": result.converged,
        "chi2": result.chi2,
        "dof": result.dof,
        "misfit": bool(result.misfit and result.misfit.misfit),
        "p_value": result.misfit.p_value if result.misfit else None,
        "stderr_scale": (
            result.misfit.scale if result.misfit and result.misfit.misfit else 1.0
        ),
        "runs_ok": {n: bool(tr.ok) for n, tr in result.trajectories.items()},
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
        "refits": result.refits,
        "notes": problem.run_notes(result.params),
        "experiments": {
            e.name: {
                "model": e.model.name,
                "activation": e.model.activation,
                "n_segments": e.model.n_segments,
                "t_end": e.t_end,
                "dt": e.dt,
                "params": e.with_values(result.params).as_dict(),
            }
            for e in problem.experiments
        },
        "numerics": _numerics_document(result.numerics),
        "settings": dataclasses.asdict(settings),
    }


def _numerics_document(numerics) -> dict | None:
    if numerics is None:
        return None
    return {
        "experiments": {
            e.name: {
                "dt": e.dt,
                "err_est": e.err_est,
                "unit": e.unit,
                "tol": e.tol,
                "tol_met": e.met,
                "largest_z_change": e.largest_z,
                "worst": e.worst,
            }
            for e in numerics.experiments
        },
        "bias": numerics.bias,
        "bias_se": numerics.bias_se,
        "tol_met": numerics.met,
    }


def shorten(text: str, width: int) -> str:
    """`text` in at most `width` characters, a cut one ending in "…": a label cut
    bare said something else ("[Section 4, Fig. 10]" read "[Section 4, Fig. 1",
    until 2026-12-25)."""
    return text if len(text) <= width else text[: width - 1] + "…"


def _z(value: float) -> str:
    """A normalised residual in 7 characters: fixed point, exponent from 1e4."""
    return f"{value:7.2f}" if abs(value) < 1e4 else f"{value:7.1e}"


def residual_lines(result: FitResult) -> list[str]:
    """The residual table printed to the terminal, one line per measurement."""
    head = f"{'measurement':58s} {'data':>11s} {'model':>11s} {'sigma':>9s} {'unit':6s}"
    lines = [f"{head} {'z':>7s}"]
    for row in result.residuals:
        z = row["normalized"]
        label = shorten(row["label"], 58)
        unit = row["unit"] or "-"  # of data, model and sigma; z is in sigmas
        if len(z) == 1:
            note = "" if row.get("reached", True) else "  (not reached)"
            lines.append(
                f"{label:58s} {row['data'][0]:11.5g} {row['model'][0]:11.5g}"
                f" {row['sigma'][0]:9.3g} {unit:6s} {_z(z[0])}{note}"
            )
        else:
            # over the values present (a missing cell's z is nan), scaled: z**2 may
            # overflow
            z = z[~np.isnan(z)]
            big = float(np.max(np.abs(z))) if z.size else 0.0
            rms = big
            if 0 < big < np.inf:
                rms = big * float(np.sqrt(np.mean((z / big) ** 2)))
            lines.append(
                f"{label:58s} {'':>11s} {'':>11s} {'':>9s} {unit:6s} rms {_z(rms).strip()}"
            )
    missing = sum(row.get("missing", 0) for row in result.residuals)
    if missing:
        lines.append(f"{missing} missing value(s) (empty cells) skipped")
    if result.downweighted:
        lines.append(
            f"{len(result.downweighted)} point(s) down-weighted by the robust loss"
            " (weight < 0.5):"
        )
        for d in result.downweighted:
            lines.append(
                f"  {shorten(d['label'], 44):44s} t = {d['time']:9.4g} s data"
                f" {d['data']:11.5g}"
                f" model {d['model']:11.5g} {d['unit'] or '-'} z {_z(d['normalized'])}"
                f" w {d['weight']:.2f}"
            )
    lines.append(f"chi^2 = {result.chi2:.4g} with {result.dof} degree(s) of freedom")
    return lines


def unit_of(result: FitResult, name: str) -> str:
    """' N m': the unit of free parameter `name` with a space before it ('' where it
    has none, or where the result has no problem to read it from)."""
    return f" {result.problem.unit(name)}".rstrip() if result.problem else ""


def value_text(result: FitResult, name: str) -> str:
    """'2.10384 +- 0.0153 N m': a fitted parameter's value and standard error in its
    unit ('... N m (not identifiable)' without a standard error)."""
    unit, se = unit_of(result, name), result.stderr[name]
    shown = f" +- {se:.3g}{unit}" if se is not None else f"{unit} (not identifiable)"
    return f"{result.params[name]:.6g}{shown}"


def noise_text(noise: dict) -> str:
    """'0.0198 +- 0.0018 rad': a fitted noise level (FitResult.noise's entry)."""
    return f"{noise['value']:.6g} +- {noise['stderr']:.3g} {noise['unit']}"


def value_lines(result: FitResult, indent: str = "") -> list[str]:
    """'NAME = VALUE +- SE UNIT' for every fitted parameter and noise level, one line
    each (what `caterjax compare` shows of each fit)."""
    lines = [f"{indent}{name} = {value_text(result, name)}" for name in result.names]
    lines += [
        f"{indent}{name} = {noise_text(n)} (fitted noise level)"
        for name, n in result.noise.items()
    ]
    return lines


def parameter_lines(result: FitResult) -> list[str]:
    lines = []
    if result.misfit and result.misfit.misfit:
        lines.append(f"WARNING: {result.misfit.note}")
    for name, traj in result.trajectories.items():
        if not bool(traj.ok):
            lines.append(
                f"WARNING: the run of experiment {name} at the fitted values is not ok"
                " (see docs/model.md, the physical envelope): do not trust this fit"
            )
    for name in result.names:
        # in the parameter's unit (until 2026-12-25 none was shown: "R_s = 1.62118 +-
        # 0.0148")
        interval = result.profile.get(name)
        prof = ""
        if interval:
            lo, hi = (f"{x:.4g}" if x is not None else "open" for x in interval)
            prof = f"  95% profile [{lo}, {hi}]{unit_of(result, name)}"
        lines.append(f"{name:>10s} = {value_text(result, name)}{prof}")
        lines.append(f"{'':>12s}{result.identifiability.verdicts[name]}")
    for name, n in result.noise.items():
        lines.append(f"{name:>10s} = {noise_text(n)} (fitted noise level, {n['n']} points)")
    for d in result.identifiability.directions:
        lines.append(f"  direction (s = {d['singular_value']:.3g}): {d['text']}")
    return lines


def search_hint(result: FitResult, settings) -> list[str]:
    """On a misfit of a fit that did not screen: a line saying that a misfit can also be
    a local minimum, and how to search the whole box. (A thermal lift trace with a
    clock offset of 1.3 s, fitted from offset 1.0: 4 of 4 starts converged at chi^2 =
    4.4e4, the offset at its bound; with screen = 256, chi^2 = 38.6 for 58 degrees of
    freedom: fit/README.md.)"""
    if not (result.misfit and result.misfit.misfit) or settings.screen:
        return []
    return [
        f"hint: a misfit can also be a local minimum that all {len(result.starts)}"
        " start(s) ended in: [fit] screen = 256 evaluates the loss at 256 points over"
        " the whole box of the bounds and starts from the best (fit/README.md)"
    ]


# a step's bias above this many standard errors is warned of: it moves an interval's
# ends by as much
BIAS_WARNING = 0.1


def numerics_lines(result: FitResult) -> list[str]:
    """The step's error of the fit: per experiment its step and err_est (with its tol),
    then how far its predictions move at half the step; the bias it gives each
    parameter; warnings."""
    numerics = result.numerics
    if numerics is None:
        return []
    lines = ["step error (at the fitted values; docs/model.md 8.5):"]
    for e in numerics.experiments:
        met = "met" if e.met else "NOT met"
        tol = "" if e.tol is None else f" (tol {e.tol:.3g}, {met})"
        lines.append(f"  {e.name}: dt {e.dt:.4g} s, err_est {e.err_est:.3g} {e.unit}{tol}")
        lines.append(
            f"    at half the step its predictions move by up to {e.largest_z:.3g} sigma"
            + (f" ({e.worst})" if e.worst else "")
        )

    def bias(name, b, ratio):
        if not np.isfinite(b):
            return f"{name} (not identifiable)"
        return f"{name} {b:+.3g} " + (
            f"({ratio:+.3g} s.e.)" if np.isfinite(ratio) else "(no standard error)"
        )

    shown = ", ".join(bias(n, b, numerics.bias_se[n]) for n, b in numerics.bias.items())
    lines.append(f"  the step's bias in the fitted values: {shown}")
    for e in numerics.experiments:
        if not e.met:
            lines.append(
                f"WARNING: experiment {e.name}'s err_est {e.err_est:.3g} {e.unit} is above"
                f" its tol {e.tol:.3g} after the fit's halvings of its step"
            )
    large = [n for n, r in numerics.bias_se.items() if not abs(r) <= BIAS_WARNING]
    large = [n for n in large if np.isfinite(numerics.bias[n])]
    if large:
        lines.append(
            f"WARNING: the integration step biases {', '.join(large)} by more than"
            f" {BIAS_WARNING} standard errors: give the experiments a smaller dt or a tol"
        )
    return lines


def posterior_lines(post, problem=None) -> list[str]:
    """The posterior's table: one line per parameter, its mean, sd and quantiles in the
    parameter's unit (`Problem.unit`; the last column, empty without a problem), then
    the interval checks."""
    s = post.settings
    chains = f"{s.chains} chain{'s' if s.chains != 1 else ''}"  # "1 chains" until 12-25
    lines = [
        f"posterior ({s.method}, {chains} x {s.samples} draws after {s.warmup}"
        f" warmup; {post.divergences} divergent; {post.seconds:.1f} s)",
        f"{'':>10s}   {'mean':>10s} {'sd':>9s} {'2.5%':>10s} {'50%':>10s} {'97.5%':>10s}"
        f" {'R-hat':>6s} {'ESS':>6s}  unit",
    ]
    for name in post.names:
        q = post.summary[name]
        # until 2026-12-25 no unit: "delta_E  0.079905  0.000102 ..."
        unit = problem.unit(name) if problem is not None else ""
        lines.append(
            f"{name:>10s}   {q['mean']:10.5g} {q['sd']:9.3g} {q['q2.5']:10.5g}"
            f" {q['q50']:10.5g} {q['q97.5']:10.5g} {q['rhat']:6.3f} {q['ess_bulk']:6.0f}"
            f"  {unit}".rstrip()
        )
    if post.sigma_scale != 1.0:
        lines.append(
            f"the model does not fit these data: the posterior's sigmas are the stated"
            f" ones times sqrt(chi^2/dof) = {post.sigma_scale:.3g}, as the fit's"
            " intervals are"
        )
    for name in post.names:
        lines.append(f"{name:>10s}: {post.comparison[name]['note']}")
    bad = [n for n in post.names if post.summary[n]["rhat"] > 1.01]
    if bad:
        lines.append(f"R-hat > 1.01 for {', '.join(bad)}: the chains have not mixed")
    return lines
