"""The interface every model implements, and the plain data its outputs are made of.

A model is static configuration (a frozen, hashable dataclass: activation, number of
segments, gait or programme) plus class-level facts (its name, parameter type, presets,
default step). The integrator needs only the dynamics part of the interface; the
command line, recipes, sweeps, design optimisation, trace loading and check-grad use
the rest, always through the registry (`caterjax.models.registry`) and never by a
model's name. docs/architecture.md lists the steps to add a model.

Shapes: a state is `State(q, v, T)` with q, v of shape (n_q, *batch) and T of shape
(n_T, *batch); a trailing batch axis (designs) appears in batched runs, so every rate
must broadcast over it (`state.like`).
"""

from __future__ import annotations

import abc
import dataclasses
import re
from collections.abc import Callable
from typing import Any, ClassVar

import jax
import numpy as np

from ..errors import InputError, closest
from .state import State

ACTIVATIONS = ("instant", "thermal")


def check_activation(activation: str, field: str = "activation") -> str:
    """Return activation; raise `InputError` (naming `field`) unless it is one of
    ACTIVATIONS."""
    if activation not in ACTIVATIONS:
        raise InputError(
            f"{field} = {activation!r} is not allowed: choose one of"
            f" {', '.join(ACTIVATIONS)}{closest(str(activation), ACTIVATIONS)}"
        )
    return activation


DIVERGED_NOTE = "diverged (non-finite or |state| > 1e6)"
PARAMS_NOTE = (
    "a parameter is outside its allowed range (a traced value, which cannot be refused"
    " before the run: `caterjax params MODEL` lists the ranges)"
)
ESTIMATE_NOTE = (
    "the error estimate's run at twice the step diverged (err_est > 1e6): the step is"
    " near its stability limit; use a smaller dt"
)


def run_check_notes(model) -> dict[str, str]:
    """check name -> what its failure means: the integrator's checks ("finite",
    "params", "estimate") and the model's own (`Model.check_notes`)."""
    return {
        "finite": DIVERGED_NOTE,
        "params": PARAMS_NOTE,
        "estimate": ESTIMATE_NOTE,
        **model.check_notes(),
    }


def fixed(x: float, decimals: int = 4) -> str:
    """x with `decimals` decimals, a value that rounds to zero without a sign: a crawl
    that did not move (-2.7e-14 m) read "-0.0000" in the headline until 2026-12-25."""
    return f"{round(x, decimals) + 0.0:.{decimals}f}"


def coordinate_unit(model) -> str:
    """The unit of `Trajectory.err_est` for `model`: its coordinates' units joined by
    " or " ("m" for the crawl, "rad" for the lift, "m or rad" for the planar body,
    whose estimate is the largest over positions and angles). They were joined by "/"
    until 2026-12-25: "m/rad" read as metres per radian (as "N m/rad" is, k_f's)."""
    units = {re.sub(r"\d+$", "<i>", c): None for c in model.columns()["q"]}
    return " or ".join(sorted({model.column_units().get(c, "") for c in units}))


def column_unit(model, name: str) -> str:
    """The unit of trajectory column `name` of `model` (its `column_units()` pattern;
    '<i>' is a 1-based index); "1" if no pattern matches."""
    for pattern, unit in model.column_units().items():
        regex = re.escape(pattern).replace(re.escape("<i>"), "[1-9][0-9]*")
        if re.fullmatch(regex, name):
            return unit
    return "1"


def unused_problem(model, name: str, field: str) -> str | None:
    """The one rule for a parameter a run is given (--set, a recipe's `set`, a sweep's
    [vary] and [sweep.set], an optimisation's [design]): the message refusing `name`
    (given as `field`) when it has no effect on `model` (`Model.unused_parameters`: a
    thermal-only parameter of an instant run, a planar phase_k beyond the programme's
    phases), None when the model uses it."""
    unused = model.unused_parameters()
    if name not in unused:
        return None
    return (
        f"{field} is not allowed: it has no effect on this run ({unused[name]});"
        f" allowed: a parameter the model uses (`caterjax params {model.name}` marks"
        " the ones an activation ignores)"
    )


def check_used(values: dict, model, field: str = "--set ") -> None:
    """InputError when a parameter set (named `field` + its name) has no effect on
    `model` (`unused_problem`): the run would silently ignore it."""
    for name in values:
        problem = unused_problem(model, name, f"{field}{name}")
        if problem:
            raise InputError(problem)


def batch_size(params) -> int:
    """B, the designs of plain batched params (`Model.batch_notes`: each leaf a number
    shared by every design or a (B,) array with one value per design); 1 when none
    has one."""
    sizes = [np.shape(v)[0] for v in params.as_dict().values() if np.ndim(v) == 1]
    return sizes[0] if sizes else 1


