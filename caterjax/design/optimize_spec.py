"""Design optimisation specs: `[sweep]` (one run), `[optimize]`, `[design.NAME]` and
`[constraint.METRIC]` tables, validated into an `OptimizeSpec` (format in
sweeps/README.md, "[optimize] and [design.NAME]"); `design.optimize` runs them."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import InputError
from ..io.toml import check_file_kind, read_toml
from ..optim.bounds import FreeParameter, check_in_range, default_bounds
from ..optim.engine import OPTIMIZER_KEYS, SCALAR_OPTIMIZERS, Settings
from . import metrics
from .constraints import Constraint, read_constraints
from .setup import (
    SETUP_KEYS,
    Setup,
    SpecReader,
    check_metric,
    check_name,
    read_setup,
    read_tol,
)

OPTIMIZE_KEYS = ("objective", "maximize", "ctol", *OPTIMIZER_KEYS)
CTOL = 1e-3  # default ctol: how far past a bound (relative to it) a design still holds


@dataclasses.dataclass(frozen=True, eq=False)
class OptimizeSpec:
    """A validated optimisation: the run, the objective metric, the design parameters
    (initial value and bounds, in their units) and the optimiser settings."""

    setup: Setup
    objective: str
    maximize: bool
    free: tuple[FreeParameter, ...]
    settings: Settings
    document: dict
    source: str
    constraints: tuple[Constraint, ...] = ()
    tol: float | None = None  # [sweep] tol: the best design's err_est (m or rad) bound
    ctol: float = CTOL  # [optimize] ctol: a constraint holds within ctol |bound| of it

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.free)

    def named(self, values) -> dict:
        """Design values (p,) -> {name: float}."""
        return dict(zip(self.names, np.asarray(values).tolist(), strict=True))


def parse_optimize_spec(doc: dict, source: str = "<dict>") -> OptimizeSpec:
    """Validate an optimisation spec given as a nested dict (the parsed TOML)."""
    tables = ("title", "sweep", "optimize", "design", "constraint")
    check_file_kind(SpecReader.what, source, doc, "optimize", tables)
    top = SpecReader(source, "", doc, tables)
    top.get("title", str, "")  # text, if given
    r = SpecReader(source, "sweep", top.get("sweep", dict), (*SETUP_KEYS, "set", "tol"))
    setup = read_setup(r)
    tol = read_tol(r)
    if len(setup.n_segments) != 1:
        r.fail(f"sweep.n_segments = {list(setup.n_segments)}: optimize takes one value")
    o = SpecReader(source, "optimize", top.get("optimize", dict, {}), OPTIMIZE_KEYS)
    objective = o.get("objective", str, setup.model_type.default_objective)
    check_metric(o, "optimize.objective", objective, setup)
    base = setup.base_params()
    # where no init is given, a parameter starts at the value the run uses (a planar
    # phase_k = 0 at its programme's duration: "init = 0.0 is not allowed" until
    # 2026-12-24, an init the spec never gave)
    effective = setup.model(setup.n_segments[0]).effective_values(base)
    free = []
    designs = top.get("design", dict, {})
    if not designs:
        top.fail("no [design.NAME] parameter given; allowed: at least one")
    for name, table in designs.items():
        d = SpecReader(source, f"design.{name}", table, ("init", "lower", "upper"))
        check_name(d, f"design.{name}", name, setup)
        if name in setup.fixed:  # its [sweep.set] value would be silently overridden
            d.fail(f"design.{name} is also fixed in sweep.set; allowed: one of the two")
        lo, hi = default_bounds(setup.params_type, name)
        param = FreeParameter(
            name,
            d.get(
                "init", float, effective.get(name, float(np.asarray(getattr(base, name))))
            ),
            d.get("lower", float, lo),
            d.get("upper", float, hi),
        )
        try:
            param.check("design")
        except InputError as err:
            d.fail(str(err))
        # A bound is never reached (the transform is open, as for a fit's [free.NAME]),
        # so it may be the end of the parameter's range itself: lower = 0, the default,
        # for m > 0 (until 2026-12-24 refused, "design.m.lower = 0.0 is not allowed").
        # One beyond it is refused; at it, only the relations between parameters apply.
        ends = [k for k in ("lower", "upper") if getattr(param, k) in (lo, hi)]
        try:
            check_in_range(param, setup.params_type, "design")
        except InputError as err:
            d.fail(str(err))
        given = {  # the design values checked, named as the spec writes them
            f"design.{name}.{key}": getattr(param, key)
            for key in ("init", "lower", "upper")
            if math.isfinite(getattr(param, key)) and key not in ends
        }
        setup.check_values(
            d, f"design.{name}", {name: np.array([*given.values()])}, {name: given}
        )
        for key in ends:  # inf too: a wire diameter d's default upper breaks D_o > d
            value = getattr(param, key)
            try:
                setup.with_values(base, {name: np.asarray(value)}).check_relations()
            except InputError as err:
                if key in d.table:  # as check_values names a relation
                    d.fail(f"design.{name}: {err}")
                d.fail(
                    f"design.{name} needs {'an' if key == 'upper' else 'a'} {key}"
                    f" bound: at the default design.{name}.{key} = {value!r}, {err}"
                )
        free.append(param)
    settings = o.settings(
        SCALAR_OPTIMIZERS, optimizer="lbfgs", max_iter=50, ftol=1e-9, profile=False
    )
    model = setup.model(setup.n_segments[0])
    maximize = o.get("maximize", bool, metrics.maximize_default(model, objective))
    constraints = read_constraints(
        SpecReader, source, top.get("constraint", dict, {}), metrics.names(model)
    )
    ctol = o.get("ctol", float, CTOL)
    if not 0 < ctol < 1:
        o.fail(
            f"optimize.ctol = {ctol!r} is not allowed: it must lie in (0, 1) (a fraction"
            " of each bound's magnitude)"
        )
    return OptimizeSpec(
        setup,
        objective,
        maximize,
        tuple(free),
        settings,
        doc,
        source,
        constraints,
        tol,
        ctol,
    )


def load_optimize_spec(path) -> OptimizeSpec:
    """Read and validate a design optimisation spec file (TOML: sweeps/README.md,
    "[optimize] and [design.NAME]"); InputError naming the first bad field."""
    return parse_optimize_spec(read_toml(path, "spec"), str(path))
