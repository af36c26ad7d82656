"""Sweep specs: what a sweep simulates, and its design points (the run every design
shares, also read by design optimisation: `design.setup`).

A spec is a TOML document (format field by field in sweeps/README.md) or the same nested
dict from Python. `[sweep]` fixes the run (model, activation, preset, horizon, step, the
list of n_segments, fixed values in `[sweep.set]`); `[vary.NAME]` names the parameters a
sweep varies and how. Grid designs are the Cartesian product of each parameter's values
(the first [vary] table varies slowest); random and Latin-hypercube designs draw `n`
points from numpy's default_rng(seed), so a spec always gives the same designs.

Every problem is reported as one `InputError` naming the spec, the field, the value and
what is allowed, before anything is compiled.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from ..errors import InputError, closest
from ..io.toml import check_file_kind, read_toml
from ..solvers.run_limits import MAX_SAVED_BYTES
from ..solvers.schemes import scheme_named
from . import metrics
from .constraints import read_constraints
from .setup import (
    SETUP_KEYS,
    Setup,
    SpecReader,
    check_metric,
    read_setup,
    read_tol,
)
from .spot_check import SPOT_DESIGNS, check_spot_check

METHODS = ("grid", "random", "lhs")
SWEEP_KEYS = (
    *SETUP_KEYS,
    *("set", "method", "n", "seed", "memory_mb", "metric", "maximize", "tol", "dtype"),
    "scheme",
    "spot_check",
)
DTYPES = ("float64", "float32")  # a sweep's floating-point type (sweeps/README.md)
AXIS_KEYS = ("values", "lower", "upper", "num", "log")
MAX_DESIGNS = 10**7  # designs per sweep (all n_segments together), counted from the axes
# the largest memory budget per chunk, MB: whole MB within the saved-trajectory limit
MAX_MEMORY_MB = MAX_SAVED_BYTES // 2**20


def check_memory_mb(field: str, value: float) -> str | None:
    """The problem with a memory budget per chunk (MB), or None if it is allowed."""
    try:
        fine = not isinstance(value, bool) and math.isfinite(value)
    except TypeError:  # no number (run_sweep's memory_mb from Python)
        fine = False
    if not (fine and 0 < value <= MAX_MEMORY_MB):
        return (
            f"{field} = {value!r} is not allowed: it must be > 0 and <="
            f" {MAX_MEMORY_MB} (MB)"
        )
    return None


@dataclasses.dataclass(frozen=True)
class Axis:
    """One varied parameter: explicit `values`, or `lower`..`upper` (with `num` points
    for a grid), linear or `log`-spaced; in the parameter's unit."""

    name: str
    values: tuple | None = None
    lower: float | None = None
    upper: float | None = None
    num: int | None = None
    log: bool = False

    @property
    def count(self) -> int:
        """Grid points of this axis (without making them)."""
        return len(self.values) if self.values is not None else self.num

    def grid(self) -> np.ndarray:
        if self.values is not None:
            return np.asarray(self.values, dtype=float)
        if self.log:
            return np.geomspace(self.lower, self.upper, self.num)
        if np.isfinite(self.upper - self.lower):
            return np.linspace(self.lower, self.upper, self.num)
        return _between(self.lower, self.upper, np.linspace(0.0, 1.0, self.num))

    def scale(self, u) -> np.ndarray:
        """Map u in [0, 1) to the range (log-uniformly with log = true). Written so
        that a range out to the float limits (1e-300 to 1.7e308, or -1.7e308 to
        1.7e308) neither overflows nor rounds past its ends."""
        u = np.asarray(u, float)
        if self.log:
            ratio = self.upper / self.lower  # inf from 1e-300 to 1.7e308
            span = (
                np.log(ratio)
                if np.isfinite(ratio)
                else np.log(self.upper) - np.log(self.lower)
            )
            return np.clip(np.exp(np.log(self.lower) + u * span), self.lower, self.upper)
        return _between(self.lower, self.upper, u)


def _between(lower: float, upper: float, u) -> np.ndarray:
    """lower + u (upper - lower) for u in [0, 1], also where upper - lower overflows
    (-1.7e308 to 1.7e308: then as (1 - u) lower + u upper), within [lower, upper]."""
    span = upper - lower  # inf from -1.7e308 to 1.7e308 (Python floats do not warn)
    values = lower + u * span if np.isfinite(span) else (1 - u) * lower + u * upper
    return np.clip(values, lower, upper)


