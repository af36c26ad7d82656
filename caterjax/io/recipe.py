"""Fit recipes: a TOML file -> Problem + Settings -> result.json, table and figures.

The format, field by field, is in fit/README.md. Every error names the recipe, the
field, the value and what is allowed, and is raised before anything is compiled.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..errors import InputError, closest
from ..inference.measurements import (
    HUBER_K,
    LOSSES,
    EventTime,
    Experiment,
    PointValue,
    TraceMeasurement,
)
from ..inference.problem import Problem
from ..models import registry
from ..optim.bounds import FreeParameter, default_bounds
from ..optim.engine import OPTIMIZER_KEYS, Settings
from ..solvers.run_limits import check_run, sample_bytes
from ..solvers.schemes import scheme_named
from .programme import read_programme_option
from .toml import RUN_KEYS, TableReader, read_toml
from .traces import SIGMA_PREFIX, load_trace

TOP = ("title", "fit", "free", "experiment", "measurement")
FIT_KEYS = (*OPTIMIZER_KEYS, "profile", "posterior", "screen")
MAX_SCREEN = 10**6  # screened points at most (evaluated in batches: time, not memory)
FREE_KEYS = ("init", "lower", "upper", "prior")
POSTERIOR_KEYS = (
    "method",
    "samples",
    "warmup",
    "chains",
    "target_accept",
    "metric",
    "seed",
)
EXPERIMENT_KEYS = ("name", *RUN_KEYS, "scheme", "set")
MEASUREMENT_KEYS = {
    "event": (
        "experiment",
        "type",
        "label",
        "source",
        "column",
        "level",
        "level_deg",
        "value",
        "sigma",
    ),
    "point": ("experiment", "type", "label", "source", "column", "time", "value", "sigma"),
    "trace": (
        *("experiment", "type", "label", "source", "file", "columns", "sigma"),
        *("time_offset", "loss", "huber_k", "nu"),
    ),
}
OFFSET_KEYS = ("init", "lower", "upper")


def _noise_guess(values) -> float:
    """A starting sigma for sigma = "fit": the MAD of second differences (a smooth
    signal's curvature hardly shows in them), scaled to a Gaussian's sigma."""
    d2 = np.diff(values, 2) if len(values) > 2 else np.diff(values)
    mad = float(np.median(np.abs(d2 - np.median(d2)))) if d2.size else 0.0
    guess = mad / 0.6745 / math.sqrt(6.0)
    return guess if guess > 0 else max(float(np.ptp(values)), 1.0) * 1e-3


def _trace_extras(r, where, exp_name, experiments, nuisance) -> dict:
    """A trace's time_offset (a nuisance free parameter) and robust loss fields."""
    extras = {}
    if "time_offset" in r.table:
        o = TableReader(
            r.recipe, r.path("time_offset"), r.get("time_offset", dict), OFFSET_KEYS
        )
        name = f"time_offset.{exp_name}"
        param = FreeParameter(
            name, o.get("init", float, 0.0), o.get("lower", float), o.get("upper", float)
        )
        try:
            param.check()
        except InputError as err:
            o.fail(f"{o.where}: {err}")
        if name in nuisance and nuisance[name] != param:
            o.fail(
                f"{o.where} differs from another trace's time_offset of experiment"
                f" {exp_name!r}; allowed: one offset per experiment (the same table)"
            )
        nuisance[name] = param
        extras["offset"] = name
    loss = r.get("loss", str, "l2")
    if loss not in LOSSES:
        r.fail(
            f"{r.path('loss')} = {loss!r} is not allowed: choose one of {', '.join(LOSSES)}"
        )
    for key, owner in (("huber_k", "huber"), ("nu", "student_t")):
        if key in r.table and loss != owner:
            r.fail(
                f"{r.path(key)} is not allowed with loss = {loss!r}: only with {owner!r}"
            )
    k = r.get("huber_k", float, HUBER_K) if loss == "huber" else r.get("nu", float, 4.0)
    if loss != "l2" and not k > 0:
        key = "huber_k" if loss == "huber" else "nu"
        r.fail(f"{r.path(key)} = {k!r} is not allowed: it must be > 0")
    extras.update(loss=loss, loss_k=k if loss != "l2" else 0.0)
    return extras


def _experiment(recipe, index, table) -> Experiment:
    r = TableReader(recipe, f"experiment[{index}]", table, EXPERIMENT_KEYS)
    name = r.get("name", str)
    try:
        cls = registry.get(r.get("model", str), r.path("model"))
    except InputError as err:
        r.fail(str(err))
    sets = r.get("set", dict, {})
    names = cls.params_type.names()
    values = {}
    for key in sets:
        if key not in names:
            r.fail(str(registry.unknown_parameter(key, cls, r.path("set"))))
        values[key] = TableReader(recipe, r.path("set"), sets, names).get(key, float)
    options = {}
    if "n_segments" in table:
        if "n_segments" not in cls.options:
            r.fail(
                f"{r.path('n_segments')} is not allowed for {cls.name}: it has one segment"
            )
        options["n_segments"] = r.get("n_segments", int)
    options.update(read_programme_option(r, cls, r.where))
    try:
        model, params = registry.build(
            cls.name,
            preset_name=r.get("preset", str, None),
            activation=r.get("activation", str, None),
            options=options,
            values=values,
            where=r.path("set"),
        )
        dt = r.get("dt", float, model.default_dt)
        t_end, dt, _ = check_run(r.get("t_end", float), dt, 1)
        check_run(t_end, dt, 1, sample_bytes(model, params))  # fits in memory
    except InputError as err:
        r.fail(f"{r.where}: {err}")
    scheme = r.get("scheme", str, None)
    if scheme is not None:
        try:
            scheme = scheme_named(r.path("scheme"), scheme, model)
        except InputError as err:
            r.fail(str(err))
    return Experiment(name, model, params, t_end, dt, scheme)


def _columns(r: TableReader) -> list[str] | None:
    """A trace measurement's `columns`: distinct value column names, or None (all)."""
    columns = r.get("columns", list, None)
    if columns is None:
        return None
    field = r.path("columns")
    if not columns:
        r.fail(f"{field} = [] is not allowed: a non-empty list of column names")
    for name in columns:
        if not isinstance(name, str):
            r.fail(
                f"{field} = {columns!r} is not allowed: a list of column names (text),"
                " e.g. ['phi']"
            )
        if name.startswith(SIGMA_PREFIX):
            r.fail(
                f"{field} lists {name!r}, a standard-deviation column; allowed: value"
                f" columns (sigma_<name> is the sigma of <name>: list"
                f" {name.removeprefix(SIGMA_PREFIX)!r})"
            )
    if len(set(columns)) != len(columns):
        r.fail(f"{field} = {columns!r} repeats a column; allowed: distinct names")
    return columns


def _measurement(recipe, index, table, experiments: dict, nuisance: dict):
    where = f"measurement[{index}]"
    kind = table.get("type") if isinstance(table, dict) else None
    if kind not in MEASUREMENT_KEYS:
        raise InputError(
            f"recipe {recipe}: {where}.type = {kind!r} is not allowed: choose one of"
            f" {', '.join(MEASUREMENT_KEYS)}"
        )
    r = TableReader(recipe, where, table, MEASUREMENT_KEYS[kind])
    default_exp = next(iter(experiments)) if len(experiments) == 1 else ...
    exp_name = r.get("experiment", str, default_exp)
    if exp_name not in experiments:
        r.fail(
            f"{r.path('experiment')} = {exp_name!r} is not defined"
            f"{closest(exp_name, experiments)}; allowed: {', '.join(experiments)}"
        )
    label = r.get("label", str, f"{where} ({kind})")
    source = r.get("source", str, "")
    if source and kind != "trace":  # a trace's provenance is its file
        label = f"{label} [{source}]"
    if kind == "event":
        if ("level" in table) == ("level_deg" in table):
            r.fail(f"{where} needs exactly one of level (rad or m) and level_deg (degrees)")
        level = (
            r.get("level", float)
            if "level" in table
            else math.radians(r.get("level_deg", float))
        )
        items = [
            EventTime(
                exp_name,
                r.get("column", str),
                level,
                r.get("value", float),
                r.get("sigma", float),
                label,
            )
        ]
    elif kind == "point":
        items = [
            PointValue(
                exp_name,
                r.get("column", str),
                r.get("time", float),
                r.get("value", float),
                r.get("sigma", float),
                label,
            )
        ]
    else:
        path = (recipe.parent / r.get("file", str)).resolve()
        columns = _columns(r)
        trace = load_trace(path, columns)
        columns = columns or list(trace.values)
        fit_sigma = table.get("sigma") == "fit"
        if isinstance(table.get("sigma"), str) and not fit_sigma:
            r.fail(
                f"{r.path('sigma')} = {table['sigma']!r} is not allowed: a number (the"
                ' column\'s unit) or "fit"'
            )
        sigma = None if fit_sigma else r.get("sigma", float, None)
        extras = _trace_extras(r, where, exp_name, experiments, nuisance)
        if "offset" in extras:
            lowest = nuisance[extras["offset"]].lower
            exp = experiments[exp_name]
            if float(trace.t[-1]) - lowest > exp.t_end * (1 + 1e-12):
                r.fail(
                    f"{r.path('time_offset')}: the last sample t = {float(trace.t[-1])!r}"
                    f" s at the lowest offset {lowest!r} s is model time"
                    f" {float(trace.t[-1]) - lowest!r} s, past t_end = {exp.t_end} s;"
                    " allowed: t_end >= last data time - time_offset.lower"
                )
        items = []
        for col in columns:
            if sigma is None and not fit_sigma and col not in trace.sigma:
                r.fail(
                    f"{where}: trace {path.name} has no sigma_{col} column; give sigma"
                    ' (a number, or "fit")'
                )
            keep = ~np.isnan(trace.values[col])
            if keep.sum() < 2:
                r.fail(
                    f"{where}: column {col!r} of {path.name} has {int(keep.sum())} values"
                    " (the others are empty); allowed: at least 2"
                )
            t, y = trace.t[keep], trace.values[col][keep]
            if fit_sigma:
                s = np.full_like(
                    t, trace.sigma[col][keep][0] if col in trace.sigma else _noise_guess(y)
                )
            else:
                s = np.full_like(t, sigma) if sigma is not None else trace.sigma[col][keep]
            missing = trace.missing(col)
            note = f", {missing} missing" if missing else ""
            items.append(
                TraceMeasurement(
                    exp_name,
                    col,
                    t,
                    y,
                    s,
                    f"{label}: {col}, {len(t)} points{note}",
                    sigma_fit=fit_sigma,
                    missing=missing,
                    **extras,
                )
            )
    for item in items:
        try:
            item.validate(experiments[exp_name])
        except InputError as err:
            r.fail(f"{where}: {err}")
    return items


def _screen(f: TableReader, starts: int) -> int:
    """[fit] screen: 0 (none) or the number of points screened for the starts."""
    screen = f.table.get("screen", 0)
    low = max(1, starts - 1)
    integer = isinstance(screen, int) and not isinstance(screen, bool)
    if not integer or (screen != 0 and not (starts >= 2 and low <= screen <= MAX_SCREEN)):
        f.fail(
            f"{f.path('screen')} = {screen!r} is not allowed: 0 (no screening) or, with"
            f" starts >= 2, an integer from max(1, starts - 1) = {low} to {MAX_SCREEN}"
        )
    return screen


def _posterior(recipe, f: TableReader):
    """[fit] posterior = { method, samples, warmup, chains, target_accept, metric,
    seed } -> PosteriorSettings."""
    from ..inference import posterior

    table = f.get("posterior", dict)
    r = TableReader(recipe, f.path("posterior"), table, POSTERIOR_KEYS)
    base = posterior.PosteriorSettings()
    method = r.get("method", str, base.method)
    if method not in posterior.METHODS:
        r.fail(
            f"{r.path('method')} = {method!r} is not allowed: choose one of"
            f" {', '.join(posterior.METHODS)}"
        )
    values = {}
    for key, most in (("samples", 100_000), ("warmup", 100_000), ("chains", 64)):
        values[key] = r.get(key, int, getattr(base, key))
        if values[key] > most:
            r.fail(f"{r.path(key)} = {values[key]!r} is not allowed: at most {most}")
    if values["samples"] < 4:
        r.fail(f"{r.path('samples')} = {values['samples']!r} is not allowed: at least 4")
    accept = r.get("target_accept", float, base.target_accept)
    if not 0.5 <= accept < 1.0:
        r.fail(
            f"{r.path('target_accept')} = {accept!r} is not allowed: a number from"
            " 0.5 to below 1"
        )
    metric = r.get("metric", str, base.metric)
    if metric not in posterior.METRICS:
        r.fail(
            f"{r.path('metric')} = {metric!r} is not allowed: choose one of"
            f" {', '.join(posterior.METRICS)}"
        )
    if not posterior.have_blackjax():
        r.fail(f"{f.path('posterior')} needs the blackjax sampler: {posterior.INSTALL}")
    return posterior.PosteriorSettings(
        method=method, seed=r.seed(), target_accept=accept, metric=metric, **values
    )


def _prior(r: TableReader, name: str, lower: float, upper: float):
    """[free.NAME] prior = { normal = [mu, sd] } or { lognormal = [median, sd_log] }."""
    from ..inference.priors import PRIOR_KINDS

    table = r.get("prior", dict, None)
    if table is None:
        return None
    field = r.path("prior")
    allowed = "{ normal = [mean, sd] } or { lognormal = [median, sd_log] }"
    if len(table) != 1 or next(iter(table)) not in PRIOR_KINDS:
        r.fail(f"{field} = {table!r} is not allowed: {allowed}")
    kind, pair = next(iter(table.items()))
    ok = (
        isinstance(pair, list)
        and len(pair) == 2
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in pair)
        and all(math.isfinite(x) for x in pair)
    )
    if not ok or not pair[1] > 0 or (kind == "lognormal" and not pair[0] > 0):
        r.fail(
            f"{field}.{kind} = {pair!r} is not allowed: two finite numbers, sd > 0"
            + (" and median > 0" if kind == "lognormal" else "")
        )
    if kind == "lognormal" and lower < 0:
        r.fail(
            f"{field}: a lognormal prior needs {name} > 0; allowed: lower >= 0 (it is"
            f" {lower:g})"
        )
    return (kind, float(pair[0]), float(pair[1]))


