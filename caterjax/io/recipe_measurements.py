"""A fit recipe's [[measurement]] tables: events, point values and traces (their
columns, sigma, time offset and robust loss), read into `inference.measurements`
objects. The format, field by field, is in fit/README.md; every error names the
recipe, the field, the value and what is allowed."""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError, closest
from ..inference.measurements import (
    HUBER_K,
    LOSSES,
    Z_MAX,
    EventTime,
    PointValue,
    TraceMeasurement,
    check_event_level,
)
from ..models.protocol import column_unit
from ..models.trajectory import check_angle_level
from ..optim.bounds import FreeParameter
from .toml import TableReader
from .traces import SIGMA_PREFIX, column_hint, load_trace, trace_unit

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
            param.check(field=o.where)
        except InputError as err:
            hint = (
                f" ({o.where}.init is not given: its default is 0; give an init between"
                " the bounds)"
                if "init" not in o.table and param.lower < param.upper
                else ""
            )
            o.fail(f"{err}{hint}")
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


def _exp_field(experiments: dict, name: str) -> str:
    """An experiment's table as the recipe writes it: experiment[i]."""
    return f"experiment[{list(experiments).index(name)}]"


def _check_column(r, shown: str, name: str, exp, exp_field: str, event=False) -> None:
    """A measured column `name` must be one of the experiment's model (an event time's:
    a coordinate); `shown` names it as the recipe writes it ("measurement[0].column =
    'x1'")."""
    cols = exp.model.columns()
    allowed = cols["q"] if event else cols["q"] + cols["v"] + cols["T"]
    if name in allowed:
        return
    model = f"the {exp.model.name} model of {exp_field}"
    if event:
        r.fail(
            f"{shown} is not allowed for an event time; allowed: {', '.join(allowed)}"
            f" (the coordinates of {model})"
        )
    r.fail(
        f"{shown} is not a column of {model} ({exp.model.activation} activation)"
        f"{closest(name, allowed)}; allowed: {', '.join(allowed)}"
    )


OVERFLOW = (
    "the normalised residual (model - value) / sigma would overflow; allowed: sigma >="
    f" {1 / Z_MAX:g} and |value| <= {Z_MAX:g} sigma"
)


def _first_bad_sigma(sigma, values) -> tuple[int, bool] | None:
    """(index, overflows) of the first sigma (broadcast with the data `values`) that is
    not > 0 (overflows False) or so small beside its value that the normalised
    residual overflows (True); None when every one is allowed. The recipe's own check
    of what `validate` checks, so that its messages name the recipe's fields."""
    sigma, values = np.broadcast_arrays(
        np.ravel(np.asarray(sigma, dtype=float)), np.ravel(np.asarray(values, float))
    )
    with np.errstate(invalid="ignore", over="ignore"):
        for overflows, bad in (
            (False, ~(np.isfinite(sigma) & (sigma > 0))),
            (True, (sigma < 1 / Z_MAX) | (np.abs(values) > Z_MAX * sigma)),
        ):
            if np.any(bad):
                return int(np.flatnonzero(bad)[0]), overflows
    return None


