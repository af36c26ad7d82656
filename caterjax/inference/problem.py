"""The fitting engine: weighted least squares over any named free parameters.

    loss(theta) = 1/2 sum_k r_k(theta)^2,   r_k = (model_k(theta) - data_k) / sigma_k

over any mix of measurements from several experiments that share parameters. Free
parameters live in an unconstrained space z (`optim.bounds`); the optimiser loop is
`optim.engine`.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from ..optim.bounds import FreeParameter, Transform, check_in_range
from ..solvers.run_limits import check_model, check_run, default_step
from .compile_ahead import CompiledAhead
from .measurements import (
    EventTime,
    Experiment,
    PointValue,
    TraceMeasurement,
    save_interval,
)

# A residual that is not finite (a diverged run) is replaced by this many sigmas, with
# zero sensitivity, so a line search backs off instead of propagating NaN.
NONFINITE_RESIDUAL = 1e6


def masked_residuals(residuals_of_p, free):
    """residuals(z, aux) from residuals_of_p (physical p (n,) -> (M,)) and the free
    parameters' bounds transform; aux (2n,) = [hold, held] (see Problem.fit_residuals)."""
    tr = Transform(tuple(free))
    n = len(free)

    def residuals(z, aux):
        hold = aux[:n] > 0.5
        return residuals_of_p(jnp.where(hold, aux[n:], tr.to_physical(z)))

    return residuals


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """Experiments, the measurements on them, and the free parameters."""

    experiments: tuple
    measurements: tuple
    free: tuple
    rows: int = 1  # rows of each call of its compiled program (`linearized`)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.free)

    def unit(self, name: str) -> str:
        """The unit of free parameter `name` ("" where it has none): a model
        parameter's from the first experiment that has it, "s" for a time offset."""
        if name in self.nuisance:
            return "s"
        for e in self.experiments:
            if name in e.params.names():
                unit = type(e.params).info(name).get("unit", "")
                return "" if unit == "1" else unit
        return ""

    @property
    def nuisance(self) -> tuple[str, ...]:
        """Free parameters that are no model's: the trace time offsets."""
        offsets = (getattr(m, "offset", None) for m in self.measurements)
        return tuple(dict.fromkeys(o for o in offsets if o is not None))

    def validate(self) -> None:
        kinds = (
            ("experiments", self.experiments, (Experiment,), "Experiment"),
            (
                "measurements",
                self.measurements,
                (TraceMeasurement, EventTime, PointValue),
                "TraceMeasurement, EventTime or PointValue",
            ),
            ("free", self.free, (FreeParameter,), "FreeParameter"),
        )
        for field, items, types, names in kinds:  # a TypeError deep inside otherwise
            ok = isinstance(items, (tuple, list))
            bad = next((x for x in items if not isinstance(x, types)), None) if ok else 0
            if not ok or bad is not None:
                shown = type(items if not ok else bad).__name__
                what = "holds an item of type" if ok else "is of type"
                raise InputError(
                    f"Problem.{field} {what} {shown}; allowed: a tuple of {names}"
                )
        if not self.free:
            raise InputError("no free parameters: name at least one to fit")
        if not self.measurements:
            raise InputError("no measurements: give at least one to fit to")
        by_name = {e.name: e for e in self.experiments}
        for kind, names in (
            ("experiment", [e.name for e in self.experiments]),
            ("free parameter", self.names),
        ):
            twice = next((n for i, n in enumerate(names) if n in names[:i]), None)
            if twice is not None:  # the second one was ignored, or failed deep inside
                raise InputError(f"{kind} name {twice!r} is used twice; allowed: once")
        for e in self.experiments:
            # a model class passed the check below (params_type is a class attribute)
            # and failed deep inside: LiftModel.columns() missing 'self', 2026-12-25
            check_model(e.model, where=f"experiment {e.name!r}: ")
            if not isinstance(e.params, e.model.params_type):
                raise InputError(
                    f"experiment {e.name!r}: params is a {type(e.params).__name__};"
                    f" allowed: {e.model.params_type.__name__} for the {e.model.name}"
                    " model"
                )
            # until 2026-12-25 t_end = -1 was reported as each measurement's time
            # "outside the experiment's run"
            dt = default_step(e.model, e.t_end) if e.dt is None else e.dt
            check_run(e.t_end, dt, 1, where=f"experiment {e.name!r}: ")
        for f in self.free:
            f.check()
            if f.name in self.nuisance:
                continue
            owners = [e for e in self.experiments if f.name in e.params.names()]
            if not owners:
                raise InputError(
                    f"free parameter {f.name!r} belongs to none of the experiments' models"
                )
            for e in owners:  # until 2026-12-25 R_s in [-1, 5] was fitted from Python
                check_in_range(f, type(e.params))
        for m in self.measurements:
            if m.experiment not in by_name:
                raise InputError(
                    f"{m.label}: experiment = {m.experiment!r} is not defined; allowed:"
                    f" {', '.join(by_name)}"
                )
            m.validate(by_name[m.experiment])

    @functools.cached_property
    def save_intervals(self) -> dict:
        """{experiment name: save interval (steps)} at which every measurement on it is
        read off a saved sample (`measurements.save_interval`); the fit's residuals run
        with it, the analysis and figures save every step."""
        return {
            e.name: save_interval(
                e, [m for m in self.measurements if m.experiment == e.name]
            )
            for e in self.experiments
        }

    def trajectories(self, p, every_step: bool = True):
        """Physical free values (p,) -> {experiment name: Trajectory}, saving every step
        or (every_step=False) only as often as the measurements need."""
        values = dict(zip(self.names, p, strict=True))
        return {
            e.name: e.run(values, 1 if every_step else self.save_intervals[e.name])
            for e in self.experiments
        }

    def run_notes(self, values: dict) -> list[str]:
        """The models' notes on the experiments' runs at the free `values` (name ->
        plain number: a fit's result), each 'experiment NAME: note'
        (`Experiment.run_notes`: a phase, or the lift's heating, too short for the
        signals' width w)."""
        return [
            f"experiment {e.name!r}: {note}"
            for e in self.experiments
            for note in e.run_notes(values)
        ]

    @property
    def events(self) -> tuple:
        """The EventTime measurements, in order (their `reached` flags follow it)."""
        return tuple(m for m in self.measurements if isinstance(m, EventTime))

    def _predictions(self, trajs, p):
        by_name = {e.name: e for e in self.experiments}
        values = dict(zip(self.names, p, strict=True))
        return [
            m.predict(by_name[m.experiment], trajs[m.experiment], values)
            for m in self.measurements
        ]

    def _residuals_and_reached(self, p, every_step: bool = True):
        trajs = self.trajectories(p, every_step)
        by_name = {e.name: e for e in self.experiments}
        values = dict(zip(self.names, p, strict=True))
        parts = [
            m.residuals(by_name[m.experiment], trajs[m.experiment], values)
            for m in self.measurements
        ]
        r = jnp.concatenate([jnp.atleast_1d(x) for x in parts])
        reached = [
            m.crossing(by_name[m.experiment], trajs[m.experiment])[1] for m in self.events
        ]
        return (
            jnp.where(jnp.isfinite(r), r, NONFINITE_RESIDUAL),
            jnp.asarray(reached, dtype=bool).reshape(len(reached)),
            trajs,
        )

    def residuals(self, p):
        """Weighted residual vector (M,) at physical free values p (p,); the runs save
        only the samples the measurements read (`save_intervals`)."""
        return self._residuals_and_reached(p, every_step=False)[0]

    @functools.cached_property
    def fit_residuals(self):
        """residuals(z, aux): the weighted residuals at unconstrained z (p,) (the
        `optim.bounds.Transform` of the free parameters). aux (2p,) = [hold, held]:
        parameter j with hold[j] > 0.5 is held at held[j] (physical) instead of z[j], as
        a profile does; aux = 0 fits all. One function object per problem, so the fit
        and its profiles share one compiled optimiser program.
        """
        return masked_residuals(self.residuals, self.free)

    @functools.cached_property
    def linearized(self):
        """Jitted P (rows, p) -> (residuals (rows, M), Jacobian d residuals / d p
        (rows, M, p), reached (rows, n_events), {experiment: Trajectory},
        [prediction of each measurement]), every output with a leading rows axis.

        The one compiled program of a fit: the Levenberg-Marquardt iterations
        (`fit_jacobian`), the stall check, Gauss-Newton, the profiles and the residual
        table all call it, with `rows` rows. The runs save at `save_intervals`; the
        trajectories come out of the same forward-mode pass. Measured (2026-12-17,
        fit/prototype_lift.toml, cold, 2 cores): the optimiser's program and the
        analysis's compiled in 3.7 and 1.5 s alone but 4.3 and 3.1 s side by side (XLA
        compiles on both cores); this one program compiles in 2.2-2.6 s.
        """

        def both(y):
            r, reached, trajs = self._residuals_and_reached(y, every_step=False)
            # the predictions beside the residuals, of the same samples: XLA computes
            # the two once (outside jacfwd they took ~25 % of the program's time for
            # a 1e5-sample trace, 2026-12-25; the same bits)
            return r, (r, reached, trajs, self._predictions(trajs, y))

        def one(p):
            J, (r, reached, trajs, predictions) = jax.jacfwd(both, has_aux=True)(p)
            J = jnp.where(jnp.isfinite(J), J, 0.0)
            return r, J, reached, trajs, predictions

        return jax.jit(jax.vmap(one))

    def evaluate_rows(self, P):
        """`linearized` at physical values P (k, p), any k: padded to whole calls of
        `rows` rows (copies of the first); numpy outputs with a leading k axis."""
        P = np.asarray(P, dtype=float).reshape(-1, len(self.free))
        k = len(P)
        calls = -(-k // self.rows)
        padded = np.concatenate([P, np.repeat(P[:1], calls * self.rows - k, 0)])
        parts = [
            self.linearized(padded[i * self.rows : (i + 1) * self.rows])
            for i in range(calls)
        ]
        if calls == 1:
            # no copy: a 1e6-sample trace's Jacobian of 6 rows is 288 MB, and copying
            # every output took ~2 s of each optimiser iteration (2026-12-25)
            return jax.tree.map(lambda a: np.asarray(a)[:k], parts[0])
        return jax.tree.map(
            lambda *a: np.concatenate([np.asarray(x) for x in a])[:k], *parts
        )

    def evaluate(self, p):
        """At physical values p (p,): (residuals (M,), Jacobian (M, p), reached
        (n_events,), {experiment: Trajectory saved at `save_intervals`}, [model
        prediction of each measurement]), numpy."""
        return jax.tree.map(lambda a: a[0], self.evaluate_rows(np.asarray(p)[None]))

    def jacobian(self, p):
        """(residuals (M,), d residuals / d p (M, p)) by forward mode."""
        r, J, *_ = self.evaluate(p)
        return r, J

    def fit_jacobian(self, z, aux):
        """(residuals (S, M), d residuals / d z (S, M, p)) at unconstrained z (S, p),
        aux (S, 2p) as in `fit_residuals` (a held parameter has a zero column): the
        Levenberg-Marquardt's evaluation, on `linearized` and the transform's slope
        (the chain rule, on the host)."""
        n = len(self.free)
        aux = np.asarray(aux, dtype=float)
        hold = aux[:, :n] > 0.5
        p, slope = Transform(self.free).physical_and_slope(z)
        r, J, *_ = self.evaluate_rows(np.where(hold, aux[:, n:], p))
        return r, J * np.where(hold, 0.0, slope)[:, None, :]

    @property
    def saves_every_step(self) -> bool:
        """Whether `linearized`'s runs save every step (all `save_intervals` are 1)."""
        return all(s == 1 for s in self.save_intervals.values())

    @functools.cached_property
    def every_step(self):
        """p (p,) -> {experiment: Trajectory saving every step}: for the figures and
        the envelope checks when `linearized` saves less often. Forward mode only; its
        compilation starts on a background thread when first read (`CompiledAhead`)."""
        return CompiledAhead(jax.jit(self.trajectories), np.zeros(len(self.free)))

    def trajectories_every_step(self, p, saved: dict | None = None) -> dict:
        """{experiment: Trajectory saving every step} at physical p (p,); `saved`: the
        trajectories `evaluate(p)` already returned, which are these when the runs save
        every step."""
        if self.saves_every_step:
            return saved if saved is not None else self.evaluate(p)[3]
        return jax.tree.map(np.asarray, self.every_step(jnp.asarray(p, dtype=float)))