def failed_checks(model, traj) -> list[str]:
    """The notes of the checks a (single) run failed: [] when it is ok."""
    notes = run_check_notes(model)
    return [notes.get(k, k) for k, passed in traj.checks.items() if not bool(passed)]


@dataclasses.dataclass(frozen=True)
class MetricInfo:
    """One scalar metric of a run: its unit, an axis label (without unit) and whether
    larger is better by default (for sweeps' "best" and design optimisation)."""

    unit: str
    label: str
    maximize: bool = False


@dataclasses.dataclass(frozen=True)
class Line:
    """One curve of a figure panel: (N+1,) values against the trajectory's time."""

    label: str
    values: Any
    style: str = "-"


@dataclasses.dataclass(frozen=True)
class Panel:
    """One panel of a model's figure, as data (the report layer draws it).

    lanes: draw each line in its own lane (on/off signals in [0, 1]);
    hlines: (value, label) reference levels; points: (t, value, label) markers;
    yticks: explicit ticks or None; spans: (t_start, t_end, label) time intervals to
    shade (e.g. a programme's phases; one colour per distinct label); spans_note: what
    the shading's legend adds, e.g. that only the first phases are shaded.
    """

    title: str
    ylabel: str
    lines: tuple[Line, ...]
    lanes: bool = False
    hlines: tuple[tuple[float, str], ...] = ()
    points: tuple[tuple[float, float, str], ...] = ()
    yticks: tuple[float, ...] | None = None
    spans: tuple[tuple[float, float, str], ...] = ()
    spans_note: str = ""


@dataclasses.dataclass(frozen=True)
class Spring:
    """One element of an animation: a line between two moving points.

    ends: (F, 2, 2) the two ends' (x, z) in m per frame; heat: (F,) heater signal or
    activation in [0, 1] (drawn cold blue to hot red); width: line width in points.
    """

    label: str
    ends: Any
    heat: Any
    width: float = 2.0


@dataclasses.dataclass(frozen=True)
class Scene:
    """What `simulate --animate` draws, as data (the report layer draws it).

    t: (F,) frame times, s; bodies: (F, n, P, 2) outline of each rigid body, (x, z) in
    m; anchored: (F, n) magnet signal in [0, 1] (drawn as the body's colour and a bar
    under it); springs: the elements; floor: the floor's height, m.
    """

    t: Any
    bodies: Any
    anchored: Any
    springs: tuple[Spring, ...] = ()
    floor: float = 0.0
    title: str = ""


def temperature_panel(model, traj, title: str, levels: tuple = ()) -> Panel:
    """A panel of every element temperature of a thermal run (degC), by column name;
    levels: (degC, label) reference lines (the elements' transition temperatures)."""
    temps = traj.T
    lines = tuple(Line(name, temps[:, i]) for i, name in enumerate(model.columns()["T"]))
    return Panel(title, "temperature (°C)", lines, hlines=tuple(levels))


@dataclasses.dataclass(frozen=True)
class GradCase:
    """A short run whose scalar metric check-grad differentiates in every parameter."""

    name: str
    model: Model
    params: Any
    t_end: float
    metric: Callable


