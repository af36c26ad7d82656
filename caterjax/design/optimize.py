"""Gradient-based design optimisation: the design parameters that maximise a metric.

    caterjax optimize SPEC.toml --out DIR

Maximises (or minimises) one metric of `caterjax.sweep_metrics` (mean_speed, t_90,
cost_of_transport, ...) of the spec's [sweep] run over the [design.NAME] parameters,
within their bounds, from several starts (format in sweeps/README.md). The bounds are
the fitting engine's transforms (`caterjax.fitting.Transform`): optax L-BFGS (or Adam)
works in unconstrained coordinates z. The objective's gradient comes from forward mode
(jacfwd over a handful of parameters, cheaper than reverse mode through a long scan,
which must keep every step's state), and all starts run vmapped in one compiled
program. The objective is divided by its value at the starting design, so the
tolerances are relative.

A design whose objective is not finite or whose run is flagged not ok (diverged, ran
away, a t_90 never reached) costs a penalty with zero gradient, so a line search backs
off; a start that ends there is reported as failed and never chosen.

Constraints enter by an augmented Lagrangian (`design.constraints`): a start that ends
more than `ctol` past a bound is searched again from where it ended with its
multipliers updated, at most MULTIPLIER_PASSES searches in all; the others stay where
they are. Every pass runs the same compiled program (the multipliers are per-start
constants, the engine's aux).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError, require_type
from ..optim.bounds import Transform
from ..optim.engine import minimize_loss, start_points
from ..solvers.run_limits import saved_samples
from ..solvers.schemes import DEFAULT_SCHEME
from ..solvers.tolerance import MAX_REFINEMENTS, next_level
from . import metrics
from .constraints import (
    bound_sensitivities,
    excesses,
    feasible,
    penalty,
    updated_multipliers,
)
from .optimize_spec import CTOL, OptimizeSpec
from .step_error import step_error, step_error_program

PENALTY = 1e6  # scaled loss of a design whose objective is not finite
MULTIPLIER_PASSES = 8  # the most searches per start, the multipliers updated between
PROGRESS = 0.5  # ... while each update at least halves the start's largest excess


@dataclasses.dataclass(frozen=True)
class LossScale:
    """Progress event, before a search: what its progress lines' "best loss" is (the
    objective divided by its value at the start design, negated when maximising, plus
    the constraints' terms). Until 2026-12-25 the lines showed "best loss -8.57288"
    for a best mean_speed of 0.337 m/s with nothing to read it by."""

    label: str
    objective: str
    maximize: bool
    scale: float  # the start design's |objective|, in its unit (1 if it was 0)
    unit: str
    constraints: bool

    def __str__(self) -> str:
        sign = "-" if self.maximize else ""
        unit = f" {self.unit}" if self.unit else ""
        terms = ", plus the constraints' terms" if self.constraints else ""
        return (
            f"  {self.label}: loss = {sign}{self.objective} / {self.scale:.6g}{unit}"
            f" (the start design's |{self.objective}|){terms}"
        )


def _evaluator(spec: OptimizeSpec):
    """Physical design values (p,) -> (metrics, flags) of the run."""
    setup = spec.setup
    model, base = setup.model(setup.n_segments[0]), setup.base_params()

    def evaluate(p):
        params = setup.with_values(base, dict(zip(spec.names, p, strict=True)))
        return metrics.evaluate(model, params, setup.t_end, setup.dt, setup.metric_dt)

    return evaluate


def _loss(spec: OptimizeSpec, transform: Transform, scale: float):
    """loss(z, aux) = -+objective / scale + the constraints' augmented Lagrangian term
    with multipliers aux (2 C,) (design.constraints; PENALTY if not finite or the run
    is not ok), gradient by jacfwd."""
    evaluate = _evaluator(spec)
    sign = -1.0 if spec.maximize else 1.0

    def scaled(z, lam):
        values, flags = evaluate(transform.to_physical(z))
        value = sign * values[spec.objective] / scale
        value = value + penalty(spec.constraints, values, lam)
        value = jnp.where(flags["ok"], value, jnp.nan)
        return value, value

    @jax.custom_vjp
    def loss(z, aux):
        value = scaled(z, aux)[0]
        return jnp.where(jnp.isfinite(value), value, PENALTY)

    def fwd(z, aux):
        grad, value = jax.jacfwd(scaled, has_aux=True)(z, aux)
        bad = ~jnp.isfinite(value)
        grad = jnp.where(bad | ~jnp.isfinite(grad), 0.0, grad)
        return jnp.where(bad, PENALTY, value), (grad, aux)

    def bwd(res, g):
        grad, aux = res
        return g * grad, jnp.zeros_like(aux)

    loss.defvjp(fwd, bwd)
    return loss, sign


@dataclasses.dataclass(frozen=True)
class OptimizeResult:
    """Start and best design (values by name), their objective values and metrics, the
    improvement best - start (start - best when minimising; objective units) and per
    start: init, final, objective, status, iterations."""

    objective: str
    maximize: bool
    start: dict
    start_value: float
    start_metrics: dict
    best: dict
    best_value: float
    best_metrics: dict
    improvement: float
    relative_improvement: float | None
    starts: list
    constraints: list = dataclasses.field(default_factory=list)  # at the best design
    notes: list = dataclasses.field(default_factory=list)  # what the user must know
    # the step's error at the start and best designs (`design.step_error.step_error`)
    accuracy: dict = dataclasses.field(default_factory=dict)
    tol: float | None = None  # the spec's tol on the best design's err_est (m or rad)
    tol_met: bool = True
    # the searches redone from the best design at a refined step (a tol not met), in
    # order: reason, objective, status, iterations; `best` is the last one's
    refits: list = dataclasses.field(default_factory=list)
    ctol: float = CTOL  # a constraint holds within ctol times its bound's magnitude


def _search(
    spec: OptimizeSpec,
    transform: Transform,
    z0: np.ndarray,
    multipliers=None,
    label: str = "optimize",
):
    """(starts, value and metrics at the starting design) of the optimisation from the
    unconstrained starts z0 (S, p) at the spec's run. A start that ends more than ctol
    past a bound is searched again from there with its multipliers updated, at most
    MULTIPLIER_PASSES searches and only while each update at least halves its largest
    excess (PROGRESS); `multipliers` (S, 2 C) are the first search's (default 0);
    `label` names the search in its progress reports. Each start a dict: init, final
    (by name), objective, feasible, status (its last search's), iterations (all its
    searches'), passes, multipliers (its last search's, lower and upper side of each
    constraint in turn)."""
    evaluate = jax.jit(_evaluator(spec))
    f0, start_metrics = _start(spec, evaluate)
    scale = abs(f0) or 1.0
    loss, _ = _loss(spec, transform, scale)
    if spec.settings.progress:
        unit = metrics.unit(spec.setup.model(spec.setup.n_segments[0]), spec.objective)
        progress = LossScale(
            label, spec.objective, spec.maximize, scale, unit, bool(spec.constraints)
        )
        spec.settings.progress(progress)
    n = len(z0)
    z, lam = np.array(z0, dtype=float), np.zeros((n, 2 * len(spec.constraints)))
    if multipliers is not None:
        lam[:] = multipliers
    status, iterations, passes = [""] * n, np.zeros(n, int), np.zeros(n, int)
    lowest = [(math.nan, 0, math.nan)] * n  # its last search's (lowest, at, end) losses
    outcome, active = [None] * n, np.ones(n, bool)
    worst = np.full(n, np.inf)  # each start's largest excess after its last search
    for k in range(MULTIPLIER_PASSES):
        shown = label if k == 0 else f"{label}, multiplier pass {k + 1}"
        results = minimize_loss(
            loss, z, spec.settings, lam, shown, penalty=PENALTY, active=active
        )
        for i in np.flatnonzero(active):
            z[i], status[i] = results[i].z, results[i].status
            iterations[i] += results[i].iterations
            passes[i] += 1
            r = results[i]
            lowest[i] = (r.lowest, iterations[i] - r.iterations + r.lowest_at, r.loss)
            final = jnp.asarray(transform.to_physical(z[i]))
            outcome[i] = jax.tree.map(float, evaluate(final))
            excess = np.asarray(excesses(spec.constraints, outcome[i][0]))
            before, worst[i] = worst[i], np.max(excess, initial=0.0)
            # searched again only while past ctol, its run ok, and the last update of
            # its multipliers at least halved its excess (an infeasible bound does not)
            if (
                k + 1 < MULTIPLIER_PASSES
                and worst[i] > spec.ctol
                and outcome[i][1]["ok"]
                and not status[i].startswith("failed")
                and worst[i] <= PROGRESS * before
            ):
                lam[i] = updated_multipliers(excess, lam[i])
            else:
                active[i] = False
        if not active.any():
            break
    starts = []
    for i in range(n):
        values, flags = outcome[i]
        ok = bool(flags["ok"])
        starts.append(
            {
                "init": spec.named(transform.to_physical(z0[i])),
                "final": spec.named(transform.to_physical(z[i])),
                "objective": values[spec.objective] if ok else math.nan,
                "feasible": bool(feasible(spec.constraints, values, spec.ctol)) and ok,
                "status": status[i],
                "iterations": int(iterations[i]),
                "passes": int(passes[i]),
                "multipliers": lam[i].tolist(),
                # the lowest loss its last search passed, after how many iterations (of
                # all its searches), and its loss at the end: above the lowest when
                # Adam's steps overshot (found 2026-12-25)
                "lowest_loss": _float_or_none(lowest[i][0]),
                "lowest_at": int(lowest[i][1]),
                "final_loss": _float_or_none(lowest[i][2]),
            }
        )
    return starts, f0, start_metrics


def _float_or_none(value: float) -> float | None:
    """A loss for optimize.json: None where it is not finite (JSON has no nan)."""
    return float(value) if math.isfinite(value) else None


def _start(spec: OptimizeSpec, evaluate) -> tuple[float, dict]:
    """(objective, metrics) at the starting design, by the jitted `evaluate`."""
    init = np.array([f.init for f in spec.free])
    start_metrics, start_flags = jax.tree.map(float, evaluate(jnp.asarray(init)))
    f0 = start_metrics[spec.objective]
    if not (math.isfinite(f0) and start_flags["ok"]):
        # why, as a sweep row's status says it (until 2026-12-24 "diverged, ran away,
        # never reached" for every cause: a step check that failed was never named)
        model = spec.setup.model(spec.setup.n_segments[0])
        why = metrics.status(model, {k: np.array([v]) for k, v in start_flags.items()})
        why = why[0] if why[0] != "ok" else metrics.UNDEFINED_NOTE
        raise InputError(
            f"{spec.objective} = {f0!r} at the starting design {spec.named(init)}: the"
            f" run is not ok or the objective not finite ({why}); allowed: a starting"
            " design where it is defined"
        )
    return f0, start_metrics


def _best(spec: OptimizeSpec, starts: list) -> dict:
    good = [s for s in starts if math.isfinite(s["objective"])]
    if not good:
        raise InputError(
            "every start of the optimisation failed (objective not finite or run not ok)"
        )
    sign = -1.0 if spec.maximize else 1.0
    return max(good, key=lambda s: (s["feasible"], -sign * s["objective"]))


def _meet_tol(spec: OptimizeSpec, transform: Transform, best: dict):
    """(spec at the step whose err_est at the best design meets spec.tol, best design
    there, the refits): the step divided by 2^L (`next_level`, at most MAX_REFINEMENTS
    halvings), the search redone from the best design (one start), until it does."""
    setup = spec.setup
    k = metrics.save_every(setup.dt, setup.metric_dt)
    first = setup.t_end / (saved_samples(setup.t_end, setup.dt, k) * k)  # the step used
    level, one = 0, dataclasses.replace(spec.settings, starts=1)
    refits = []
    while spec.tol is not None and level < MAX_REFINEMENTS:
        program = step_error_program(spec.setup, spec.names)
        values = np.array(list(best["final"].values()))
        err = step_error(program, jnp.asarray(values))["err_est"]
        if err <= spec.tol:
            break
        level = int(next_level(level, err, spec.tol, DEFAULT_SCHEME.order, MAX_REFINEMENTS))
        setup = dataclasses.replace(spec.setup, dt=first / 2**level)
        spec = dataclasses.replace(spec, setup=setup, settings=one)
        z = transform.to_unconstrained(values)[None]
        label = f"optimize, refit at dt {setup.dt:.4g} s"
        best = _best(spec, _search(spec, transform, z, [best["multipliers"]], label)[0])
        refits.append(
            {
                "reason": f"tol: err_est {err:.3g} above tol {spec.tol:g}, dt"
                f" {setup.dt:.4g} s",
                **{key: best[key] for key in ("objective", "status", "iterations")},
            }
        )
    return spec, best, refits


def optimize(spec: OptimizeSpec) -> OptimizeResult:
    """Run the multi-start optimisation of `spec` (`load_optimize_spec`); with
    spec.tol, then refine its step until the best design's err_est meets it."""
    # until 2026-12-25 optimize("sweeps/x.toml") failed with an AttributeError
    require_type("spec", spec, OptimizeSpec, "an OptimizeSpec: load_optimize_spec(path)")
    transform = Transform(spec.free)
    init = np.array([f.init for f in spec.free])
    starts, f0, start_metrics = _search(
        spec, transform, start_points(transform, spec.settings)
    )
    run, best, refits = _meet_tol(spec, transform, _best(spec, starts))
    evaluate = jax.jit(_evaluator(run))
    if run is not spec:  # the start again at the refined step
        f0, start_metrics = _start(run, evaluate)
    best_values = np.array(list(best["final"].values()))
    best_metrics, _ = jax.tree.map(float, evaluate(jnp.asarray(best_values)))
    sign = -1.0 if spec.maximize else 1.0
    improvement = -sign * (best_metrics[spec.objective] - f0)
    sensitivities = bound_sensitivities(
        spec.constraints, best_metrics, best["multipliers"], abs(f0) or 1.0, sign
    )
    held = [
        {
            "constraint": c.text(),
            "metric": c.metric,
            "value": best_metrics[c.metric],
            "holds": bool(c.holds(best_metrics[c.metric], spec.ctol)),
            "exactly": bool(c.holds(best_metrics[c.metric])),
            "sensitivity": per,
        }
        for c, per in zip(spec.constraints, sensitivities, strict=True)
    ]
    program = step_error_program(run.setup, spec.names)
    accuracy = {
        "start": step_error(program, jnp.asarray(init)),
        "best": step_error(program, jnp.asarray(best_values)),
    }
    return OptimizeResult(
        spec.objective,
        spec.maximize,
        spec.named(init),
        f0,
        start_metrics,
        best["final"],
        best_metrics[spec.objective],
        best_metrics,
        improvement,
        improvement / abs(f0) if f0 else None,
        starts,
        held,
        _notes(spec, best, starts, held, accuracy, improvement, refits, start_metrics),
        accuracy,
        spec.tol,
        spec.tol is None or accuracy["best"]["err_est"] <= spec.tol,
        refits,
        spec.ctol,
    )


