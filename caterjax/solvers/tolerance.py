"""A tolerance every design meets: step-doubling estimates and re-runs of only the
designs above it (docs/model.md "Numerics", README "Numerics").

`refine_to_tol` is the loop, over any run(dt, rows, coarse); `simulate_batch_to_tol` applies
it to `simulate_batch`, and the sweep (design.sweep) to its chunks. A design whose
estimate exceeds tol is re-run at dt / 2^L, L the halvings an estimate of the scheme's
order asks for (`next_level`), at most MAX_REFINEMENTS; one re-run a single level on
compares its samples with its last run's instead of running at twice its step again
(when all designs of its re-run are such).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ..errors import InputError, require_finite
from ..models.trajectory import Trajectory
from .integrate import design_count, simulate_batch
from .run_limits import check_call, check_steps
from .schemes import DEFAULT_SCHEME, check_scheme

MAX_REFINEMENTS = 4  # halvings of the step a tolerance may ask for (dt / 16 at most)
# Designs per device a refinement runs at least (padded; at most the first run's): a
# smaller run costs mostly its steps' fixed overhead, so padding it costs less than
# compiling another size. Measured (2026-12-23, 2 devices, the 6 s crawl with the
# estimate at 1e-3 s / 16, ARS(2,2,2), float64): 8 designs 0.42 s, 64 0.83 s, 128 1.42
# s, 256 2.49 s, where compiling one more size takes about 2 s.
SMALLEST_RUN = 64


def check_tol(field: str, tol) -> float | None:
    """A tolerance (None: none) as a float; InputError unless finite and > 0."""
    if tol is None:
        return None
    tol = require_finite(field, tol)
    if tol <= 0:
        raise InputError(f"{field} = {tol!r} is not allowed: it must be > 0")
    return tol


def next_level(level, err, tol: float, order: int, max_refinements: int):
    """The refinement level (halvings of the first step) at which each design, whose
    error estimate at `level` is err, is expected to meet tol: err / 2^(order k) <= tol
    after k more halvings (the estimate scales as h^order), at least one more and at
    most max_refinements. A non-finite estimate goes one level further. Arrays of
    shape (n,)."""
    err = np.asarray(err, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        more = np.ceil(np.log2(np.maximum(err / tol, 1.0)) / order)
    more = np.where(np.isfinite(more), np.maximum(more, 1), 1)
    return np.minimum(np.asarray(level) + more, max_refinements).astype(int)


def padded_rows(k: int, multiple: int, cap: int) -> int:
    """Rows a re-run of k designs is padded to: the smallest 2^j or 3 * 2^(j-1) times
    `multiple` that holds k (two sizes per octave, so at most a third of a run is
    padding and few shapes compile), at most max(cap, k)."""
    units = -(-k // multiple)
    size = 1 << max(units - 1, 0).bit_length()  # the power of two >= units
    if size >= 4 and 3 * size // 4 >= units:
        size = 3 * size // 4
    return min(multiple * size, max(cap, k))


def refine_to_tol(
    run,
    n: int,
    dt: float,
    tol: float | None,
    *,
    order: int = DEFAULT_SCHEME.order,
    multiple: int = 1,
    first: int | None = None,
    max_refinements: int = MAX_REFINEMENTS,
):
    """Re-run, at smaller steps, only the designs whose error estimate exceeds tol.

    run(dt, rows, coarse) -> (result, err_est, h, samples): `rows` an int array of
    design indices (padded by `padded_rows`, repeating the last, so few shapes
    compile); result a pytree of numpy arrays with a leading axis len(rows), err_est
    and h (s) numpy (len(rows),), samples None or numpy (len(rows), ...): the saved
    coordinates its estimate compares, at sample times that every level shares.
    coarse is None (the run estimates its error with its own run at twice the step) or
    the samples of these rows' last run, made at twice the step: the run compares
    with them instead and need not run at twice its step again (`simulate_batch`'s
    coarse).

    Designs 0..n-1 run at dt first (padded to `first` rows, default n). A design above
    tol is re-run at dt / 2^L, L its `next_level` (the level at which an estimate that
    scales as h^order would meet tol, so a design far above it skips the levels in
    between), the designs of the lowest pending level together (padded to at least
    SMALLEST_RUN per `multiple`, the device count). When all of them are
    one level beyond their last run (always so at the first refinement), they are given
    its samples as coarse (the refinements then cost 2/3 as much: 1.12-1.14x on a whole
    tolerance run, docs/model.md 8.5). One still above tol goes on from its new
    estimate, up to L = max_refinements. Returns (result, err_est, h, met) for the n
    designs, met = err_est <= tol (all True without tol).
    """
    first = first or n
    rows = np.minimum(np.arange(first), n - 1)
    result, err, h, samples = run(dt, rows, None)
    result = jax.tree.map(lambda a: a[:n], result)
    err, h = err[:n], h[:n]
    samples = None if samples is None else samples[:n]
    met = np.ones(n, bool) if tol is None else err <= tol
    level = np.zeros(n, int)
    while tol is not None:
        pending = ~met & (level < max_refinements)
        if not pending.any():
            break
        target = next_level(level, err, tol, order, max_refinements)
        now = target[pending].min()
        bad = np.flatnonzero(pending & (target == now))
        size = max(
            padded_rows(bad.size, multiple, first), min(first, SMALLEST_RUN * multiple)
        )
        padded = np.concatenate([bad, np.repeat(bad[-1:], size - bad.size)])
        # one run per level, in one form (given its last run's samples or not): two runs
        # per level, one per form, had made a small sweep's compiling cost more than
        # the reuse saves
        given = samples is not None and np.all(level[bad] == now - 1)
        r, e, hh, s = run(dt / 2**now, padded, samples[padded] if given else None)
        k = bad.size
        result = jax.tree.map(lambda a, b, bad=bad, k=k: _put(a, bad, b[:k]), result, r)
        err, h = _put(err, bad, e[:k]), _put(h, bad, hh[:k])
        samples = None if samples is None or s is None else _put(samples, bad, s[:k])
        level[bad] = now
        met = err <= tol
    return result, err, h, met


def _put(a, rows, values):
    a = np.array(a, copy=True)
    a[rows] = values
    return a


def split_over(devices):
    """x -> x placed with its leading (design) axis split evenly over `devices` (a
    non-empty sequence of JAX devices; None: x unchanged). jit then runs a batched
    simulation as one program partitioned over them, as the sweep does."""
    if devices is None:
        return lambda x: x
    given = devices
    # a str is iterable (its letters) and one Device or an int is not: each is refused
    # as given, not as a TypeError or a list of letters
    iterable = not isinstance(given, str) and hasattr(given, "__iter__")
    devices = list(given) if iterable else []
    if not devices or not all(isinstance(d, jax.Device) for d in devices):
        raise InputError(
            f"devices = {given!r} is not allowed: give a non-empty list of JAX devices"
            " (e.g. jax.local_devices(), or [device] for one)"
        )
    mesh = Mesh(np.array(devices), ("d",))
    return lambda x: jax.device_put(x, NamedSharding(mesh, PartitionSpec("d")))


def simulate_batch_to_tol(
    model,
    params,
    t_end: float,
    dt: float | None = None,
    *,
    tol: float,
    save_every: int = 1,
    dtype=None,
    scheme=None,
    max_refinements: int = MAX_REFINEMENTS,
    devices=None,
) -> Trajectory:
    """`simulate_batch` with every design's error estimate within `tol` where possible.

    All designs run at dt with the error estimate; those above tol are re-run (only
    they) at dt / 2^L, L the halvings their estimate asks for (`refine_to_tol`), at
    most max_refinements, each step split into 2^L (simulate_batch's `substeps`) so the
    saved samples keep their times. Returns the batched
    Trajectory (numpy arrays) with per-design `h` (the step used) and `err_est`, and
    checks["tol"] (the estimate met tol), which enters `ok`. Not jit-able (it looks at
    the estimates). The first run compiles once; the refinements run one program for
    every level (simulate_batch's `substeps`), compiled once for each padded size and
    for whether it is given its last run's samples.

    devices: JAX devices to split every run's designs over (`split_over`), e.g.
    jax.local_devices(); on a CPU, XLA_FLAGS=--xla_force_host_platform_device_count=N
    gives N (README "Speed": one per core about 1.5x one). Runs are padded to a
    multiple of their number. Default: JAX's default device.
    """
    tol = check_tol("tol", tol)
    t_end, dt, save_every = check_call(model, params, t_end, dt, save_every)
    # by name too, as simulate_batch takes it ("exact_flow" had no .order)
    scheme = check_scheme(model, scheme)
    n = design_count(params)
    if (
        isinstance(max_refinements, bool)
        or not float(max_refinements).is_integer()
        or max_refinements < 0
    ):
        raise InputError(
            f"max_refinements = {max_refinements!r} is not allowed: an integer >= 0"
        )
    check_steps(
        t_end / dt * 2.0**max_refinements,
        f"max_refinements = {max_refinements!r} (dt / 2^{max_refinements}) with t_end ="
        f" {t_end!r} s and dt = {dt!r} s",
        "fewer refinements, a larger dt or a shorter t_end",
    )
    varied = {k: np.asarray(v) for k, v in params.as_dict().items() if np.ndim(v)}
    place = split_over(devices)
    multiple = len(devices) if devices else 1

    def run(step, rows, coarse):
        level = round(math.log2(dt / step))
        p = params.replace(**{k: place(v[rows]) for k, v in varied.items()})
        traj = simulate_batch(
            model,
            p,
            t_end,
            dt,
            save_every=save_every,
            dtype=dtype,
            scheme=scheme,
            estimate_error=True,
            coarse=None if coarse is None else place(coarse),
            substeps=2**level if level else None,
        )
        traj = jax.tree.map(np.asarray, traj)
        # a model whose estimate compares every step cannot reuse a run's samples
        reusable = None if model.estimate_every_step else traj.q
        return traj, traj.err_est, traj.h, reusable

    order = scheme.order
    traj, err, h, met = refine_to_tol(
        run,
        n,
        dt,
        tol,
        order=order,
        multiple=multiple,
        first=-(-n // multiple) * multiple,
        max_refinements=max_refinements,
    )
    checks = {**traj.checks, "tol": met}
    return dataclasses.replace(
        traj, err_est=err, h=h, checks=checks, ok=np.asarray(traj.ok) & met
    )