class Model(abc.ABC):
    """The model protocol. Subclasses are frozen dataclasses (static configuration)."""

    # -- class-level facts ------------------------------------------------------------
    name: ClassVar[str]  # registry key, e.g. "crawl"
    params_type: ClassVar[type]  # frozen dataclass pytree with units and ranges
    default_dt: ClassVar[float]  # largest default step, s
    options: ClassVar[tuple[str, ...]] = ()  # static options a user may set by name
    default_objective: ClassVar[str]  # metric a sweep ranks and optimize targets
    description: ClassVar[str] = ""  # one line for `caterjax params`

    activation: str
    n_segments: int

    @classmethod
    @abc.abstractmethod
    def presets(cls) -> dict[str, tuple[Any, str]]:
        """Preset name -> (params, activation); the first one is the default."""

    @classmethod
    def from_options(cls, activation: str, **options) -> Model:
        """The model for an activation and static options (names in `options`)."""
        return cls(activation=activation, **options)

    @classmethod
    def with_values(cls, params, values: dict):
        """`params` with `values` changed (values may be traced). Models with derived
        defaults (the lift's I = m R^2) override this."""
        return params.replace(**values)

    @classmethod
    def inert_parameters(cls, activation: str) -> set[str]:
        """Parameters that do not affect a run with this activation."""
        return set()

    def unused_parameters(self) -> dict[str, str]:
        """Parameters that do not affect a run of this model as configured (its
        activation's inert ones, and any its static options leave unused) -> why."""
        why = f"activation = {self.activation!r}"
        return {n: why for n in type(self).inert_parameters(self.activation)}

    def run_notes(self, params, t_end: float) -> list[str]:
        """What a user should know about a run of `params` to t_end (s) that is no
        error: notes, from concrete values of one design before the run (plain
        Python). The command line prints them and summary.json lists them. A model
        overrides this or `batch_notes` (faster over many designs); by default the
        texts of `batch_notes` for this one design, and none where neither is
        overridden."""
        if type(self).batch_notes is Model.batch_notes:
            return []
        return [note for note, _ in self.batch_notes(params, t_end)]

    def batch_notes(self, params, t_end: float) -> list[tuple[str, np.ndarray]]:
        """`run_notes` of many designs at once, before their run: `params` as
        `simulate_batch` takes them, plain values (each leaf a number shared by every
        design, or a numpy (B,) array with one value per design); each note with a
        (B,) bool array, the designs it applies to. Sweeps, `predict`'s draws and the
        like count the designs each note applies to with it.

        The default: nothing where `run_notes` is the base class's (no notes: nothing
        to compute, whatever B); otherwise `run_notes` design by design, equal texts
        merged. That costs a Python call per design (the planar body's took 0.35 ms:
        35 s for 100,000 designs), so a model with notes overrides it with one
        computation over the arrays (the planar body's: 15-25 ms for 100,000, 0.4-0.8 s
        the first time, JAX dispatching its array operations), its notes' texts then
        covering every design they apply to (ranges where their values differ), and
        `run_notes` then comes from it."""
        if type(self).run_notes is Model.run_notes:
            return []
        batched = {k: np.asarray(v) for k, v in params.as_dict().items() if np.ndim(v) == 1}
        n = batch_size(params)
        masks: dict[str, np.ndarray] = {}
        for i in range(n):
            one = params.replace(**{k: v[i] for k, v in batched.items()})
            for note in self.run_notes(one, t_end):
                masks.setdefault(note, np.zeros(n, bool))[i] = True
        return list(masks.items())

    @classmethod
    @abc.abstractmethod
    def column_units(cls) -> dict[str, str]:
        """Trajectory column patterns -> unit; '<i>' stands for a 1-based index."""

    # -- dynamics: the integrator contract ----------------------------------------------
    @property
    @abc.abstractmethod
    def n_T(self) -> int:
        """Number of temperature states (0 with instant activation)."""

    @abc.abstractmethod
    def columns(self) -> dict[str, list[str]]:
        """Column names of q, v and T, in state order."""

    @abc.abstractmethod
    def initial_state(self, params, dtype=None, batch: tuple = ()) -> State:
        """The rest state, arrays of shape (n, *batch) and float type dtype: float32 or
        float64, None (the default) JAX's default float (float64 with jax_enable_x64,
        else float32), as `simulate` takes it (`state.check_dtype`: another type is
        refused). Until 2026-12-25 dtype had no default (a TypeError without it) and an
        integer type was taken (a state of int32 zeros)."""

    def drive(self, t, params):
        """The time-only inputs of the dynamics at time t (s): a pytree, for example a
        gait's smoothed magnet and heater signals. The three functions below receive
        it as `d` instead of the time. The integrator evaluates it for all of a run's
        stage times before stepping (`solvers.march.drive_inputs`), which takes
        its kernels out of the chain of dependent steps. The default is t itself, for
        models whose rates read the time directly."""
        return t

    @abc.abstractmethod
    def explicit_rates(self, d, state: State, params):
        """Non-stiff part at drive d = drive(t, params): (acceleration like state.v,
        dT/dt like state.T)."""

    @abc.abstractmethod
    def implicit_accel(self, d, q, v, params):
        """Stiff, velocity-only part of the acceleration at drive d, like v."""

    @abc.abstractmethod
    def implicit_solve(self, d, q, v_hat, h, params):
        """v with v = v_hat + h * implicit_accel(d, q, v, params); differentiable."""

    # whether the step-doubling error estimate compares the run with its run at twice
    # the step after every step of the latter (`solvers.lockstep`), not only at the
    # saved samples: for models whose largest errors are made between the samples
    # (the planar body's impacts). The estimate then cannot reuse a run's samples
    # (simulate_batch's `coarse`), so a tolerance's refinements cost 1.5x, not 1x.
    estimate_every_step: ClassVar[bool] = False

    # whether `implicit_flow` is implemented (schemes that need it check this first)
    has_implicit_flow: ClassVar[bool] = False

    def implicit_flow(self, d, q, v, a, h, params):
        """v(h) of v' = a + implicit_accel(d, q, v, params) from v with the explicit
        acceleration a held constant over h (s): the stiff part's exact flow under a
        frozen load, for `solvers.exact_flow`. Models that have one set
        `has_implicit_flow`; the default has none."""
        raise NotImplementedError(f"model {self.name!r} has no exact stiff flow")

    # -- between the saved samples ------------------------------------------------------
    def monitor_start(self, params, state: State):
        """The start of a fold over every state of a run (`monitor_step`), for what
        happens between the saved samples (the planar body's impacts, over within a few
        ms): a pytree of arrays, each of shape (..., *batch) for a state in the
        (channels, designs) layout. None (the default): nothing is folded, and the
        run's loop carries nothing more."""
        return None

    def monitor_step(self, params, acc, state: State):
        """acc after one more state of the run (the initial state is monitor_start's).
        The integrator applies it after every step (Trajectory.monitored holds the
        result); applied to the saved samples instead it gives the same fold at their
        spacing."""
        return acc

    @abc.abstractmethod
    def observe(self, t, state: State, params) -> dict:
        """Switching signals and activations at one time: name -> (k, *batch)."""

    def accelerations(self, params, traj):
        """Accelerations (N+1, n_q) at the saved samples: explicit + implicit parts of
        the right-hand side at each saved state (exact, unlike differencing v)."""

        def one(t, q, v, T):
            d = self.drive(t, params)
            a_expl, _ = self.explicit_rates(d, State(q, v, T), params)
            return a_expl + self.implicit_accel(d, q, v, params)

        return jax.vmap(one)(traj.t, traj.q, traj.v, traj.T)

    # -- outputs ------------------------------------------------------------------------
    @abc.abstractmethod
    def metric_info(self) -> dict[str, MetricInfo]:
        """The metrics `metrics` returns, in table order."""

    @abc.abstractmethod
    def metrics(self, params, traj) -> tuple[dict, dict]:
        """(values, flags) of one trajectory, each name -> scalar (traceable).

        flags holds at least "finite" (no divergence) and "ok" (finite and physical);
        other flags are explained by `flag_notes`.
        """

    def envelope(self, params, traj) -> dict:
        """Checks that a run stayed physical and its step resolved the stiffest
        explicit term (traj.h is the step, s): name -> () bool, True when passed.
        The integrator adds "finite" and sets Trajectory.ok = every check passed."""
        return {}

    def check_notes(self) -> dict[str, str]:
        """Check name -> what it means when it fails (one line, for warnings and
        sweep rows)."""
        return {}

    def sweep_overview(self) -> tuple[str, ...]:
        """Metrics a sweep's figure shows beside the ranked one; a per-segment family
        name ("slip" for slip_1..slip_n) is shown summed."""
        return ()

    # metric flags whose False the headline already states (the lift's "reached": "time
    # to 90 deg: never reached"): `simulate` does not say it again as a note
    headline_flags: ClassVar[tuple[str, ...]] = ()

    def flag_notes(self, values: dict | None = None) -> dict[str, str]:
        """Flag name -> the note a sweep row gets when that flag is False (and
        `simulate` prints, and lists in summary.json's notes, after a run that is ok,
        but for the `headline_flags`).
        values: one run's metrics (`metrics`, concrete), for notes that quote them
        (simulate's); None: the notes of any design (a sweep's rows)."""
        return {}

    @abc.abstractmethod
    def summary(self, params, traj) -> dict:
        """Metrics of one run for summary.json (plain floats, lists, None)."""

    @abc.abstractmethod
    def headline(self, summary: dict) -> str:
        """One line describing a run's result for the terminal."""

    @abc.abstractmethod
    def panels(self, params, traj) -> list[Panel]:
        """The figure `simulate --plot` draws, as panels sharing the time axis."""

    def scene(self, params, traj, frame_times) -> Scene | None:
        """The body at `frame_times` (s) for `simulate --animate`; None (the default):
        this model cannot be animated."""
        return None

    def run_time(self, params) -> float | None:
        """The natural length of a run with `params` in s (e.g. a programme played
        once, at the durations its parameters give), which the command line uses when
        no --t-end is given; None (the default): 6 s."""
        return None

    def effective_values(self, params) -> dict[str, float]:
        """name -> the value a run of `params` uses, for parameters whose stored value
        stands for another (the planar body's phase_k = 0: its programme's duration_k),
        from concrete values: where a fit or a design optimisation starts such a
        parameter when no init is given. None by default."""
        return {}

    @classmethod
    def gradcheck_cases(cls) -> list[GradCase]:
        """Runs that check-grad uses for this model (default: none)."""
        return []
