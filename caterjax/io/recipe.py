"""Fit recipes: a TOML file -> Problem + Settings -> result.json, table and figures.

The format, field by field, is in fit/README.md. Every error names the recipe, the
field, the value and what is allowed, and is raised before anything is compiled. The
[[measurement]] tables are read by `io.recipe_measurements`.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..errors import InputError, suggest
from ..inference.measurements import (
    Experiment,
)
from ..inference.problem import Problem
from ..models import registry
from ..models.gait import check_n_segments
from ..models.protocol import check_activation, check_used, unused_problem
from ..optim.bounds import FreeParameter, check_in_range, default_bounds
from ..optim.engine import OPTIMIZER_KEYS, Settings
from ..solvers.run_limits import check_run, default_step, sample_bytes
from ..solvers.schemes import scheme_named
from ..solvers.tolerance import MAX_REFINEMENTS, check_tol
from .programme import read_programme_option
from .recipe_measurements import read_measurement
from .toml import RUN_KEYS, TableReader, check_file_kind, read_toml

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
EXPERIMENT_KEYS = ("name", *RUN_KEYS, "scheme", "tol", "set")


def _experiment(recipe, index, table) -> Experiment:
    r = TableReader(recipe, f"experiment[{index}]", table, EXPERIMENT_KEYS)
    name = r.get("name", str)
    model = r.get("model", str)  # (its messages name the recipe already)
    try:
        cls = registry.get(model, r.path("model"))
    except InputError as err:
        r.fail(str(err))
    sets = r.get("set", dict, {})
    names = cls.params_type.names()
    values = {}
    for key in sets:
        if key not in names:
            r.fail(str(registry.unknown_parameter(key, cls, r.path("set"))))
        values[key] = TableReader(recipe, r.path("set"), sets, names).get(key, float)
        bad = cls.params_type.first_bad(key, values[key])
        if bad is not None:
            r.fail(
                f"{r.path('set')}.{key} = {bad!r} is not allowed: it must be"
                f" {cls.params_type.allowed_text(key)}"
            )
    options = {}
    if "n_segments" in table:
        if "n_segments" not in cls.options:
            r.fail(
                f"{r.path('n_segments')} is not allowed for {cls.name}: it has one segment"
            )
        n = table["n_segments"]
        if isinstance(n, bool) or not isinstance(n, int):
            r.get("n_segments", int)  # refused: "an integer", naming the recipe once
        try:
            n = check_n_segments(n, r.path("n_segments"))
        except InputError as err:
            r.fail(str(err))
        options["n_segments"] = n
    options.update(read_programme_option(r, cls, r.where))
    if "programme" in options and "n_segments" in options:  # written for one number
        written = options["programme"].n_segments
        if written != options["n_segments"]:
            r.fail(
                f"{r.path('programme')} = {table['programme']!r} is for {written}"
                f" segments; allowed: one for {r.path('n_segments')} ="
                f" {options['n_segments']}"
            )
    # read before the try below: their messages name the recipe and the field already
    preset, activation = r.get("preset", str, None), r.get("activation", str, None)
    try:
        if preset is not None:
            registry.preset(cls, preset, r.path("preset"))
        if activation is not None:
            check_activation(activation, r.path("activation"))
    except InputError as err:
        r.fail(str(err))
    t_end, dt = r.get("t_end", float), r.get("dt", float, None)
    try:  # what is left to refuse: a model's own checks of its options
        model, params = registry.build(
            cls.name, preset_name=preset, activation=activation, options=options
        )
    except InputError as err:
        r.fail(f"{r.where}: {err}")
    try:  # a value the run ignores: refused as such, before the relations
        check_used(values, model, r.path("set") + ".")
    except InputError as err:
        r.fail(str(err))
    try:  # the values' ranges are checked above: the relations between them
        params = cls.with_values(params, values)
        params.check(model.n_segments)
    except InputError as err:
        r.fail(f"{r.path('set')}: {err}")
    dt = default_step(model, t_end) if dt is None else dt
    try:
        t_end, dt, _ = check_run(t_end, dt, 1, where=f"{r.where}.")
        # fits in memory
        check_run(t_end, dt, 1, sample_bytes(model, params), where=f"{r.where}.")
    except InputError as err:
        r.fail(str(err))
    scheme = r.get("scheme", str, None)
    if scheme is not None:
        try:
            scheme = scheme_named(r.path("scheme"), scheme, model)
        except InputError as err:
            r.fail(str(err))
    tol = r.get("tol", float, None)
    try:
        tol = check_tol(r.path("tol"), tol)
    except InputError as err:
        r.fail(str(err))
    # the fit's step error runs the experiment at half its step; a tol may divide it by
    # 2^MAX_REFINEMENTS, and the analysis then saves every step
    halvings = MAX_REFINEMENTS if tol is not None else 0
    where, dt_field = f"{r.where}.", r.path("dt")
    try:
        finest = 2 ** (halvings + 1)
        check_run(t_end, dt / finest, 1, where=where, step=f"{dt_field} / {finest}")
        saved = sample_bytes(model, params)
        step = f"{dt_field} / {2**halvings}" if halvings else None
        check_run(t_end, dt / 2**halvings, 1, saved, where=where, step=step)
    except InputError as err:
        why = (
            f"with {r.path('tol')}, a fit may run {r.where} at dt / {finest}"
            f" ({halvings} halvings, then half that step for the step's error)"
            if tol is not None
            else f"a fit also runs {r.where} at half its step (the step's error)"
        )
        r.fail(f"{why}: {err}")
    return Experiment(name, model, params, t_end, dt, scheme, tol, tuple(values))


def _screen(f: TableReader, starts: int) -> int:
    """[fit] screen: 0 (none) or the number of points screened for the starts."""
    screen = f.table.get("screen", 0)
    low = max(1, starts - 1)
    integer = isinstance(screen, int) and not isinstance(screen, bool)
    if not integer or (screen != 0 and not (starts >= 2 and low <= screen <= MAX_SCREEN)):
        starts_field = f.path("starts")
        f.fail(
            f"{f.path('screen')} = {screen!r} is not allowed: 0 (no screening) or, with"
            f" {starts_field} >= 2, an integer from max(1, {starts_field} - 1) = {low} to"
            f" {MAX_SCREEN}"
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
    from ..inference.priors import LEAST_MASS, PRIOR_KINDS, prior_mass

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
            f"{field}: a lognormal prior needs {name} > 0; allowed: {r.path('lower')} >= 0"
            f" (it is {lower:g})"
        )
    mass = prior_mass(kind, float(pair[0]), float(pair[1]), lower, upper)
    if mass < LEAST_MASS:
        r.fail(
            f"{field}.{kind} = {pair!r} is not allowed: it puts {mass:.2g} of its mass"
            f" within {name}'s bounds [{lower:g}, {upper:g}] (a unit slip?); allowed: a"
            f" prior with at least {LEAST_MASS:g} of its mass within the bounds"
        )
    return (kind, float(pair[0]), float(pair[1]))


def _check_relations(r: TableReader, name: str, param, ends, owners) -> None:
    """A free parameter's start and bounds keep the relations between parameters (a
    coil's D_o > d) in every experiment it belongs to: a fit searches between the
    bounds, so a bound that breaks one would let it run impossible coils (until
    2026-12-24 `init = 5e-4` for L_D_o below L_d = 7.5e-4 m was fitted, and a free
    wire diameter could grow past its coil's). A bound left at the end of the
    parameter's range (the default: 0 or inf) is named as the field to add."""
    for key in ("init", "lower", "upper"):
        value = getattr(param, key)
        for e in owners:
            try:
                e.with_values({name: value}).check_relations()
            except InputError as err:
                if key in r.table or value not in ends:
                    r.fail(f"free.{name}.{key} = {value!r}: {err}")
                r.fail(
                    f"free.{name} needs {'an' if key == 'upper' else 'a'} {key}"
                    f" bound: at the default free.{name}.{key} = {value!r}, {err}"
                )


def load_recipe(path, data: bool = True) -> tuple[Problem, Settings, dict]:
    """Read and validate a recipe: (problem, settings, the raw TOML document).

    data=False reads no trace file: the problem's experiments and free parameters (the
    traces' time offsets among them) are the recipe's, its measurements only the events
    and points, and it is not validated as a problem to fit (what `caterjax predict`
    needs: a fit's result and its recipe, without the data it was fitted to)."""
    recipe = Path(path)
    doc = read_toml(recipe, "recipe")
    check_file_kind("recipe", recipe, doc, "recipe", TOP)
    top = TableReader(recipe, "", doc, TOP)
    top.get("title", str, "")  # text, if given (title = 3 was printed as the title)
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
    clocks: dict = {}  # experiment -> {offset name or None: first measurement index}
    for i, table in enumerate(top.get("measurement", list)):
        items = read_measurement(recipe, i, table, experiments, nuisance, data)
        for item in items:
            if item.kind == "trace":
                clocks.setdefault(item.experiment, {}).setdefault(item.offset, i)
        measurements += items
    for exp_name, offsets in clocks.items():
        if None in offsets and len(offsets) > 1:
            # one experiment is one recording: a trace left unshifted beside one with a
            # fitted offset would be compared on another clock
            shifted = min(i for name, i in offsets.items() if name is not None)
            top.fail(
                f"measurement[{offsets[None]}] has no time_offset, but"
                f" measurement[{shifted}], a trace of the same experiment {exp_name!r},"
                " has one; allowed: the same time_offset table on every trace of one"
                " experiment (they share its clock)"
            )
    if not top.get("measurement", list):  # (each table gives at least one)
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
                f"free.{name}: {name!r} is not a parameter of any experiment's model"
                f"{suggest(name, names)}"
            )
        if all(unused_problem(e.model, name, "") for e in owners):
            # none of its experiments runs with it: it would be "fitted" and come out
            # not identifiable, for a reason the report cannot tell
            r.fail(str(unused_problem(owners[0].model, name, f"free.{name}")))
        for i, table in enumerate(exps):
            if name in (table.get("set") or {}):
                r.fail(
                    f"{name} is both fixed (experiment[{i}].set.{name}) and free"
                    f" (free.{name}); allowed: one of the two"
                )
        params_type = type(owners[0].params)
        lo, hi = default_bounds(params_type, name)
        # the value its run uses where the stored one stands for another (a planar
        # phase_k = 0: the programme's duration_k), as optimize's [design] does
        init = (
            owners[0]
            .model.effective_values(owners[0].params)
            .get(name, float(np.asarray(getattr(owners[0].params, name))))
        )
        param = FreeParameter(
            name,
            r.get("init", float, init),
            r.get("lower", float, lo),
            r.get("upper", float, hi),
        )
        param = dataclasses.replace(param, prior=_prior(r, name, param.lower, param.upper))
        try:
            check_in_range(param, params_type)
        except InputError as err:
            r.fail(str(err))
        try:
            param.check()
        except InputError as err:
            given = "init" in r.table or not param.lower < param.upper
            r.fail(
                str(err)
                if given or param.lower < init < param.upper
                else f"{err} (free.{name}.init is not given: its default is"
                f" {name} of experiment {owners[0].name!r}; give an init between the"
                " bounds)"
            )
        _check_relations(r, name, param, (lo, hi), owners)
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
    if data:
        problem.validate()
    return problem, settings, doc
