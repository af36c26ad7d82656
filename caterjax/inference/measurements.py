"""Experiments and the closed family of measurements a fit compares them with.

An `Experiment` is one simulated run (model, fixed parameters, horizon, step). A
measurement belongs to one experiment and turns its trajectory into residuals already
divided by their standard deviations:

- `TraceMeasurement`: a time series of one trajectory column at given times;
- `EventTime`: the first time a coordinate (phi, x_i) crosses a level upwards
  (docs/model.md: "time to 90 deg");
- `PointValue`: one column's value at one time (e.g. x1 at 6 s, v1 at 1 s).

Data flow: free values -> experiment params -> simulate -> Trajectory -> residuals.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError, closest, require_finite
from ..models.parameters import ParamSet
from ..models.protocol import Model, column_unit
from ..models.trajectory import (
    LinearRead,
    Trajectory,
    check_angle_level,
    first_crossing,
    sample_at,
)
from ..solvers.integrate import simulate
from ..solvers.run_limits import default_step, save_times, saved_samples
from ..solvers.schemes import check_scheme

# A sample time within this fraction of the save interval from a saved sample is read
# off that sample (see `save_interval`)
ON_GRID_RTOL = 1e-9


@dataclasses.dataclass(frozen=True, eq=False)
class Experiment:
    """One simulated run: model (static), params (fixed values), t_end and dt in s, the
    integration scheme (a member of solvers.SCHEMES or its name; None: the default) and
    tol: None, or the largest step-doubling error estimate (`Trajectory.err_est`, m or
    rad) its run may have at the fitted values (the fit refines dt until it does,
    `inference.identify`); fixed: the names of the parameters given explicitly (a
    recipe's `set`), which free values never re-derive."""

    name: str
    model: Model
    params: ParamSet
    t_end: float
    dt: float | None = None  # None: the model's default step
    scheme: object = None
    tol: float | None = None
    fixed: tuple = ()  # names of the parameters a recipe's `set` gives (kept as given)

    def __post_init__(self):
        # a name ("exact_flow", as simulate takes it) as its scheme: the fit's step
        # error read its order and failed after the fit (AttributeError) until 2026-12-24
        if self.scheme is not None:
            object.__setattr__(self, "scheme", check_scheme(self.model, self.scheme))

    def with_values(self, values: dict):
        """This experiment's params with the free values that belong to its model,
        changed by the model's rule (`Model.with_values`: the lift's I = m R^2 when m or
        R is free; until 2026-12-24 I stayed at the preset's value), except that a
        parameter in `fixed` stays as given."""
        own = {k: v for k, v in values.items() if k in self.params.names()}
        keep = {k: getattr(self.params, k) for k in self.fixed if k not in own}
        return self.model.with_values(self.params, {**keep, **own})

    def run_notes(self, values: dict) -> list[str]:
        """The model's notes on this experiment's run at `values` (plain numbers, e.g. a
        fit's result), before the run (`Model.run_notes`: a planar phase too short for
        the signals' smoothing)."""
        return self.model.run_notes(self.with_values(values), self.t_end)

    def run(self, values: dict, save_every: int = 1) -> Trajectory:
        return simulate(
            self.model,
            self.with_values(values),
            self.t_end,
            self.dt,
            save_every=save_every,
            scheme=self.scheme,
        )

    @property
    def steps(self) -> int:
        """The number of steps of a run saving every step."""
        dt = default_step(self.model, self.t_end) if self.dt is None else self.dt
        return saved_samples(self.t_end, dt, 1)


def _divisors(n: int) -> list[int]:
    """The divisors of n, largest first."""
    small = [d for d in range(1, math.isqrt(n) + 1) if n % d == 0]
    return sorted({*small, *(n // d for d in small)}, reverse=True)


def save_interval(exp: Experiment, measurements) -> int:
    """The largest save interval s (steps) at which every measurement of `exp` is read
    off a saved sample exactly: s divides the run's step count (so the steps are the
    same as saving every step) and each needed time is a multiple of s steps. 1 when a
    measurement needs every step (an event time, a trace with a time offset).

    A trace sampled on the step grid (the synthetic crawl traces: every 0.05 s with
    1 ms steps) then saves 1 step in 50: the same residuals, and a forward-mode
    Jacobian in 4 parameters of a 6 s crawl in 25 instead of 35 ms, since storing
    every step's state and tangents is a large part of it (measured 2026-12-13, jax
    0.10.2, CPU; the posterior's log-density gradient did not change)."""
    n = exp.steps
    times = []
    for m in measurements:
        needed = m.sample_times()
        if needed is None:
            return 1
        times.append(np.asarray(needed, dtype=float))
    if not times:
        return n
    steps = np.concatenate(times) / (exp.t_end / n)  # in steps, ideally whole numbers
    for s in _divisors(n):
        k = steps / s
        if np.all(np.abs(k - np.round(k)) <= ON_GRID_RTOL * np.maximum(1.0, k)):
            return s
    return 1


def linear_read(times, exp: Experiment, traj: Trajectory) -> LinearRead:
    """The linear read at `times` (K,) s of `traj`, a run of `exp`, found on the host:
    inside a compiled program on the run's save grid, which t_end and the number of
    samples fix before tracing (`run_limits.save_times`), outside one on traj.t."""
    t = traj.t
    if isinstance(t, jax.core.Tracer):
        t = save_times(exp.t_end, t.shape[-1] - 1, t.dtype)
    return LinearRead.on_grid(times, np.asarray(t))


def column(model, traj: Trajectory, name: str):
    """(values, time derivative or None) of one trajectory column, each (N+1,)."""
    cols = model.columns()
    if name in cols["q"]:
        i = cols["q"].index(name)
        return traj.q[:, i], traj.v[:, i]
    if name in cols["v"]:
        return traj.v[:, cols["v"].index(name)], None
    if name in cols["T"]:
        return traj.T[:, cols["T"].index(name)], None
    allowed = cols["q"] + cols["v"] + cols["T"]
    raise InputError(
        f"column {name!r} is not a column of this {model.name} model"
        f" ({model.activation} activation){closest(name, allowed)}; allowed:"
        f" {', '.join(allowed)}"
    )


def _check_times(label, times, t_end):
    times = np.asarray(times, dtype=float)
    if np.any(times < 0) or np.any(times > t_end * (1 + 1e-12)):
        raise InputError(
            f"{label}: time {float(times[(times < 0) | (times > t_end)][0])!r} s is outside"
            f" the experiment's run; allowed: 0 to t_end = {t_end} s"
        )


def check_event_level(field: str, exp: Experiment, name: str, level, shown=None):
    """InputError when coordinate `name` of experiment `exp` starts (its rest state at
    the experiment's values) at or above `level` (its unit), given as `field` (shown
    as `shown`, default the level in that unit): an event time is the first UPWARD
    crossing, which such a run never makes (unless it first falls below the level).
    Until 2026-12-25 it was fitted, and reported "not reached" with a negative model
    time (the never-reached surrogate below t_end: -0.279 s for x1 rising to -5 mm)."""
    cols = exp.model.columns()["q"]
    start = float(np.asarray(exp.model.initial_state(exp.params).q)[cols.index(name)])
    if float(level) > start:
        return
    unit = column_unit(exp.model, name)
    shown = f"{float(level)!r} {unit}" if shown is None else shown
    raise InputError(
        f"{field} = {shown} is not allowed: {name} starts at {start:.6g} {unit} (at rest,"
        " at the experiment's values), at or above the level, and an event time is the"
        f" first upward crossing of it; allowed: a level above {start:.6g} {unit} (time"
        " a falling coordinate by a point or trace measurement)"
    )


# A residual (model - value) / sigma must stay far inside float64 (its square is summed
# into chi^2): sigma >= 1 / Z_MAX (in the measurement's unit) and |value| <= Z_MAX sigma.
# A sigma of 1e-300 made z = -inf and a "converged" fit with chi^2 = inf.
Z_MAX = 1e100


def _named(m) -> str:
    """How messages name a measurement: its label, or without one its kind, experiment
    and column."""
    return m.label or f"{type(m).__name__} of {m.experiment!r}, column {m.column!r}"


def _label_unlabelled(m) -> None:
    """Give a measurement built without a label (from Python) the name `_named` gives
    it, so that messages, the fit's residual table and its statuses name it (they read
    `label`; until 2026-12-24 such a measurement was '' there: ': experiment = ...',
    'stalled:  not reached')."""
    if not m.label:
        object.__setattr__(m, "label", _named(m))


def _finite_numbers(m, fields: tuple[str, ...]) -> None:
    """Store the scalar fields of a measurement built from Python as floats; InputError
    naming the measurement and field for one that is no finite number (a NaN value or
    level passed validation and was fitted as a 1e6-sigma residual, a str failed in
    numpy)."""
    for field in fields:
        number = require_finite(f"{m.label}: {field}", getattr(m, field))
        object.__setattr__(m, field, number)


def _check_sigma(label, sigma, values):
    """sigma (scalar or (N,)) finite, > 0 and not so small beside the data values
    (same shape; NaN where missing) that the normalised residuals overflow."""
    sigma = np.asarray(sigma, dtype=float)
    if not np.all(np.isfinite(sigma) & (sigma > 0)):
        raise InputError(
            f"{label}: sigma = {float(sigma.ravel()[0])!r} is not allowed: it must be > 0"
        )
    values = np.broadcast_to(np.asarray(values, dtype=float), sigma.shape)
    with np.errstate(invalid="ignore", over="ignore"):  # an overflow is what it finds
        bad = (sigma < 1 / Z_MAX) | (np.abs(values) > Z_MAX * sigma)
    if np.any(bad):
        j = np.flatnonzero(bad.ravel())[0]
        raise InputError(
            f"{label}: sigma = {float(sigma.ravel()[j])!r} is not allowed with value"
            f" {float(values.ravel()[j])!r}: the normalised residual (model - value) /"
            f" sigma would overflow; allowed: sigma >= {1 / Z_MAX:g} and"
            f" |value| <= {Z_MAX:g} sigma"
        )


LOSSES = ("l2", "huber", "student_t")
HUBER_K = 1.345  # the Huber threshold in sigmas (95 % efficiency under Gaussian noise)
DOWN_WEIGHTED = 0.5  # a point whose robust weight is below this is reported


def robust_scale(z, loss: str, k: float):
    """Transformed residuals sign(z) sqrt(2 rho(z)) of normalised residuals z, so that
    1/2 sum of their squares is sum rho(z): "l2" rho = z^2/2 (z itself); "huber" with
    threshold k (sigmas); "student_t" with k = nu degrees of freedom,
    rho = (nu + 1)/2 ln(1 + z^2/nu). Written as z * sqrt(2 rho / z^2), finite at z = 0."""
    if loss == "l2":
        return z
    if loss == "huber":
        a = jnp.abs(z)
        big = a > k
        ratio = jnp.where(big, (2 * k * a - k * k) / jnp.where(big, z * z, 1.0), 1.0)
        return z * jnp.sqrt(ratio)
    u = z * z / k
    small = u < 1e-8
    log_ratio = jnp.where(small, 1.0 - u / 2, jnp.log1p(u) / jnp.where(small, 1.0, u))
    return z * jnp.sqrt((k + 1) / k * log_ratio)


def robust_weight(z, loss: str, k: float) -> np.ndarray:
    """The iteratively-reweighted-least-squares weight psi(z)/z of each point (1 for l2):
    huber min(1, k/|z|), student_t (nu + 1)/(nu + z^2)."""
    z = np.asarray(z, dtype=float)
    if loss == "huber":
        return np.minimum(1.0, k / np.maximum(np.abs(z), 1e-300))
    if loss == "student_t":
        return (k + 1) / (k + z * z)
    return np.ones_like(z)


@dataclasses.dataclass(frozen=True, eq=False)
class TraceMeasurement:
    """Column `column` of experiment `experiment` sampled at `times` (K,) s: data
    `values` (K,) +- `sigma` (a scalar or (K,); stored as (K,)), in the column's unit.

    offset:    None, or the name of a free nuisance parameter, the trace's time offset
               (s): model time = data time - offset (before model time 0 the model is
               at its initial rest state).
    loss:      "l2", "huber" (threshold loss_k sigmas) or "student_t" (loss_k = nu).
    sigma_fit: sigma is fitted (one value for the column, by maximum likelihood;
               `inference.identify`), `sigma` holds the current value.
    missing:   how many empty cells of the file were skipped (not in times/values).
    """

    experiment: str
    column: str
    times: np.ndarray
    values: np.ndarray
    sigma: np.ndarray
    label: str = ""
    offset: str | None = None
    loss: str = "l2"
    loss_k: float = 0.0
    sigma_fit: bool = False
    missing: int = 0

    kind = "trace"

    def __post_init__(self):
        _label_unlabelled(self)
        # times, values and sigma as (K,) float arrays: a list or a scalar sigma given
        # from Python failed deep inside the fit (a TypeError while tracing, numpy's
        # "cannot broadcast a non-scalar to a scalar array")
        arrays = {}
        for field in ("times", "values", "sigma"):
            try:
                arrays[field] = np.asarray(getattr(self, field), dtype=float)
            except (TypeError, ValueError):
                raise InputError(
                    f"{_named(self)}: {field} = {getattr(self, field)!r} is not allowed:"
                    " it must be numbers"
                ) from None
        times, values, sigma = arrays["times"], arrays["values"], arrays["sigma"]
        if times.ndim != 1 or times.size == 0:
            raise InputError(
                f"{_named(self)}: times has shape {times.shape}; allowed: a non-empty"
                " 1-D array (K,) in s"
            )
        if values.shape != times.shape:
            raise InputError(
                f"{_named(self)}: values has shape {values.shape}; allowed: the shape of"
                f" times, {times.shape}"
            )
        # until 2026-12-25 a NaN time passed the run's bounds and a NaN value became a
        # residual of 1e6 sigma (problem.NONFINITE_RESIDUAL) inside the loss
        for field, array in (("times", times), ("values", values)):
            bad = np.flatnonzero(~np.isfinite(array))
            if bad.size:
                raise InputError(
                    f"{_named(self)}: {field}[{int(bad[0])}] = {float(array[bad[0]])!r}"
                    " is not allowed: finite numbers only; leave a missing sample out of"
                    " times and values (`missing` counts them)"
                )
        if sigma.shape not in ((), times.shape):
            raise InputError(
                f"{_named(self)}: sigma has shape {sigma.shape}; allowed: a scalar or the"
                f" shape of times, {times.shape}"
            )
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "sigma", np.broadcast_to(sigma, times.shape).copy())
        # (t_end, samples, float) of a run traced in a program -> its `LinearRead`
        object.__setattr__(self, "_reads", {})

    def sample_times(self):
        """The model times read (s), or None when they move (a fitted time offset)."""
        return None if self.offset is not None else self.times

    def unit(self, exp: Experiment) -> str:
        """The unit of the data, values and sigma: the column's ("m", "rad", "degC")."""
        return column_unit(exp.model, self.column)

    def validate(self, exp: Experiment) -> None:
        column(exp.model, _empty(exp.model), self.column)
        if self.offset is None:
            _check_times(_named(self), self.times, exp.t_end)
        _check_sigma(_named(self), self.sigma, self.values)

    def predict(self, exp: Experiment, traj: Trajectory, values=None):
        y, dy = column(exp.model, traj, self.column)
        if self.offset is None:
            return self._read(exp, traj)(y)
        # the sample times move with the offset: read the model smoothly in them
        # (`sample_at`); before model time 0 the model is at rest, the first sample
        return sample_at(jnp.asarray(self.times) - values[self.offset], traj.t, y, dy)

    def _read(self, exp: Experiment, traj: Trajectory) -> LinearRead:
        """The `linear_read` of the times on traj, once per save grid in a program.
        jnp.interp's search of the grid on every call was most of a long trace's fit
        (1e6 samples: ~1 s of each iteration's ~2 s, 2026-12-25)."""
        if not isinstance(traj.t, jax.core.Tracer):  # any grid: not kept
            return linear_read(self.times, exp, traj)
        key = (exp.t_end, traj.t.shape[-1], traj.t.dtype)
        if key not in self._reads:
            self._reads[key] = linear_read(self.times, exp, traj)
        return self._reads[key]

    def residuals(self, exp, traj, values=None):
        z = (self.predict(exp, traj, values) - self.values) / self.sigma
        return robust_scale(z, self.loss, self.loss_k)


@dataclasses.dataclass(frozen=True, eq=False)
class EventTime:
    """First time (s) coordinate `column` crosses `level` upwards; data `value` +- sigma.

    level is in the coordinate's unit: rad for an angle (phi, theta_i; math.radians
    for degrees), m for a position (x_i, z_i); value and sigma are in s.
    If the level is never reached the model value is a finite surrogate beyond t_end,
    t_end * (1 + |level - peak| / |level|), so a fit is pushed toward reaching it; the
    fit reports such a measurement as not reached. A level at or below the
    coordinate's start is refused (`check_event_level`).
    """

    experiment: str
    column: str
    level: float
    value: float
    sigma: float
    label: str = ""

    kind = "event"

    def __post_init__(self):
        _label_unlabelled(self)
        _finite_numbers(self, ("level", "value", "sigma"))

    def sample_times(self):
        """None: the crossing is located between any two saved samples."""
        return None

    def unit(self, exp: Experiment) -> str:
        """The unit of the value and sigma: a time, s."""
        return "s"

    def validate(self, exp: Experiment) -> None:
        cols = exp.model.columns()["q"]
        if self.column not in cols:
            raise InputError(
                f"{_named(self)}: column = {self.column!r} is not allowed for an event"
                f" time; allowed: {', '.join(cols)} (coordinates)"
            )
        if column_unit(exp.model, self.column) == "rad":
            check_angle_level(
                "level",
                self.level,
                f"level = math.radians({self.level!r}) for degrees",
                where=f"{_named(self)}: ",
            )
        check_event_level(f"{_named(self)}: level", exp, self.column, self.level)
        _check_times(_named(self), [self.value], exp.t_end)  # reachable in the run
        _check_sigma(_named(self), self.sigma, self.value)

    def crossing(self, exp, traj):
        y, dy = column(exp.model, traj, self.column)
        return event_time(traj.t, y, dy, self.level)

    def predict(self, exp, traj, values=None):
        return self.crossing(exp, traj)[0][None]

    def residuals(self, exp, traj, values=None):
        return (self.predict(exp, traj) - self.value) / self.sigma


@dataclasses.dataclass(frozen=True, eq=False)
class PointValue:
    """Column `column` at time `time` (s); data `value` +- sigma in the column's unit
    (SI: m, m/s, rad, rad/s, degC; `io.traces.trace_unit`)."""

    experiment: str
    column: str
    time: float
    value: float
    sigma: float
    label: str = ""

    kind = "point"

    def __post_init__(self):
        _label_unlabelled(self)
        _finite_numbers(self, ("time", "value", "sigma"))

    def sample_times(self):
        """The one model time read (s)."""
        return [self.time]

    def unit(self, exp: Experiment) -> str:
        """The unit of the value and sigma: the column's ("m", "rad", "degC")."""
        return column_unit(exp.model, self.column)

    def validate(self, exp: Experiment) -> None:
        column(exp.model, _empty(exp.model), self.column)
        _check_times(_named(self), [self.time], exp.t_end)
        _check_sigma(_named(self), self.sigma, self.value)

    def predict(self, exp, traj, values=None):
        y, _ = column(exp.model, traj, self.column)
        return linear_read([self.time], exp, traj)(y)

    def residuals(self, exp, traj, values=None):
        return (self.predict(exp, traj) - self.value) / self.sigma


def event_time(t, y, dy, level):
    """(time, found) of the first upward crossing of `level` by y (first_crossing);
    where never reached, a surrogate t_end (1 + |level - max y| / |level|) >= t_end that
    keeps decreasing as the peak nears the level, so a fit is pulled towards reaching
    it. Called inside the fit's compiled programs (the report reads the residual
    table), so it is not jitted on its own."""
    t_cross, found = first_crossing(t, y, dy, level)
    scale = jnp.maximum(jnp.abs(level), 1e-12)
    # |.|: a run that starts above the level (its peak above it too) never crosses it
    # upwards, and (level - max y) made the surrogate less than t_end, negative when
    # the level is below 0 (-0.279 s until 2026-12-25), reported as a time
    surrogate = t[-1] * (1 + jnp.abs(level - jnp.max(y)) / scale)
    return jnp.where(found, t_cross, surrogate), found


MEASUREMENT_TYPES = {"trace": TraceMeasurement, "event": EventTime, "point": PointValue}


def _empty(model) -> Trajectory:
    """A one-sample stand-in trajectory, to validate column names without simulating."""
    n, n_T = len(model.columns()["q"]), len(model.columns()["T"])
    z = np.zeros((1, n))
    return Trajectory(np.zeros(1), z, z, np.zeros((1, n_T)), {}, True, {}, 0.0)


def data_values(meas) -> np.ndarray:
    """The measured values of a measurement, (K,)."""
    if isinstance(meas, TraceMeasurement):
        return np.asarray(meas.values, dtype=float)
    return np.array([meas.value], dtype=float)


def data_sigma(meas) -> np.ndarray:
    """The standard deviations of a measurement, (K,)."""
    if isinstance(meas, TraceMeasurement):
        return np.asarray(meas.sigma, dtype=float)
    return np.array([meas.sigma], dtype=float)
