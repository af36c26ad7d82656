"""The result of a simulation and the metrics derived from it.

Data flows one way: params -> model -> integrator -> Trajectory -> metrics. Every metric
is a pure, differentiable function of the trajectory.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Trajectory:
    """Saved samples of one simulation (add a leading batch axis under vmap).

    t:       (N+1,) times in s, from 0 to t_end.
    q, v:    (N+1, n_q) coordinates and rates (m, m/s for crawl; rad, rad/s for lift;
             planar: x_i, z_i in m and theta_i in rad, their rates in m/s, rad/s).
    T:       (N+1, n_T) element temperatures in degC (n_T = 0 with instant activation).
    signals: name -> (N+1, k) switching signals and activations in [0, 1]
             (crawl: magnets, heat_E, heat_C, a_E, a_C; lift: heater, magnet, a_L;
             planar: the crawl's and heat_L, a_L).
    ok:      () bool, True when the run is trustworthy: every check passed.
    checks:  name -> () bool, True when passed: "finite" (no state non-finite or beyond
             DIVERGED_LIMIT), "params" (every parameter in its allowed range, for
             values traced inside jit), with an error estimate "estimate" (err_est
             within DIVERGED_LIMIT), and the model's physical-envelope and step checks
             (`Model.envelope`; `protocol.run_check_notes` says what each means).
    h:       () the step used, s.
    err_est: () estimated error of the saved coordinates q (m for the crawl's
             positions, rad for the lift's angle; the max over the coordinates and the
             saved samples, every second one when the save interval is odd; for a model
             with `Model.estimate_every_step`, the planar body, over every step of the
             run at twice the step, whatever the save interval), by step doubling
             (`simulate(..., estimate_error=True)`, docs/model.md "Numerics"); NaN
             when not estimated.
    monitored: the model's fold over every state of the run (`Model.monitor_start`,
             `Model.monitor_step`), a pytree; None for a model that folds nothing, and
             for a trajectory not made by the integrator (the model then folds its
             saved samples).
    """

    t: jax.Array
    q: jax.Array
    v: jax.Array
    T: jax.Array
    signals: dict
    ok: jax.Array
    checks: dict = dataclasses.field(default_factory=dict)
    h: jax.Array = 0.0
    err_est: jax.Array = math.nan
    monitored: Any = None


def _a_trajectory(traj, name: str) -> None:
    """The metrics read a Trajectory: anything else is refused (it was an
    AttributeError: 'numpy.ndarray' object has no attribute 'q', until 2026-12-25)."""
    if not isinstance(traj, Trajectory):
        raise InputError(
            f"{name} reads a Trajectory; traj is a {type(traj).__name__}; allowed:"
            " what caterjax.simulate or simulate_batch returns"
        )


def displacement(traj: Trajectory):
    """Final minus initial value of each coordinate: a crawl's segments, (n,) in m for
    one run, (B, n) for a batch (`simulate_batch`'s, or vmap's)."""
    _a_trajectory(traj, "displacement")
    return traj.q[..., -1, :] - traj.q[..., 0, :]


def mean_speed(traj: Trajectory):
    """`displacement` over the run's duration: a crawl's segments, (n,) in m/s for one
    run, (B, n) for a batch."""
    _a_trajectory(traj, "mean_speed")
    duration = traj.t[..., -1] - traj.t[..., 0]
    return displacement(traj) / duration[..., None]


def _one_angle(traj: Trajectory, name: str) -> None:
    """The angle metrics read the lift's one coordinate phi: refuse any other run, whose
    first coordinate is a position (a crawl's x1, a planar body's x1 in m)."""
    _a_trajectory(traj, name)
    coordinates = traj.q.shape[-1]
    if coordinates != 1:
        raise InputError(
            f"{name} reads a lift's angle phi, a trajectory of one coordinate; this one"
            f" has {coordinates} (a crawl's positions or a planar body's x, z, theta);"
            " allowed: a lift's trajectory (for the planar body: model.metrics(params,"
            " traj), its peak_angle_i and t_roll)"
        )


def peak_angle(traj: Trajectory):
    """Largest angle reached, rad (lift): () for one run, (B,) for a batch."""
    _one_angle(traj, "peak_angle")
    return jnp.max(traj.q[..., 0], axis=-1)


@jax.jit
def first_crossing(t, y, dy, level):
    """First upward crossing of `level` by a sampled smooth signal.

    t, y, dy: (N+1,) sample times (s), values and time derivatives. Between the two
    bracketing samples the signal is the cubic Hermite interpolant of (y, dy), whose
    root is refined by Newton from the linear estimate, so the error is O(dt^4) and
    the result is differentiable in everything that y depends on.
    Returns (time, found): time is +inf where the level is never reached. Jitted: one
    compiled program where a report calls it outside a compiled run, not one per op.
    """
    below = y[:-1] < level
    above = y[1:] >= level
    crossing = below & above
    found = jnp.any(crossing)
    k = jnp.argmax(crossing)
    h = t[k + 1] - t[k]
    y0, y1 = y[k], y[k + 1]
    m0, m1 = dy[k] * h, dy[k + 1] * h
    span = jnp.where(found, y1 - y0, 1.0)
    s = jnp.clip((level - y0) / span, 0.0, 1.0)

    def hermite(s):
        s2, s3 = s * s, s * s * s
        value = (
            (2 * s3 - 3 * s2 + 1) * y0
            + (s3 - 2 * s2 + s) * m0
            + (-2 * s3 + 3 * s2) * y1
            + (s3 - s2) * m1
        )
        slope = (6 * s2 - 6 * s) * y0 + (3 * s2 - 4 * s + 1) * m0
        slope = slope + (-6 * s2 + 6 * s) * y1 + (3 * s2 - 2 * s) * m1
        return value - level, slope

    for _ in range(3):
        value, slope = hermite(s)
        safe = jnp.where(found & (slope > 0), slope, 1.0)
        s = jnp.clip(s - jnp.where(found & (slope > 0), value / safe, 0.0), 0.0, 1.0)
    return jnp.where(found, t[k] + s * h, jnp.inf), found


def sample_at(times, t, y, dy=None):
    """A sampled signal read at `times` (M,) s: t (N+1,) increasing sample times (s),
    y (N+1,) values, dy (N+1,) their time derivatives or None.

    Between the bracketing samples, the cubic Hermite interpolant of (y, dy), error
    O(h^4); without dy, of (y, the samples' own slopes: central differences, one-sided
    at the ends), error O(h^3) (O(h^2) in the first and last intervals).
    Continuously differentiable in `times` (linear interpolation's slope jumps at every
    sample, so a fitted time offset's loss had a kink at every step: its fits crept
    for hundreds of iterations). Before t[0] and after t[-1] it holds the end value."""
    times = jnp.asarray(times)
    if dy is None:
        dt = jnp.diff(t)
        slope = jnp.diff(y) / dt
        central = (y[2:] - y[:-2]) / (t[2:] - t[:-2])
        dy = jnp.concatenate([slope[:1], central, slope[-1:]])
    k = jnp.clip(jnp.searchsorted(t, times, side="right") - 1, 0, t.shape[0] - 2)
    h = t[k + 1] - t[k]
    # not clipped: a clip's derivative at a sample time (s = 0 exactly, as a trace on
    # the step grid has) is halved; outside the samples `where` holds the ends
    s = (times - t[k]) / h
    s2, s3 = s * s, s * s * s
    inside = (
        (2 * s3 - 3 * s2 + 1) * y[k]
        + (s3 - 2 * s2 + s) * h * dy[k]
        + (-2 * s3 + 3 * s2) * y[k + 1]
        + (s3 - s2) * h * dy[k + 1]
    )
    return jnp.where(times < t[0], y[0], jnp.where(times > t[-1], y[-1], inside))


@dataclasses.dataclass(frozen=True, eq=False)
class LinearRead:
    """Linear interpolation of signals sampled on a fixed grid, read at fixed times:
    the interval and weight of each time found once on the host (`on_grid`), so that
    a read inside a compiled program (`__call__`) is a gather and a multiply-add per
    time, not a search of the grid on every call (and jnp.interp's search and
    divisions again under forward mode).

    index:  (K,) int32, the first sample of each time's interval (0 before the grid,
            its last sample N after it);
    weight: (K,) the fraction of the interval before the time (0 outside the grid),
            in the grid's float.

    The same interval, weight and y[i] + w (y[i+1] - y[i]) as jnp.interp(times, grid,
    y), so the same values (a time at the grid's last sample is read in the last
    interval at weight 1, as jnp.interp reads it); the ends held outside the grid."""

    index: np.ndarray
    weight: np.ndarray

    @classmethod
    def on_grid(cls, times, grid) -> LinearRead:
        """The read at `times` (K,) s of signals sampled at `grid` (N+1,) s, increasing
        (numpy, on the host; the grid's float)."""
        grid = np.asarray(grid)
        times = np.asarray(times, dtype=grid.dtype)
        last = grid.shape[0] - 1
        upper = np.clip(np.searchsorted(grid, times, side="right"), 1, last)
        lower = upper - 1
        width = grid[upper] - grid[lower]
        # jnp.interp's guard: an interval narrower than this is read at its start
        tiny = width <= np.spacing(np.finfo(grid.dtype).eps)
        weight = (times - grid[lower]) / np.where(tiny, 1.0, width)
        weight = np.where(tiny, 0.0, weight)
        before, after = times < grid[0], times > grid[-1]
        index = np.where(after, last, np.where(before, 0, lower)).astype(np.int32)
        weight = np.where(before | after, 0.0, weight).astype(grid.dtype)
        return cls(index, weight)

    def __call__(self, y):
        """y (N+1,) sampled on the grid -> (K,) at the times."""
        # each sample beside the step to the next (0 after the last), gathered as
        # pairs: one gather, not two (1e6 times, 6 rows under vmap, 3 tangents:
        # 0.6-1.5 s against 1.6-5.2 s for two, a noisy machine, 2026-12-25)
        step = jnp.concatenate([y[1:] - y[:-1], jnp.zeros_like(y[:1])])
        pairs = jnp.stack([y, step], axis=-1).at[self.index]
        pairs = pairs.get(mode="promise_in_bounds", indices_are_sorted=False)
        return pairs[:, 0] + self.weight * pairs[:, 1]


def check_angle_level(field: str, level, degrees: str, where: str = "") -> None:
    """InputError for a concrete angle level (rad) beyond a full turn, |level| > 2 pi:
    a value in degrees (90 for 90 deg), which a run never crosses, so the time came
    out +inf, or a fit's event never reached. `degrees` says how to give degrees;
    `where` (e.g. "t90: ") opens the message, before the field (inside |...| it
    garbled the bound: "|EventTime of 'l', column 'phi': level| <= 2 pi")."""
    if isinstance(level, jax.core.Tracer) or jnp.ndim(level) != 0:
        return
    if abs(float(level)) > 2 * math.pi:
        raise InputError(
            f"{where}{field} = {float(level)!r} rad is more than a full turn (2 pi ="
            f" 6.283 rad): an angle is in rad here; allowed: |{field}| <= 2 pi, or"
            f" {degrees}"
        )


def _finite_number(x) -> bool:
    """x is one real, finite number (Python, numpy or a concrete JAX 0-d array)."""
    kind = getattr(np.asarray(x) if not isinstance(x, (str, bytes)) else x, "dtype", None)
    ok = kind is not None and kind.kind in "iuf" and np.ndim(x) == 0
    return ok and math.isfinite(float(x))


def time_to_angle(traj: Trajectory, theta=math.pi / 2):
    """First time (s) the angle crosses theta (rad) upwards; (+inf, False) if never.

    Returns (time, found), each () for one run, (B,) for a batched Trajectory
    (`simulate_batch`'s, or vmap's: t of shape (B, N+1)). A lift's trajectory only.
    A theta beyond a full turn (|theta| > 2 pi, such as 90 meant as degrees) is refused.
    """
    _one_angle(traj, "time_to_angle")
    if not isinstance(theta, jax.core.Tracer) and not _finite_number(theta):
        # "1.5" and None failed inside the jitted crossing, NaN gave (inf, False)
        raise InputError(
            f"theta = {theta!r} is not allowed: a finite number (rad), e.g. math.pi / 2"
        )
    # until 2026-12-25 time_to_angle(traj, 90) returned (inf, False)
    check_angle_level("theta", theta, f"theta = math.radians({theta!r}) for degrees")
    if jnp.ndim(traj.t) == 2:  # one run per design
        crossing = jax.vmap(first_crossing, in_axes=(0, 0, 0, None))
        return crossing(traj.t, traj.q[..., 0], traj.v[..., 0], theta)
    return first_crossing(traj.t, traj.q[:, 0], traj.v[:, 0], theta)


# A saved state beyond this, in SI units (|x|, |v|, |phi|, |omega|, |T|), has diverged.
DIVERGED_LIMIT = 1e6


def bounded(traj: Trajectory):
    """() bool: every saved state finite and within DIVERGED_LIMIT."""
    return bounded_states(traj.q, traj.v, traj.T)


def bounded_states(*arrays, axis=None):
    """All entries finite and within DIVERGED_LIMIT (over `axis`, default all)."""
    ok = [jnp.all(jnp.abs(a) < DIVERGED_LIMIT, axis=axis) for a in arrays]
    return functools.reduce(jnp.logical_and, ok)


def integral(y, t):
    """Trapezoidal integral over the samples (axis 0) of y (N+1, ...), t (N+1,) in s.

    Written as the trapezoid's weights (one per sample) contracted with y, not as
    jnp.trapezoid's sum over y[1:] + y[:-1]: in a sweep the metrics run per design under
    vmap on samples laid out (N+1, ..., designs), where those two slices cost as much as
    the rest of the metrics. Measured (2026-12-24, 20,000 designs of the 6 s crawl,
    exact_flow, float32, 5 ms samples, 2 devices, timed in turn, median of 5): the
    integral of |v| over the samples 1.38x the run without it, 1.09x with the weights.
    """
    dt = jnp.diff(t)
    weights = (jnp.pad(dt, (1, 0)) + jnp.pad(dt, (0, 1))) / 2
    return jnp.tensordot(weights, y, axes=(0, 0))