def _check_scalar_sigma(r, sigma: float, value: float) -> None:
    """An event's or point's sigma beside its value, named as the recipe writes them."""
    bad = _first_bad_sigma(sigma, value)
    if bad is not None:
        why = f" with {r.path('value')} = {value!r}" if bad[1] else ""
        r.fail(
            f"{r.path('sigma')} = {sigma!r} is not allowed{why}:"
            f" {OVERFLOW if bad[1] else 'it must be > 0'}"
        )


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
        if name == "t":
            r.fail(
                f"{field} lists 't', the time; allowed: value columns (every trace's"
                " first column is its time)"
            )
        if trace_unit(name) is None:
            r.fail(
                f"{field} lists {name!r}, which is not a trace column name"
                f"{column_hint(name)}; allowed: the model's columns (data/README.md)"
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


def read_measurement(
    recipe, index, table, experiments: dict, nuisance: dict, data: bool = True
) -> list:
    """The measurements of the recipe's measurement[index] table (a trace gives one per
    column) on `experiments` (by name); a trace's time_offset is added to `nuisance`
    (free parameters by name). data=False: a trace's file is not read and it gives no
    measurement (its table's fields and time_offset are still checked)."""
    where = f"measurement[{index}]"
    kind = table.get("type") if isinstance(table, dict) else None
    if kind not in MEASUREMENT_KEYS:
        raise InputError(
            f"recipe {recipe}: {where}.type = {kind!r} is not allowed: choose one of"
            f" {', '.join(MEASUREMENT_KEYS)}"
        )
    r = TableReader(recipe, where, table, MEASUREMENT_KEYS[kind])
    if len(experiments) > 1 and "experiment" not in table:
        # until 2026-12-25 "missing field 'measurement[0].experiment'", no choices
        r.fail(
            f"missing field {r.path('experiment')!r}: a recipe with"
            f" {len(experiments)} experiments names the measurement's; allowed:"
            f" {', '.join(experiments)}"
        )
    exp_name = r.get("experiment", str, next(iter(experiments), None))
    if exp_name not in experiments:
        r.fail(
            f"{r.path('experiment')} = {exp_name!r} is not defined"
            f"{closest(exp_name, experiments)}; allowed: {', '.join(experiments)}"
        )
    exp, exp_field = experiments[exp_name], _exp_field(experiments, exp_name)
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
        col = r.get("column", str)
        _check_column(r, f"{r.path('column')} = {col!r}", col, exp, exp_field, True)
        if "level" in table and column_unit(exp.model, col) == "rad":
            try:  # level = 90 for 90 deg: never crossed, until 2026-12-25 fitted
                check_angle_level(
                    r.path("level"), level, f"level_deg = {level!r} for degrees"
                )
            except InputError as err:
                r.fail(str(err))
        given = "level" if "level" in table else "level_deg"
        shown = None if given == "level" else f"{table[given]!r} deg ({level:.6g} rad)"
        try:  # a level the coordinate starts above is never crossed upwards
            check_event_level(r.path(given), exp, col, level, shown)
        except InputError as err:
            r.fail(str(err))
        value, sigma = r.get("value", float), r.get("sigma", float)
        if not 0 <= value <= exp.t_end * (1 + 1e-12):
            # the run ends before: the event is never reached, and its surrogate time
            # past t_end would be fitted to the value as if it were one
            r.fail(
                f"{r.path('value')} = {value!r} s is outside the run of {exp_field};"
                f" allowed: a time from 0 to {exp_field}.t_end = {exp.t_end} s (give a"
                " t_end past the event)"
            )
        _check_scalar_sigma(r, sigma, value)
        items = [EventTime(exp_name, col, level, value, sigma, label)]
    elif kind == "point":
        col = r.get("column", str)
        _check_column(r, f"{r.path('column')} = {col!r}", col, exp, exp_field)
        time = r.get("time", float)
        if not 0 <= time <= exp.t_end * (1 + 1e-12):
            r.fail(
                f"{r.path('time')} = {time!r} s is outside the run of {exp_field};"
                f" allowed: 0 to {exp_field}.t_end = {exp.t_end} s"
            )
        value, sigma = r.get("value", float), r.get("sigma", float)
        _check_scalar_sigma(r, sigma, value)
        items = [PointValue(exp_name, col, time, value, sigma, label)]
    else:
        path = (recipe.parent / r.get("file", str)).resolve()
        columns = _columns(r)
        if not data:
            _trace_extras(r, where, exp_name, experiments, nuisance)
            return []
        try:  # which measurement's file: a recipe may read several (the path is
            # resolved against the recipe's folder, not the working directory)
            trace = load_trace(path)
        except InputError as err:
            r.fail(f"{r.path('file')} = {table['file']!r}: {err}")
        for name in columns or ():
            if name not in trace.values:  # named as the recipe's field, not the file's
                r.fail(
                    f"{r.path('columns')} lists {name!r}, which is missing from trace"
                    f" {path.name}; allowed: its value columns"
                    f" ({', '.join(trace.values)})"
                )
        columns = columns or list(trace.values)
        fit_sigma = table.get("sigma") == "fit"
        if isinstance(table.get("sigma"), str) and not fit_sigma:
            r.fail(
                f"{r.path('sigma')} = {table['sigma']!r} is not allowed: a number (the"
                ' column\'s unit) or "fit"'
            )
        sigma = None if fit_sigma else r.get("sigma", float, None)
        extras = _trace_extras(r, where, exp_name, experiments, nuisance)
        last, t_end = float(trace.t[-1]), f"{exp_field}.t_end"
        if "offset" in extras:
            lowest = nuisance[extras["offset"]].lower
            lower = f"{r.path('time_offset')}.lower"
            if last - lowest > exp.t_end * (1 + 1e-12):
                r.fail(
                    f"{lower} = {lowest!r} s puts the last sample t = {last!r} s at model"
                    f" time {last - lowest!r} s, past {t_end} = {exp.t_end} s; allowed:"
                    f" {t_end} >= last data time - {lower}"
                )
        items = []
        for col in columns:
            shown = (
                f"{r.path('columns')} lists {col!r}, which"
                if "columns" in table
                else f"{where}: trace {path.name} has column {col!r}, which"
            )
            _check_column(r, shown, col, exp, exp_field)
            if sigma is None and not fit_sigma and col not in trace.sigma:
                r.fail(
                    f"{where}: trace {path.name} has no sigma_{col} column; give"
                    f' {r.path("sigma")} (a number, or "fit")'
                )
            keep = ~np.isnan(trace.values[col])
            if keep.sum() < 2:
                r.fail(
                    f"{where}: column {col!r} of {path.name} has {int(keep.sum())} values"
                    " (the others are empty); allowed: at least 2"
                )
            t, y = trace.t[keep], trace.values[col][keep]
            if "offset" not in extras and not 0 <= t[0] <= t[-1] <= exp.t_end * (1 + 1e-12):
                r.fail(
                    f"{where}: trace {path.name} has {col} at t = {float(t[0])!r} to"
                    f" {float(t[-1])!r} s, outside the run of {exp_field}; allowed: 0 to"
                    f" {t_end} = {exp.t_end} s (or a {r.path('time_offset')})"
                )
            if fit_sigma:
                s = np.full_like(
                    t, trace.sigma[col][keep][0] if col in trace.sigma else _noise_guess(y)
                )
            else:
                s = np.full_like(t, sigma) if sigma is not None else trace.sigma[col][keep]
            bad = _first_bad_sigma(s, y)
            if bad is not None:
                j, overflows = bad
                row = f"t = {float(t[j])!r} s in {path.name}"
                value = f"{col} = {float(y[j])!r}"
                if sigma is not None:
                    shown, value = f"{r.path('sigma')} = {sigma!r}", f"{value} at {row}"
                elif col in trace.sigma:  # the file's sigma_<col>
                    shown = f"{where}: at {row}, sigma_{col} = {float(s[j])!r}"
                else:  # sigma = "fit" without a sigma column: its starting guess
                    shown = f'{r.path("sigma")} = "fit" starting at {float(s[j])!r}'
                    value = f"{value} at {row}"
                why = f" with {value}: {OVERFLOW}" if overflows else ": it must be > 0"
                r.fail(f"{shown} is not allowed{why}")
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
            # a measurement without a label is labelled by `where` already
            r.fail(str(err) if str(err).startswith(where) else f"{where}: {err}")
    return items