def load_recipe(path) -> tuple[Problem, Settings, dict]:
    """Read and validate a recipe: (problem, settings, the raw TOML document)."""
    recipe = Path(path)
    doc = read_toml(recipe, "recipe")
    top = TableReader(recipe, "", doc, TOP)
    exps = top.get("experiment", list)
    if not exps:
        top.fail("no [[experiment]] given")
    experiments = {}
    for i, table in enumerate(exps):
        exp = _experiment(recipe, i, table)
        if exp.name in experiments:
            top.fail(f"experiment[{i}].name = {exp.name!r} is used twice")
        experiments[exp.name] = exp
    measurements = []
    nuisance: dict = {}  # time offsets: name -> FreeParameter, fitted after `free`
    for i, table in enumerate(top.get("measurement", list)):
        measurements += _measurement(recipe, i, table, experiments, nuisance)
    if not measurements:
        top.fail("no [[measurement]] given")
    free = []
    free_doc = top.get("free", dict)
    if not free_doc:
        top.fail("no [free.NAME] parameter given")
    for name, table in free_doc.items():
        r = TableReader(recipe, f"free.{name}", table, FREE_KEYS)
        owners = [e for e in experiments.values() if name in e.params.names()]
        if not owners:
            names = sorted({n for e in experiments.values() for n in e.params.names()})
            r.fail(
                f"free parameter {name!r} is not a parameter of any experiment"
                f"{closest(name, names)}"
            )
        for i, table in enumerate(exps):
            if name in (table.get("set") or {}):
                r.fail(
                    f"{name} is both fixed (experiment[{i}].set.{name}) and free"
                    f" (free.{name}); allowed: one of the two"
                )
        params_type = type(owners[0].params)
        lo, hi = default_bounds(params_type, name)
        init = float(np.asarray(getattr(owners[0].params, name)))
        param = FreeParameter(
            name,
            r.get("init", float, init),
            r.get("lower", float, lo),
            r.get("upper", float, hi),
        )
        param = dataclasses.replace(param, prior=_prior(r, name, param.lower, param.upper))
        for side, value in (("lower", param.lower), ("upper", param.upper)):
            if not lo <= value <= hi:
                r.fail(
                    f"free.{name}.{side} = {value!r} is not allowed: {name} must be"
                    f" {params_type.info(name)['allowed']}, so its bounds must lie"
                    f" within [{lo:g}, {hi:g}]"
                )
        try:
            param.check()
        except InputError as err:
            r.fail(str(err))
        free.append(param)
    free += nuisance.values()
    f = TableReader(recipe, "fit", top.get("fit", dict, {}), FIT_KEYS)
    settings = f.settings()
    settings = dataclasses.replace(
        settings,
        profile=f.get("profile", bool, settings.profile),
        posterior=_posterior(recipe, f) if "posterior" in f.table else None,
        screen=_screen(f, settings.starts),
    )
    problem = Problem(tuple(experiments.values()), tuple(measurements), tuple(free))
    problem.validate()
    return problem, settings, doc
