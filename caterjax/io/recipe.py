"""Fit recipes: a TOML file -> Problem + Settings -> result.json, table and figures.

The format, field by field, is in fit/README.md. Every error names the recipe, the
field, the value and what is allowed, and is raised before anything is compiled.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from ..errors import InputError, closest
from ..inference.measurements import EventTime, Experiment, PointValue, TraceMeasurement
from ..inference.problem import FreeParameter, Problem, default_bounds
from ..models.crawl import CrawlModel
from ..models.lift import LiftModel
from ..models.parameters import lift_params, preset
from ..optim.engine import OPTIMIZER_KEYS, Settings
from ..solvers.integrate import _check_run
from .traces import load_trace

TOP = ("title", "fit", "free", "experiment", "measurement")
FIT_KEYS = (*OPTIMIZER_KEYS, "profile")
FREE_KEYS = ("init", "lower", "upper")
EXPERIMENT_KEYS = (
    "name",
    "model",
    "preset",
    "activation",
    "n_segments",
    "t_end",
    "dt",
    "set",
)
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
    "trace": ("experiment", "type", "label", "source", "file", "columns", "sigma"),
}


class _Reader:
    """Typed access to one TOML table, with errors that name the recipe and field."""

    def __init__(self, recipe: Path, where: str, table, allowed):
        self.recipe, self.where = recipe, where
        if not isinstance(table, dict):
            self.fail(f"{where} must be a table, not {type(table).__name__}")
        for key in table:
            if key not in allowed:
                self.fail(
                    f"unknown field {self.path(key)!r}{closest(key, allowed)}; allowed:"
                    f" {', '.join(allowed)}"
                )
        self.table = table

    def path(self, key):
        return f"{self.where}.{key}" if self.where else key

    def fail(self, message):
        raise InputError(f"recipe {self.recipe}: {message}")

    def get(self, key, kind, default=...):
        if key not in self.table:
            if default is ...:
                self.fail(f"missing field {self.path(key)!r}")
            return default
        value = self.table[key]
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                self.fail(
                    f"{self.path(key)} = {value!r} is not allowed: it must be a number"
                )
            if not math.isfinite(value):
                self.fail(f"{self.path(key)} = {value!r} is not allowed: it must be finite")
            return float(value)
        if kind is int:
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                self.fail(f"{self.path(key)} = {value!r} is not allowed: an integer >= 1")
            return value
        if not isinstance(value, kind):
            self.fail(
                f"{self.path(key)} = {value!r} is not allowed: it must be a {kind.__name__}"
            )
        return value


def _experiment(recipe, index, table) -> Experiment:
    r = _Reader(recipe, f"experiment[{index}]", table, EXPERIMENT_KEYS)
    name = r.get("name", str)
    kind = r.get("model", str)
    if kind not in ("crawl", "lift"):
        r.fail(f"{r.path('model')} = {kind!r} is not allowed: choose crawl or lift")
    params, activation = preset(kind, r.get("preset", str, "paper"))
    activation = r.get("activation", str, activation)
    values = {}
    sets = r.get("set", dict, {})
    names = params.names()
    for key in sets:
        if key not in names:
            r.fail(f"unknown parameter {key!r} in {r.path('set')}{closest(key, names)}")
        values[key] = _Reader(recipe, r.path("set"), sets, names).get(key, float)
    if kind == "crawl":
        model = CrawlModel(n_segments=r.get("n_segments", int, 2), activation=activation)
        params = params.replace(**values)
    else:
        if "n_segments" in table:
            r.fail(f"{r.path('n_segments')} is not allowed for lift: it has one segment")
        model = LiftModel(activation=activation)
        params = lift_params(params, **values)
    try:
        params.check(model.n_segments)
        dt = r.get("dt", float, model.default_dt)
        t_end, dt, _ = _check_run(r.get("t_end", float), dt, 1)
    except InputError as err:
        r.fail(f"{r.where}: {err}")
    return Experiment(name, model, params, t_end, dt)


def _measurement(recipe, index, table, experiments: dict):
    where = f"measurement[{index}]"
    kind = table.get("type") if isinstance(table, dict) else None
    if kind not in MEASUREMENT_KEYS:
        raise InputError(
            f"recipe {recipe}: {where}.type = {kind!r} is not allowed: choose one of"
            f" {', '.join(MEASUREMENT_KEYS)}"
        )
    r = _Reader(recipe, where, table, MEASUREMENT_KEYS[kind])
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
        columns = r.get("columns", list, None)
        trace = load_trace(path, columns)
        columns = columns or list(trace.values)
        sigma = r.get("sigma", float, None)
        items = []
        for col in columns:
            if sigma is None and col not in trace.sigma:
                r.fail(f"{where}: trace {path.name} has no sigma_{col} column; give sigma")
            s = np.full_like(trace.t, sigma) if sigma is not None else trace.sigma[col]
            items.append(
                TraceMeasurement(
                    exp_name,
                    col,
                    trace.t,
                    trace.values[col],
                    s,
                    f"{label}: {col}, {len(trace.t)} points",
                )
            )
    for item in items:
        try:
            item.validate(experiments[exp_name])
        except InputError as err:
            r.fail(f"{where}: {err}")
    return items


def read_toml(path, what: str) -> dict:
    """Parse a TOML file (a recipe or a spec); InputError if missing or malformed."""
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(f"{what} {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{what} {path} cannot be read: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{what} {path} is not valid TOML: {err}") from None


def _seed(r: _Reader) -> int:
    seed = r.table.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        r.fail(f"fit.seed = {seed!r} is not allowed: an integer >= 0")
    return seed


def load_recipe(path) -> tuple[Problem, Settings, dict]:
    """Read and validate a recipe: (problem, settings, the raw TOML document)."""
    recipe = Path(path)
    doc = read_toml(recipe, "recipe")
    top = _Reader(recipe, "", doc, TOP)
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
    for i, table in enumerate(top.get("measurement", list)):
        measurements += _measurement(recipe, i, table, experiments)
    if not measurements:
        top.fail("no [[measurement]] given")
    free = []
    free_doc = top.get("free", dict)
    if not free_doc:
        top.fail("no [free.NAME] parameter given")
    for name, table in free_doc.items():
        r = _Reader(recipe, f"free.{name}", table, FREE_KEYS)
        owners = [e for e in experiments.values() if name in e.params.names()]
        if not owners:
            names = sorted({n for e in experiments.values() for n in e.params.names()})
            r.fail(
                f"free parameter {name!r} is not a parameter of any experiment"
                f"{closest(name, names)}"
            )
        lo, hi = default_bounds(type(owners[0].params), name)
        init = float(np.asarray(getattr(owners[0].params, name)))
        param = FreeParameter(
            name,
            r.get("init", float, init),
            r.get("lower", float, lo),
            r.get("upper", float, hi),
        )
        try:
            param.check()
        except InputError as err:
            r.fail(str(err))
        free.append(param)
    fit = top.get("fit", dict, {})
    f = _Reader(recipe, "fit", fit, FIT_KEYS)
    optimizer = f.get("optimizer", str, "lbfgs")
    if optimizer not in ("lbfgs", "adam"):
        f.fail(f"fit.optimizer = {optimizer!r} is not allowed: choose lbfgs or adam")
    defaults = Settings()
    settings = Settings(
        optimizer=optimizer,
        learning_rate=f.get("learning_rate", float, defaults.learning_rate),
        starts=f.get("starts", int, defaults.starts),
        seed=_seed(f),
        max_iter=f.get("max_iter", int, defaults.max_iter),
        gtol=f.get("gtol", float, defaults.gtol),
        ftol=f.get("ftol", float, defaults.ftol),
        profile=f.get("profile", bool, defaults.profile),
    )
    problem = Problem(tuple(experiments.values()), tuple(measurements), tuple(free))
    problem.validate()
    return problem, settings, doc
