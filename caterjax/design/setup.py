"""The run every design of a spec shares (`Setup`: model, activation, preset, horizon,
step, metric spacing, n_segments values, fixed values), read from a spec's [sweep]
table; shared by sweep specs (`design.spec`) and design optimisation
(`design.optimize`). Every problem is one `InputError` naming the spec, the field, the
value and what is allowed."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import InputError, closest
from ..io.programme import read_programme_option
from ..io.toml import RUN_KEYS, TableReader
from ..models import registry
from ..models.gait import MAX_SEGMENTS, check_n_segments
from ..models.protocol import check_activation, unused_problem
from ..solvers.run_limits import check_run, default_step, sample_bytes
from ..solvers.tolerance import check_tol
from . import metrics

SETUP_KEYS = (*RUN_KEYS, "metric_dt")
METRIC_DT = 5e-3  # s, default spacing of the samples the metrics integrate (see README)


class SpecReader(TableReader):
    """The table reader, with errors that name the spec."""

    what = "spec"


@dataclasses.dataclass(frozen=True, eq=False)
class Setup:
    """The run every design shares: model name, activation, preset, fixed values
    (`fixed`, by name), horizon `t_end` (s), largest step `dt` (s), metric sample
    spacing `metric_dt` (s) and the n_segments values (one value for models without
    that option); `options`: other static options (a planar programme)."""

    model_name: str
    activation: str
    preset: str
    n_segments: tuple[int, ...]
    t_end: float
    dt: float
    metric_dt: float
    fixed: dict
    options: dict = dataclasses.field(default_factory=dict)

    @property
    def model_type(self):
        return registry.get(self.model_name)

    def model(self, n_segments: int):
        cls = self.model_type
        if "n_segments" in cls.options:
            return cls.from_options(self.activation, n_segments=n_segments, **self.options)
        return cls.from_options(self.activation, **self.options)

    def base_params(self):
        """The preset with the fixed values applied."""
        params = registry.preset(self.model_type, self.preset)[0]
        return self.with_values(params, self.fixed)

    def with_values(self, params, values: dict):
        """`params` with `values` changed by the model's rule (the lift's I = m R^2 when
        m or R changes), the spec's fixed values given with them, so that one it fixes
        stays as given (a fixed I with m varied: until 2026-12-24 re-derived from m).
        Values may be traced (inside jit/vmap)."""
        return self.model_type.with_values(params, {**self.fixed, **values})

    @property
    def params_type(self):
        return self.model_type.params_type

    def check_values(
        self, r: SpecReader, field: str, values: dict, given: dict | None = None
    ) -> None:
        """Check design values (name -> (N,) array) against the allowed ranges. One out
        of its parameter's range is named as the field it came from: `given` maps a name
        to {field: value} as the spec wrote them (a [vary] table's values or bounds),
        by default {f"{field}.{name}": its values}."""
        params = self.base_params()
        for name in values:
            check_name(r, f"{field}.{name}", name, self)
        for name, value in values.items():
            if self.params_type.first_bad(name, value) is None:
                continue
            for where, v in (given or {}).get(name, {f"{field}.{name}": value}).items():
                bad = self.params_type.first_bad(name, v)
                if bad is not None:
                    r.fail(
                        f"{where} = {bad!r} is not allowed: it must be"
                        f" {self.params_type.allowed_text(name)}"
                    )
        try:  # the relations between parameters (a coil's D_o > d)
            self.with_values(params, {k: np.asarray(v) for k, v in values.items()}).check()
        except InputError as err:
            r.fail(f"{field}: {err}")


def check_name(r: SpecReader, field: str, name: str, setup: Setup) -> None:
    """A parameter the spec sets, varies or optimises (given as `field`) must be one of
    the model's and have an effect on every run of the setup: the rule --set and
    recipes follow (`models.protocol.unused_problem`)."""
    names = setup.params_type.names()
    if name in setup.model_type.options:  # (until 2026-12-25: "a static option of
        # crawl and planar only", of a crawl spec, and no word of where it goes)
        several = (
            " (a list of values in a sweep, each its own block of rows; one value in"
            " an optimisation)"
            if name == "n_segments"
            else ""
        )
        r.fail(
            f"{field}: {name!r} is not allowed: it is a static option of"
            f" {setup.model_type.name}, not a parameter; allowed: sweep.{name} in"
            f" [sweep]{several}"
        )
    if name not in names:
        hint = registry.parameter_hint(name, setup.model_type)
        r.fail(f"{field}: unknown parameter {name!r}{hint}")
    for n in setup.n_segments:
        problem = unused_problem(setup.model(n), name, field)
        if problem:
            r.fail(problem)


def read_setup(r: SpecReader) -> Setup:
    """The shared run of a [sweep] table (keys in SETUP_KEYS and `set`)."""
    name = r.get("model", str)
    preset_name = r.get("preset", str, None)
    try:
        cls = registry.get(name, "sweep.model")
        preset_name = preset_name or next(iter(cls.presets()))
        preset_activation = registry.preset(cls, preset_name, "sweep.preset")[1]
    except InputError as err:
        r.fail(str(err))
    activation = r.get("activation", str, preset_activation)
    try:
        activation = check_activation(activation, "sweep.activation")
    except InputError as err:
        r.fail(str(err))
    options = read_programme_option(r, cls, "sweep")
    if "n_segments" in cls.options:
        default_n = options["programme"].n_segments if options else 2
        ns = r.table.get("n_segments", default_n)
        ns = ns if isinstance(ns, list) else [ns]
        if not ns:
            r.fail("sweep.n_segments = [] gives zero designs; allowed: a non-empty list")
        integers = all(isinstance(n, int) for n in ns)  # not 2.0, as num and n refuse
        try:
            ns = [check_n_segments(n) for n in ns]
        except (InputError, TypeError, ValueError):
            integers = False
        if not integers:
            r.fail(
                f"sweep.n_segments = {r.table['n_segments']!r} is not allowed:"
                f" integers from 2 to {MAX_SEGMENTS} (or a list of them)"
            )
        if len(set(ns)) != len(ns):
            r.fail(f"sweep.n_segments = {ns} repeats a value; allowed: distinct integers")
        if options:  # the programme is written for one number of segments
            written = options["programme"].n_segments
            for n in ns:
                if n != written:
                    r.fail(
                        f"sweep.programme = {r.table['programme']!r} is for {written}"
                        f" segments; allowed: one for sweep.n_segments = {n}"
                    )
    else:
        if "n_segments" in r.table:
            r.fail(f"sweep.n_segments is not allowed for {cls.name}: it has one segment")
        ns = [cls.from_options(activation, **options).n_segments]
    t_end = r.get("t_end", float)
    dt = r.get("dt", float, None)
    dt = default_step(cls, t_end) if dt is None else dt
    try:  # (r.get's messages already name the spec: not wrapped again)
        t_end, dt, _ = check_run(t_end, dt, 1, where="sweep.")
    except InputError as err:
        r.fail(str(err))
    # a sweep shorter than the default spacing samples its start and end
    metric_dt = r.get("metric_dt", float, min(METRIC_DT, t_end))
    if not 0 < metric_dt <= t_end:
        r.fail(
            f"sweep.metric_dt = {metric_dt!r} s is not allowed: it must be > 0 and <="
            f" sweep.t_end = {t_end!r} s"
        )
    sets = r.get("set", dict, {})
    try:
        for n in ns:
            setup_n = {"n_segments": n} if "n_segments" in cls.options else {}
            cls.from_options(activation, **setup_n, **options)
    except InputError as err:
        r.fail(f"sweep: {err}")
    setup = Setup(
        cls.name, activation, preset_name, tuple(ns), t_end, dt, metric_dt, {}, options
    )
    names = setup.params_type.names()
    for key in sets:
        if key not in names:
            r.fail(f"{registry.unknown_parameter(key, cls, 'sweep.set')}")
    fixed = {k: SpecReader(r.recipe, "sweep.set", sets, names).get(k, float) for k in sets}
    setup = dataclasses.replace(setup, fixed=fixed)
    setup.check_values(r, "sweep.set", fixed)
    k = metrics.save_every(dt, metric_dt)
    for n in ns:  # one design's saved samples must fit in memory
        try:
            bytes_per_sample = sample_bytes(setup.model(n), setup.base_params())
            check_run(t_end, dt, k, bytes_per_sample, where="sweep.")
        except InputError as err:
            r.fail(str(err))
    return setup


def check_metric(r: SpecReader, field: str, metric: str, setup: Setup) -> None:
    """The metric must be a column for every n_segments of the setup."""
    allowed = metrics.names(setup.model(min(setup.n_segments)))
    if metric not in allowed:
        r.fail(
            f"{field} = {metric!r} is not a metric of this run{closest(metric, allowed)};"
            f" allowed: {', '.join(allowed)}"
        )


def read_tol(r: SpecReader) -> float | None:
    """[sweep] tol (m or rad; None when absent), > 0."""
    if "tol" not in r.table:
        return None
    value = r.get("tol", float)
    try:
        return check_tol("sweep.tol", value)
    except InputError as err:
        r.fail(str(err))
