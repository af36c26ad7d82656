"""Checks of a run before anything is traced (InputError naming the field): its
horizon, step and save interval, at most MAX_STEPS steps, and at most MAX_SAVED_BYTES
for the saved trajectory (states and observed signals, all designs of a batch) in
memory."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError, require_finite
from ..models.protocol import Model
from ..models.state import State

MAX_STEPS = 10**8  # steps per run (a million-step run takes seconds to minutes)
MAX_SAVED_BYTES = 4 * 10**9  # the saved trajectory in memory, bytes (4 GB)


def saved_samples(t_end: float, dt: float, save_every: int) -> int:
    """Saved samples after the initial state: the smallest N with t_end / (N save_every)
    <= dt (checked sizes only: see check_run)."""
    return math.ceil(t_end / (dt * save_every) * (1 - 1e-12))


def save_times(t_end: float, n_saves: int, dtype=np.float64) -> np.ndarray:
    """The saved sample times (n_saves + 1,) s of a run to t_end (s) saving n_saves
    samples after the initial state, in `dtype` (the run's float), computed on the
    host: bitwise the `Trajectory.t` that `simulate` makes (`integrate._integrate`:
    (k / n_saves) t_end), so that a read at fixed times can find its intervals and
    weights before tracing (`models.trajectory.LinearRead`)."""
    k = np.arange(n_saves + 1)
    dtype = np.dtype(dtype)
    if dtype == np.float64:
        # XLA evaluates the program's (k / n) t_end in float64 as k ((1 / n) t_end):
        # a division by a constant becomes a product, and the two scalar factors are
        # multiplied first (tests/test_measurements.py checks the bits against runs)
        return k * ((1.0 / n_saves) * t_end)
    # in float32 the fractions are rounded to it before the product (a conversion
    # between them, which XLA does not reassociate)
    return (k / n_saves).astype(dtype) * dtype.type(t_end)


def _gb(n_bytes: float) -> str:
    return f"{n_bytes / 1e9:.3g} GB"


def check_run(
    t_end,
    dt,
    save_every,
    bytes_per_sample: int = 0,
    where: str = "",
    step: str | None = None,
    horizon: str | None = None,
    remedy: str | None = None,
) -> tuple[float, float, int]:
    """Check a run's horizon, step and save interval; return them as (float, float, int).

    Refuses a run of more than MAX_STEPS steps and, given the bytes of one saved sample
    (`bytes_per_sample`, all designs), one whose saved trajectory exceeds MAX_SAVED_BYTES.
    Messages name t_end and dt after `where`, the table they are in ("sweep."), dt as
    `step` where given (a step derived from the one written: "experiment[0].dt / 2") and
    t_end as `horizon` where given: what the user wrote, a command's option ("--t-end",
    "--dt") where the value came from one. `remedy`, where given, is what a run of too
    many steps or too large a trajectory is told to change (a command's "a larger --dt
    or a shorter --t-end"; default: in the library's names)."""
    t, d = horizon or f"{where}t_end", step or f"{where}dt"
    t_end = require_finite(t, t_end)
    dt = require_finite(d, dt)
    if t_end <= 0:
        raise InputError(f"{t} = {t_end!r} s is not allowed: it must be > 0")
    if dt <= 0:
        raise InputError(f"{d} = {dt!r} s is not allowed: it must be > 0")
    if dt > t_end:
        raise InputError(f"{d} = {dt!r} s is not allowed: it must be <= {t} = {t_end} s")
    if isinstance(save_every, bool) or int(save_every) != save_every or save_every < 1:
        raise InputError(
            f"save_every = {save_every!r} is not allowed: it must be an integer >= 1"
        )
    save_every = int(save_every)
    # a float: never an overflow, inf at worst
    check_steps(
        t_end / dt,
        f"{t} = {t_end!r} s with {d} = {dt!r} s",
        remedy or "a larger dt or a shorter t_end",
    )
    need = (saved_samples(t_end, dt, save_every) + 1) * bytes_per_sample
    if need > MAX_SAVED_BYTES:
        raise InputError(
            f"{t} = {t_end!r} s with {d} = {dt!r} s (saving every {save_every} steps)"
            f" would need {_gb(need)} for the saved trajectory; allowed: at most"
            f" {_gb(MAX_SAVED_BYTES)}"
            f" ({remedy or 'a larger dt or save interval, a shorter t_end, fewer designs'})"
        )
    return t_end, dt, save_every


def check_steps(steps: float, what: str, remedy: str) -> None:
    """InputError unless a run's step count (a float) is at most MAX_STEPS; the message
    says `what` would need them and gives the `remedy`."""
    if not steps <= MAX_STEPS:
        shown = f"{steps:.3g}" if math.isfinite(steps) else "more than 1e+308"
        raise InputError(
            f"{what} would need {shown} steps; allowed: at most {MAX_STEPS:.0e} steps"
            f" per run ({remedy})"
        )


def sample_bytes(model, params, initial: State | None = None, dtype=None, n_designs=1):
    """Bytes of one saved sample of a run: the states and observed signals, for
    `n_designs` designs (shapes only: nothing is computed; works inside jit)."""
    dtype = jnp.dtype(dtype or jnp.result_type(float))
    if initial is None:
        initial = jax.eval_shape(lambda p: model.initial_state(p, dtype), params)
    signals = jax.eval_shape(lambda s, p: model.observe(0.0, s, p), initial, params)
    rows = [a.shape[0] if a.ndim else 1 for a in jax.tree.leaves((initial, signals))]
    return sum(rows) * n_designs * dtype.itemsize


def _number(value) -> float | None:
    """value as a float where it is one (a Python, numpy or concrete JAX number)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def check_model(model, where: str = "") -> None:
    """InputError unless `model` is a model instance (`where` prefixes the message,
    e.g. "experiment 'proto': ")."""
    if not isinstance(model, Model):  # a class, a name or the params: AttributeErrors
        given = f"a {type(model).__name__}"
        if isinstance(model, type):
            given = f"the class {model.__name__}"
        elif isinstance(model, str):
            given = f"the name {model!r}"
        raise InputError(
            f"{where}model is {given}; allowed: a model instance such as"
            " caterjax.CrawlModel() (by name: caterjax.models.get(name)(), or"
            " caterjax.models.build(name))"
        )


def default_step(model, t_end) -> float:
    """The largest step (s) of a run of `model` to t_end (s) given no dt: the model's
    default, or t_end / 2 where the run is shorter than that: two steps, the fewest
    whose error step doubling estimates (one step's err_est is NaN). Until 2026-12-25
    the command line refused such a run, blaming the default step (a programme played
    once at t_phase = 1e-7 lasts 1.4e-6 s), while `simulate` ran it in one step."""
    given = _number(t_end)
    if given is not None and 0 < given < model.default_dt:
        return given / 2
    return model.default_dt


def check_call(model, params, t_end, dt, save_every):
    """Checks shared by simulate, simulate_batch and simulate_batch_to_tol; returns
    (t_end, dt, save_every)."""
    for name, value in (("t_end", t_end), ("dt", dt), ("save_every", save_every)):
        if isinstance(value, jax.core.Tracer):
            raise InputError(
                f"{name} is traced (an argument of a jitted or differentiated function);"
                f" allowed: a Python number: {name} fixes the number of steps, so it is"
                " static (jax.jit(..., static_argnums=...) or a closure)"
            )
    check_model(model)
    if dt is None:
        dt = default_step(model, t_end)
    t_end, dt, save_every = check_run(t_end, dt, save_every)
    if not isinstance(params, model.params_type):
        raise InputError(
            f"params is a {type(params).__name__}; allowed: {model.params_type.__name__}"
            f" for the {model.name} model"
        )
    return t_end, dt, save_every


def check_initial(model, params, initial, dtype) -> State:
    """`initial` as a State of `dtype` with the shapes of model.initial_state, finite
    where it is concrete (InputError naming the field otherwise)."""
    if not isinstance(initial, State):
        raise InputError(
            f"initial is a {type(initial).__name__}; allowed: a caterjax.State (q, v, T),"
            " e.g. model.initial_state(params, dtype) changed"
        )
    want = jax.eval_shape(lambda p: model.initial_state(p, dtype), params)
    out = []
    for field, given, ref in zip(State._fields, initial, want, strict=True):
        if jnp.shape(given) != ref.shape:
            raise InputError(
                f"initial.{field} has shape {jnp.shape(given)}; allowed: {ref.shape} for"
                f" this model ({model.name}, {model.n_segments} segment(s))"
            )
        if not isinstance(given, jax.core.Tracer) and not bool(
            jnp.all(jnp.isfinite(jnp.asarray(given)))
        ):
            raise InputError(f"initial.{field} is not allowed: it must be finite")
        out.append(jnp.asarray(given, dtype))
    return State(*out)