def _axis(recipe, name: str, table, method: str) -> Axis:
    where = f"vary.{name}"
    r = SpecReader(recipe, where, table, AXIS_KEYS)
    log = r.get("log", bool, False)
    if "values" in table:
        if method != "grid" or any(k in table for k in ("lower", "upper", "num", "log")):
            r.fail(f"{where}.values is allowed only alone and with sweep.method = 'grid'")
        values = r.get("values", list)
        if not values:
            r.fail(f"{where}.values = [] is an empty range; allowed: a non-empty list")
        for i, v in enumerate(values):
            SpecReader(recipe, f"{where}.values", {str(i): v}, [str(i)]).get(str(i), float)
        values = tuple(float(v) for v in values)
        counts = collections.Counter(values)  # a repeated value repeats its designs
        repeated = next((v for v in values if counts[v] > 1), None)
        if repeated is not None:
            times = "twice" if counts[repeated] == 2 else f"{counts[repeated]} times"
            r.fail(f"{where}.values has {repeated!r} {times}; allowed: distinct values")
        return Axis(name, values=values)
    lower, upper = r.get("lower", float), r.get("upper", float)
    if not lower < upper:
        r.fail(
            f"{where}.lower = {lower!r} and {where}.upper = {upper!r} are reversed or"
            " equal (an empty range); allowed: lower < upper"
        )
    if log and not lower > 0:
        r.fail(
            f"{where}.lower = {lower!r} is not allowed with {where}.log = true: it must"
            " be > 0"
        )
    if method == "grid":
        num = r.get("num", int)
        if num > MAX_DESIGNS:
            r.fail(f"{where}.num = {num!r} is not allowed: at most {MAX_DESIGNS:.0e}")
        if num == 1:  # linspace's one point is lower: upper was silently ignored
            r.fail(
                f"{where}.num = 1 is not allowed with {where}.lower = {lower!r} and"
                f" {where}.upper = {upper!r}: one point cannot be both ends, and upper"
                f" would be ignored; allowed: num >= 2, or values = [{lower!r}] for one"
                " value"
            )
        return Axis(name, lower=lower, upper=upper, num=num, log=log)
    if "num" in table:
        r.fail(f"{where}.num is allowed only with sweep.method = 'grid'; use sweep.n")
    return Axis(name, lower=lower, upper=upper, log=log)


@dataclasses.dataclass(frozen=True, eq=False)
class SweepSpec:
    """A validated sweep: the shared run, the design method and the varied axes.

    metric/maximize rank the designs (best design, plots); memory_mb is the budget a
    chunk of designs may use; dtype the floating-point type the designs run in (one of
    DTYPES); scheme the integrator's name (solvers.SCHEMES); spot_check how many of
    its ok designs are re-run against a float64 reference at a sixteenth of their step
    (`design.spot_check`; 0: none). `document` is the spec as given, `source` its file.
    """

    setup: Setup
    method: str
    axes: tuple[Axis, ...]
    n: int | None
    seed: int
    metric: str
    maximize: bool
    memory_mb: float
    document: dict
    source: str
    constraints: tuple = ()  # design.constraints.Constraint: rows get `feasible`
    tol: float | None = None
    dtype: str = "float64"
    scheme: str = "ars222"
    spot_check: int = SPOT_DESIGNS

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    def points(self) -> dict[str, np.ndarray]:
        """The design points, name -> (N,) values, the same for every n_segments."""
        if self.method == "grid":
            grids = np.meshgrid(*[a.grid() for a in self.axes], indexing="ij")
            return {a.name: g.ravel() for a, g in zip(self.axes, grids, strict=True)}
        rng = np.random.default_rng(self.seed)
        u = rng.random((self.n, len(self.axes)))
        if self.method == "lhs":  # one point per stratum of width 1/n in every axis
            strata = np.stack([rng.permutation(self.n) for _ in self.axes], axis=1)
            u = (strata + u) / self.n
        return {a.name: a.scale(u[:, j]) for j, a in enumerate(self.axes)}

    def repeated_point(self, field: str) -> str | None:
        """Why the grid's designs would repeat in this spec's dtype, or None: two
        values of one axis that are distinct as given but the same number in float32
        (a sweep run with sweep.dtype = 'float32' or --dtype, the `field` named), or
        grid points closer than float64 resolves. Random designs never collide in
        practice and are not checked."""
        if self.method != "grid":
            return None
        for a in self.axes:
            given = np.sort(a.grid())  # explicit values come in any order
            run = given.astype(self.dtype)
            same = np.flatnonzero(run[1:] == run[:-1])
            if same.size:
                i = same[0]
                return (
                    f"vary.{a.name}: {float(given[i])!r} and {float(given[i + 1])!r} are"
                    f" the same number in {self.dtype} ({field} = {self.dtype!r}), so"
                    " their designs would repeat; allowed: values distinct in"
                    f" {self.dtype}" + (", or float64" if self.dtype != "float64" else "")
                )
        return None

    @property
    def n_points(self) -> int:
        if self.method == "grid":
            return math.prod(a.count for a in self.axes)
        return self.n