# the step's error in the objective, at start and best together, above this fraction
# of the improvement is noted: the improvement is then partly the step's
STEP_ERROR_NOTE = 0.1


def _ended_above_lowest(start: dict) -> bool:
    """Whether a start (as `_search` gives it) ended at a loss above the lowest its last
    search passed (beyond rounding: 1e-9 of it)."""
    end, low = start["final_loss"], start["lowest_loss"]
    if start["status"].startswith("failed") or end is None or low is None:
        return False  # (a failed start is reported as such)
    return end - low > 1e-9 * max(abs(low), 1)


def _notes(
    spec, best, starts, held, accuracy, improvement, refits, start_metrics
) -> list[str]:
    """What a user must know about a result: bounds reached, starts or the last refit
    that ran out of iterations, constraints violated (at the best design or at the
    start the improvement is measured from), a tol not met, a step error that is a
    large part of the improvement, and the model's notes on a run of the best design
    (`Model.run_notes`, from its plain values: a planar phase too short for the
    smoothing)."""
    setup = spec.setup
    model = setup.model(setup.n_segments[0])
    params = setup.with_values(setup.base_params(), best["final"])
    notes = [f"the best design: {n}" for n in model.run_notes(params, setup.t_end)]
    for c in spec.constraints:
        value = start_metrics[c.metric]
        if not c.holds(value, spec.ctol):
            notes.append(
                f"the start breaks constraint {c.text()} ({c.metric} = {value:.6g}): the"
                " improvement is measured from a design the constraints do not allow"
            )
    errors = [abs(accuracy[k]["metric_error"][spec.objective]) for k in ("start", "best")]
    if not sum(errors) <= STEP_ERROR_NOTE * abs(improvement):
        notes.append(
            f"the step's error in {spec.objective} (start {errors[0]:.3g}, best"
            f" {errors[1]:.3g}) is more than {STEP_ERROR_NOTE:g} of the improvement"
            f" {abs(improvement):.3g}: give the run a smaller dt or a tol"
        )
    err = accuracy["best"]["err_est"]
    if spec.tol is not None and not err <= spec.tol:
        notes.append(
            f"the best design's err_est {err:.3g} is above tol = {spec.tol:g} after"
            f" {MAX_REFINEMENTS} halvings of the step"
        )
    for f in spec.free:
        value = best["final"][f.name]
        for side, bound in (("lower", f.lower), ("upper", f.upper)):
            if math.isfinite(bound) and abs(value - bound) <= 1e-3 * max(abs(bound), 1e-9):
                notes.append(
                    f"{f.name} = {value:.6g} sits at its {side} bound {bound:g}: the"
                    " optimum may lie beyond it"
                )
    above = [i for i, s in enumerate(starts) if _ended_above_lowest(s)]
    if above:
        s = starts[above[0]]
        tip = (
            f"a smaller learning_rate than {spec.settings.learning_rate:g}, or"
            ' optimizer = "lbfgs"'
            if spec.settings.optimizer == "adam"
            else "more starts or a sweep first"
        )
        notes.append(
            f"{len(above)} of {len(starts)} starts ended at a loss above the lowest they"
            f" passed (start {above[0]}: {s['final_loss']:.6g} at its end,"
            f" {s['lowest_loss']:.6g} after {s['lowest_at']} iterations): each start"
            f" reports where it ended, not the best point it passed; try {tip}"
        )
    stopped = sum(s["status"] == "max_iter" for s in starts)
    if stopped:
        notes.append(
            f"{stopped} of {len(starts)} starts stopped at max_iter ="
            f" {spec.settings.max_iter} before converging (a larger max_iter in the"
            " spec's [optimize] lets them go on)"
        )
    # the sensitivities are the multipliers of a converged search: one stopped short
    # gave a constraint 1.1 % inside its bound a sensitivity (found 2026-12-25)
    shadows = [h["constraint"] for h in held if any(h["sensitivity"].values())]
    if best["status"] == "max_iter" and shadows:
        notes.append(
            f"the best start stopped at max_iter, so the bound sensitivities printed"
            f" ({', '.join(shadows)}) are its multipliers' where it stopped, not yet"
            " the optimum's: they hold only as far as the search converged"
        )
    if refits and refits[-1]["status"] != "converged":
        notes.append(
            f"the search redone at the refined step ({refits[-1]['reason']}) ended"
            f" {refits[-1]['status']} after {refits[-1]['iterations']} iterations: the"
            " best design is where it stopped"
        )
    for h in held:
        if not h["holds"]:
            notes.append(f"constraint {h['constraint']} does not hold at the best design")
    if not best["feasible"] and spec.constraints:
        notes.append(
            "the search redone at the refined step ended at a design that violates a"
            " constraint"
            if refits
            else "no start found a design that meets every constraint"
        )
    return notes
