"""`caterjax predict RESULT.json --out DIR`: the fitted model's prediction with a band.

    caterjax predict RESULT.json --out DIR [--experiment NAME] [--set NAME=VALUE ...]
                     [--t-end S] [--samples N] [--seed S]

Reads a fit's result.json (the recipe it names, the fitted values and their
covariance; not the recipe's trace files: the data are not needed), simulates one
experiment of the recipe (the first, or --experiment) with changes (--set, --t-end)
for N parameter draws, and writes DIR/prediction.csv (`t [s]`,
then per trajectory column `<name>_median`, `<name>_p2.5`, `<name>_p97.5`, in the
column's unit) and DIR/prediction.png (median, shaded 95 % band; axes labelled as
fit.png's, angles in degrees).

The draws: from result.json's "posterior" section where it has draws (`{"names":
[...], "draws": [[...], ...]}` or `{"draws": {name: [...]}}`, physical values); else
from the Gauss-Newton approximation, a multivariate normal with the fitted values as
mean and result.json's "covariance" (physical units; "stderr" alone: independent),
each draw clipped to the free parameter's bounds. A parameter without a standard error
(not identifiable) stays at its fitted value. --set overrides a parameter in every draw
(also a fitted one); nuisance parameters (time offsets) do not enter a simulation.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import sys
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..models.protocol import check_used
from ..solvers.run_limits import default_step
from .common import parse_assignments, plain, prepare_out, show_notes

BAND = (2.5, 50.0, 97.5)


def add_parser(sub) -> None:
    p = sub.add_parser("predict", help="predict an experiment from a fit, with a band")
    p.add_argument("result", metavar="RESULT.json")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--experiment", help="an experiment of the recipe (default: first)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="a parameter")
    p.add_argument("--t-end", type=plain(float), default=None, help="duration in s")
    p.add_argument("--samples", type=plain(int), default=200, help="parameter draws (>= 2)")
    p.add_argument("--seed", type=plain(int), default=0, help="seed of the draws")
    p.set_defaults(func=run)


def _read_result(text: str) -> tuple[dict, Path]:
    path = Path(text)
    if not path.is_file():
        raise InputError(f"RESULT.json = {text!r} is not allowed: no such file")
    try:
        doc = json.loads(path.read_text(encoding="utf-8-sig"))  # a BOM: an editor's
    except ValueError as err:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        # and so is int()'s refusal of an integer of more than 4300 digits (until
        # 2026-12-25 a traceback)
        reason = getattr(err, "msg", None) or getattr(err, "reason", None)
        if reason is None:
            what = f"an integer of more than {sys.get_int_max_str_digits()} digits"
        else:
            what = f"not JSON ({reason})"
        raise InputError(
            f"RESULT.json = {text!r} is not allowed: {what}; allowed: the"
            " result.json that `caterjax fit` wrote"
        ) from None
    if not isinstance(doc, dict):
        raise InputError(f"{text}: is not a fit result; allowed: a result.json of a fit")
    for key, kind in (("recipe", str), ("params", dict), ("stderr", dict)):
        if not isinstance(doc.get(key), kind):
            raise InputError(
                f"{text}: field {key!r} = {doc.get(key)!r} is not allowed: a fit's"
                f" result.json has {key} ({kind.__name__})"
            )
    # a hand-edited "no" or 0 would have passed as not False: no warning, silently
    if "converged" in doc and not isinstance(doc["converged"], bool):
        raise InputError(
            f"{text}: field 'converged' = {doc['converged']!r} is not allowed: true or"
            " false (as `caterjax fit` wrote it)"
        )
    return doc, path


def _recipe_path(doc: dict, path: Path) -> Path:
    """The recipe the result was fitted with: found as result.json names it, and (for
    a result that records it) with the same contents, so that an edit since the fit
    (another `set`, t_end or trace) does not run under the fitted values unseen."""
    candidates = [doc.get("recipe_path"), doc["recipe"]]
    candidates.append(str(path.parent / doc["recipe"]))
    found = next(
        (Path(c) for c in candidates if isinstance(c, str) and Path(c).is_file()), None
    )
    if found is None:
        raise InputError(
            f"{path}: field 'recipe' = {doc['recipe']!r}: the recipe file is not found"
            " (neither as given nor beside the result); allowed: an existing recipe"
        )
    fitted = doc.get("recipe_sha256")
    # a hash that is none was "the recipe has changed since this fit" (until 2026-12-25)
    if fitted is not None and not (
        isinstance(fitted, str) and re.fullmatch(r"[0-9a-f]{64}", fitted)
    ):
        raise InputError(
            f"{path}: field 'recipe_sha256' = {fitted!r} is not allowed: the recipe's"
            " sha256 as the fit wrote it (64 hexadecimal digits), or no such field"
        )
    if fitted is not None and hashlib.sha256(found.read_bytes()).hexdigest() != fitted:
        raise InputError(
            f"{path}: the recipe {str(found)!r} has changed since this fit (its sha256"
            " differs from the result's 'recipe_sha256'); allowed: the recipe as it was"
            " fitted (restore it, or fit the changed recipe again; --set and --t-end"
            " change a prediction's conditions)"
        )
    return found


def _posterior(doc, free, where) -> np.ndarray | None:
    """(draws, p) of the free parameters `free` (FreeParameter) from result.json's
    posterior, None without one; refused unless every draw is a number within the
    bounds."""
    names = [f.name for f in free]
    post = doc.get("posterior")
    if not isinstance(post, dict) or "draws" not in post:
        return None
    draws = post["draws"]
    try:
        if isinstance(draws, dict):
            columns = [draws[n] for n in names]
            cells = [x for column in columns for x in column]
            table = np.column_stack([np.asarray(c, dtype=float) for c in columns])
        else:
            order = [list(post["names"]).index(n) for n in names]
            cells = [x for row in draws for x in row]
            table = np.asarray(draws, dtype=float)[:, order]
        # numpy reads "1.6" and true as numbers; JSON numbers only (the fitted values'
        # check refuses them; until 2026-12-25 the draws took them)
        if any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in cells):
            raise TypeError
    except (KeyError, ValueError, TypeError, IndexError):
        raise InputError(
            f"{where}: field 'posterior.draws' is not allowed: draws of every fitted"
            f" parameter ({', '.join(names)}) as numbers"
        ) from None
    if table.ndim != 2 or len(table) < 2 or not np.all(np.isfinite(table)):
        raise InputError(
            f"{where}: field 'posterior.draws' is not allowed: at least 2 finite draws"
        )
    for j, f in enumerate(free):
        outside = np.flatnonzero((table[:, j] < f.lower) | (table[:, j] > f.upper))
        if outside.size:
            raise InputError(
                f"{where}: field 'posterior.draws' has {f.name} ="
                f" {float(table[outside[0], j])!r}, outside the recipe's bounds"
                f" [{f.lower!r}, {f.upper!r}]; allowed: draws within the bounds (a"
                " posterior of the recipe it was fitted with)"
            )
    return table


def _fitted_step(doc, exp, where) -> tuple[float, str]:
    """(the step (s) the fit ran `exp` at, what it is for a message): result.json's
    experiments.NAME.dt (a tol may have refined the recipe's), else the recipe's, else
    the model's default."""
    experiments = doc.get("experiments")
    entry = experiments.get(exp.name) if isinstance(experiments, dict) else None
    dt = entry.get("dt") if isinstance(entry, dict) else None
    if dt is None:
        if exp.dt:
            return exp.dt, f"dt (the recipe's, experiment {exp.name!r})"
        step = default_step(exp.model, exp.t_end)
        return step, f"dt (the {exp.model.name} model's default)"
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not 0 < dt < math.inf:
        raise InputError(
            f"{where}: field 'experiments.{exp.name}.dt' = {dt!r} is not allowed: it must"
            " be a step > 0 s (or null: the recipe's)"
        )
    return float(dt), f"dt (the fit's, {where} field 'experiments.{exp.name}.dt')"


def _number(table: dict, key: str, field: str, where, null=False) -> float:
    """result.json's table[key] as a float (NaN for null where `null` allows it: no
    standard error, a parameter that is not identifiable); refused otherwise, naming
    the field."""
    value = table.get(key)
    if value is None and null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        allowed = "a number, or null" if null else "a number"
        raise InputError(
            f"{where}: field '{field}.{key}' = {value!r} is not allowed: {allowed}"
        )
    return float(value)


def _matrix(rows, p: int, where) -> np.ndarray:
    """result.json's covariance matrix: p rows of p numbers or nulls (NaN)."""
    if (
        not isinstance(rows, list)
        or len(rows) != p
        or not all(isinstance(row, list) and len(row) == p for row in rows)
        or not all(
            x is None or (isinstance(x, (int, float)) and not isinstance(x, bool))
            for row in rows
            for x in row
        )
    ):
        raise InputError(
            f"{where}: field 'covariance.matrix' is not allowed: {p} rows of {p}"
            " numbers (or null where not identifiable), one per fitted parameter"
        )
    return np.array([[np.nan if x is None else x for x in row] for row in rows], float)


def gauss_newton_draws(doc, problem, n: int, rng, where) -> np.ndarray:
    """(n, p) draws of the free parameters from N(fitted, covariance), in bounds."""
    names = list(problem.names)
    missing = [k for k in names if k not in doc["params"]]
    if missing or set(doc["params"]) - set(names):
        raise InputError(
            f"{where}: field 'params' names {', '.join(doc['params'])}; the recipe's"
            f" free parameters are {', '.join(names)}: allowed: the recipe it was fitted"
            " with"
        )
    mean = np.array([_number(doc["params"], k, "params", where) for k in names])
    for f, value in zip(problem.free, mean.tolist(), strict=True):
        if not (math.isfinite(value) and f.lower <= value <= f.upper):
            raise InputError(
                f"{where}: field 'params.{f.name}' = {value!r} is not allowed: the"
                f" fitted value lies within the recipe's bounds [{f.lower!r},"
                f" {f.upper!r}]"
            )
    se = np.array([_number(doc["stderr"], k, "stderr", where, True) for k in names])
    for k, value in zip(names, se.tolist(), strict=True):
        if not (math.isnan(value) or 0 <= value < math.inf):
            raise InputError(
                f"{where}: field 'stderr.{k}' = {value!r} is not allowed: a standard"
                " error >= 0 (finite), or null where the parameter is not identifiable"
            )
    ok = np.isfinite(se) & (se > 0)
    cov = np.diag(np.where(ok, se, 0.0) ** 2)
    # result.json's covariance is the unscaled (J^T J)^-1; a misfit scales the stated
    # standard errors by stderr_scale, and the draws follow them. A hand-edited one
    # was taken as 1 where it was no number, and 1e300 overflowed scale**2 (a
    # traceback; until 2026-12-25)
    scale = doc.get("stderr_scale", 1.0)
    number = isinstance(scale, (int, float)) and not isinstance(scale, bool)
    if not (number and 0 < scale < math.inf):
        raise InputError(
            f"{where}: field 'stderr_scale' = {scale!r} is not allowed: a number > 0"
            " (finite; 1 where the fit is no misfit)"
        )
    given = doc.get("covariance")
    if isinstance(given, dict) and given.get("names") == names:
        m = _matrix(given.get("matrix"), len(names), where)
        if m.shape == (len(names), len(names)):
            with np.errstate(over="ignore"):  # not finite: the standard errors alone
                sub = m[np.ix_(ok, ok)] * scale * scale
            if np.all(np.isfinite(sub)):
                cov[np.ix_(ok, ok)] = sub
    draws = np.tile(mean, (n, 1))
    if ok.any():
        sub = cov[np.ix_(ok, ok)]
        w, v = np.linalg.eigh((sub + sub.T) / 2)
        # a covariance's eigenvalues are >= 0 but for rounding, which the clip below
        # removes; a hand-edited negative variance was clipped too (until 2026-12-25:
        # draws without spread along it, silently)
        if w[0] < -1e-9 * np.abs(w).max():
            raise InputError(
                f"{where}: field 'covariance.matrix' is not allowed: it is no covariance"
                f" (an eigenvalue {float(w[0]):.3g} < 0); allowed: a symmetric matrix"
                " with eigenvalues >= 0, as the fit wrote it"
            )
        factor = v * np.sqrt(np.clip(w, 0, None))
        draws[:, ok] = mean[ok] + rng.standard_normal((n, int(ok.sum()))) @ factor.T
    lower = np.array([f.lower for f in problem.free])
    upper = np.array([f.upper for f in problem.free])
    return np.clip(draws, lower, upper)


def run(args) -> int:
    from ..io.files import staged, write_table
    from ..io.recipe import load_recipe
    from ..models.protocol import column_unit
    from ..report.fit_figures import plot_prediction
    from ..solvers.integrate import simulate_batch
    from ..solvers.run_limits import check_run, sample_bytes

    doc, path = _read_result(args.result)
    if args.samples < 2 or args.samples > 100_000:
        raise InputError(f"--samples = {args.samples} is not allowed: 2 to 100000")
    if args.seed < 0:
        raise InputError(f"--seed = {args.seed} is not allowed: an integer >= 0")
    # the traces' files are not read: a prediction needs the recipe, not the data
    problem, _, _ = load_recipe(_recipe_path(doc, path), data=False)
    experiments = {e.name: e for e in problem.experiments}
    name = args.experiment or next(iter(experiments))
    if name not in experiments:
        raise InputError(
            f"--experiment = {name!r} is not an experiment of the recipe; allowed:"
            f" {', '.join(experiments)}"
        )
    exp = experiments[name]
    values, options = parse_assignments(args.set, type(exp.model))
    if options:
        raise InputError(
            f"--set {next(iter(options))} is not allowed in predict: it changes the"
            " model; allowed: parameters only"
        )
    listed = next((k for k, v in values.items() if np.ndim(v)), None)
    if listed is not None:  # the draws run batched, one value per parameter and draw
        raise InputError(
            f"--set {listed}=... with one value per segment is not allowed in predict;"
            f" allowed: one number for {listed}, the same for every segment"
        )
    check_used(values, exp.model)
    # a bad --set: one line, before anything runs; the values change what depends on
    # them as in the fit (`Experiment.with_values`: the lift's I = m R^2)
    exp.with_values(values).check()
    t_end = exp.t_end if args.t_end is None else args.t_end
    dt, step = _fitted_step(doc, exp, path)
    # a message names what the user wrote: --t-end, or the recipe's t_end
    given = args.t_end is not None
    t_end, dt, _ = check_run(
        t_end,
        dt,
        1,
        horizon="--t-end" if given else f"t_end (the recipe's, experiment {name!r})",
        step=step,
        remedy="a shorter --t-end" if given else "a shorter t_end (--t-end)",
    )
    # the draws' saved trajectories together, before anything is written: until
    # 2026-12-25 simulate_batch refused them after the "predicting" line, in the
    # library's words ("fewer designs")
    per_sample = sample_bytes(exp.model, exp.params, n_designs=args.samples)
    check_run(
        t_end,
        dt,
        1,
        per_sample,
        horizon="--t-end" if given else f"t_end (the recipe's, experiment {name!r})",
        step=step,
        remedy=f"fewer --samples than {args.samples} or a shorter --t-end",
    )
    rng = np.random.default_rng(args.seed)
    draws = _posterior(doc, problem.free, path)
    source = "draws (posterior)"
    if draws is None:
        draws = gauss_newton_draws(doc, problem, args.samples, rng, path)
        source = "draws (Gauss-Newton normal approximation)"
    else:
        draws = draws[
            rng.choice(len(draws), args.samples, replace=len(draws) < args.samples)
        ]
    own = [j for j, k in enumerate(problem.names) if k in exp.params.names()]
    changes = {problem.names[j]: draws[:, j] for j in own}
    changes.update(
        {k: np.full(len(draws), float(np.asarray(v))) for k, v in values.items()}
    )
    out = prepare_out(args.out)
    # what --set changed, so that the figure and the line say which prediction it is
    where = "".join(f", {k} = {float(np.asarray(v)):g}" for k, v in values.items())
    print(f"predicting {name}{where} to {t_end:g} s from {len(draws)} {source}")
    if doc.get("converged") is False:  # (absent in a hand-made result: not claimed)
        print(
            f"warning: the fit in {path} did NOT converge: its values and their"
            " uncertainty are not the fit's optimum, and neither is this prediction"
        )
    params = exp.with_values(changes)  # as the fit ran them: I = m R^2 follows m, R
    # the model's notes on the draws (a planar phase too short for the smoothing), from
    # their plain values before the run, each with how many draws it applies to
    show_notes(
        f"{note} ({int(np.count_nonzero(applies)):,} of {len(draws):,} draws)"
        for note, applies in exp.model.batch_notes(params, t_end)
    )
    traj = simulate_batch(exp.model, params, t_end, dt, scheme=exp.scheme)
    # the bands are over the draws that ran ok: a diverged draw's states are not
    # finite, and one would make every percentile NaN
    ok = np.asarray(traj.ok, bool)
    if not ok.all():
        kept = (
            f"the bands are over the {int(ok.sum())} that did" if ok.any() else "none did"
        )
        print(
            f"warning: {int((~ok).sum())} of {len(ok)} draws did not run ok (diverged or"
            f" outside the model's envelope): {kept}"
        )
    cols = exp.model.columns()
    table = {"t [s]": np.asarray(traj.t[0] if np.ndim(traj.t) > 1 else traj.t)}
    panels = []
    for field in ("q", "v", "T"):
        data = np.asarray(getattr(traj, field))[ok]  # (ok draws, steps, columns)
        for i, col in enumerate(cols[field]):
            unit = column_unit(exp.model, col)
            lo, mid, hi = (
                np.percentile(data[..., i], BAND, axis=0)
                if ok.any()
                else np.full((len(BAND), data.shape[1]), np.nan)
            )
            table[f"{col}_median [{unit}]"] = mid
            table[f"{col}_p2.5 [{unit}]"] = lo
            table[f"{col}_p97.5 [{unit}]"] = hi
            panels.append((col, lo, mid, hi))
    title = f"prediction: {name}{where}, {len(draws)} {source}"
    with staged(out) as stage:
        write_table(stage / "prediction.csv", table)
        plot_prediction(table["t [s]"], panels, title, stage / "prediction.png")
    print(f"wrote {out}/prediction.csv, prediction.png")
    return 0