def parse_spec(doc: dict, source: str = "<dict>") -> SweepSpec:
    """Validate a sweep spec given as a nested dict (the parsed TOML)."""
    if not isinstance(doc, dict):  # was "spec <dict>:  must be a table, not str"
        raise InputError(
            f"spec {source}: doc is a {type(doc).__name__}; allowed: the parsed TOML as"
            " a dict (a spec file: load_spec(path))"
        )
    tables = ("title", "sweep", "vary", "constraint")
    check_file_kind(SpecReader.what, source, doc, "sweep", tables)
    top = SpecReader(source, "", doc, tables)
    top.get("title", str, "")  # text, if given (title = 3 was taken)
    r = SpecReader(source, "sweep", top.get("sweep", dict), SWEEP_KEYS)
    setup = read_setup(r)
    method = r.get("method", str, "grid")
    if method not in METHODS:
        r.fail(
            f"sweep.method = {method!r} is not allowed: choose one of {', '.join(METHODS)}"
            f"{closest(method, METHODS)}"
        )
    vary = top.get("vary", dict, {})
    axes = tuple(_axis(source, name, table, method) for name, table in vary.items())
    for a in axes:
        if a.name in setup.fixed:
            r.fail(f"vary.{a.name} is also fixed in sweep.set; allowed: one of the two")
    if method == "grid":
        if "n" in r.table:
            r.fail("sweep.n is allowed only with sweep.method = 'random' or 'lhs'")
        n = None
    else:
        if not axes:
            r.fail(
                f"sweep.method = {method!r} needs at least one [vary.NAME] with lower,"
                " upper"
            )
        n = r.get("n", int)
    designs = math.prod(a.count for a in axes) if method == "grid" else n
    total = designs * len(setup.n_segments)
    if total > MAX_DESIGNS:
        shown = (
            " x ".join(str(a.count) for a in axes) if method == "grid" else f"sweep.n = {n}"
        )
        per = f" x {len(setup.n_segments)} n_segments" if len(setup.n_segments) > 1 else ""
        r.fail(
            f"{method} of {shown}{per} = {total:.3g} designs is not allowed: at most"
            f" {MAX_DESIGNS:.0e} designs per sweep"
        )
    metric = r.get("metric", str, setup.model_type.default_objective)
    check_metric(r, "sweep.metric", metric, setup)
    model = setup.model(min(setup.n_segments))
    spec = SweepSpec(
        setup,
        method,
        axes,
        n,
        r.seed(),
        metric,
        r.get("maximize", bool, metrics.maximize_default(model, metric)),
        r.get("memory_mb", float, 512.0),
        doc,
        source,
        read_constraints(
            SpecReader, source, top.get("constraint", dict, {}), metrics.names(model)
        ),
        read_tol(r),
        _dtype(r),
        _scheme(r, setup),
        _spot_check(r),
    )
    problem = check_memory_mb("sweep.memory_mb", spec.memory_mb)
    problem = problem or spec.repeated_point("sweep.dtype")
    if problem:
        r.fail(problem)
    points = spec.points()
    if points:
        setup.check_values(r, "vary", points, {a.name: _given(a) for a in axes})
    return spec


def _given(axis: Axis) -> dict:
    """An axis's numbers as the spec writes them, {field: value}: what a design value
    out of the parameter's range is named by (one of them is, the range being an
    interval)."""
    where = f"vary.{axis.name}"
    if axis.values is not None:
        return {f"{where}.values.{i}": v for i, v in enumerate(axis.values)}
    return {f"{where}.lower": axis.lower, f"{where}.upper": axis.upper}


def check_dtype(field: str, value: str) -> str:
    """A sweep's floating-point type, one of DTYPES (else InputError)."""
    if value not in DTYPES:
        raise InputError(
            f"{field} = {value!r} is not allowed: choose one of {', '.join(DTYPES)}"
            f"{closest(value, DTYPES)}"
        )
    return value


def _dtype(r: SpecReader) -> str:
    value = r.get("dtype", str, "float64")  # (its messages name the spec already)
    try:
        return check_dtype("sweep.dtype", value)
    except InputError as err:
        r.fail(str(err))


def check_scheme(field: str, name: str, setup) -> str:
    """A sweep's scheme name, one of solvers.SCHEMES that runs every n_segments of the
    setup's model (else InputError naming field)."""
    for n_segments in setup.n_segments:
        scheme_named(field, name, setup.model(n_segments))
    return name


def _scheme(r: SpecReader, setup) -> str:
    value = r.get("scheme", str, "ars222")
    try:
        return check_scheme("sweep.scheme", value, setup)
    except InputError as err:
        r.fail(str(err))


def _spot_check(r: SpecReader) -> int:
    try:
        return check_spot_check("sweep.spot_check", r.table.get("spot_check", SPOT_DESIGNS))
    except InputError as err:
        r.fail(str(err))


def load_spec(path) -> SweepSpec:
    """Read and validate a sweep spec file."""
    return parse_spec(read_toml(path, "spec"), str(path))
