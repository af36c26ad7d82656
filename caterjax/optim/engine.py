"""The optimiser loop shared by fitting and design optimisation.

Least squares, 1/2 |r(z, aux)|^2 over unconstrained z (`minimize`), runs
Levenberg–Marquardt by default (`levenberg_marquardt`, on the residuals and their
forward-mode Jacobian); L-BFGS and Adam (optax) remain selectable and are the only
choices for a scalar loss (`minimize_loss`, design optimisation). For them the
gradient J^T r of a least-squares loss comes from forward-mode sensitivities (jacfwd of
the residual vector: few parameters), wired in through a custom VJP. All starts run vmapped
in one compiled program (for L-BFGS and Adam the loop too, a chunk of iterations per
call; Levenberg-Marquardt steps on the host around its program), so progress is shown
between chunks; a start that goes non-finite is frozen and reported, never allowed to
poison the others.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..errors import InputError
from . import levenberg_marquardt
from .bounds import Transform
from .levenberg_marquardt import value_and_jacobian


def least_squares_loss(residual_fn):
    """loss(z, aux) = 1/2 |r(z, aux)|^2, its z-gradient J^T r from forward mode.

    aux carries per-start constants (for example a profiled parameter's fixed value);
    it is not differentiated.
    """

    @jax.custom_vjp
    def loss(z, aux):
        r = residual_fn(z, aux)
        return 0.5 * jnp.sum(r * r)

    def fwd(z, aux):
        r, J = value_and_jacobian(lambda x: residual_fn(x, aux), z)
        return 0.5 * jnp.sum(r * r), (J, r, aux)

    def bwd(res, g):
        J, r, aux = res
        return (g * (J.T @ r), jnp.zeros_like(aux))

    loss.defvjp(fwd, bwd)
    return loss


# recipe and spec fields that set the optimiser (Settings below)
OPTIMIZER_KEYS = (
    "optimizer",
    "learning_rate",
    "starts",
    "seed",
    "max_iter",
    "gtol",
    "ftol",
)


@dataclasses.dataclass(frozen=True)
class Settings:
    """Optimiser settings (recipe section [fit])."""

    optimizer: str = "lm"  # Levenberg-Marquardt; or "lbfgs", "adam"
    learning_rate: float = 0.05  # Adam only, in z units
    starts: int = 4
    seed: int = 0
    max_iter: int = 200
    chunk: int = 10  # iterations between progress reports (L-BFGS, Adam: per call)
    gtol: float = 1e-6  # stop when |grad loss| in z < gtol
    # ... or when the loss changed by <= ftol (relative): per step for "lm" (taken or
    # not, actual and predicted: MINPACK's test), over a chunk for the others
    ftol: float = 1e-10
    progress: Callable | None = None  # called with an `Iteration` after each chunk
    profile: bool = True  # profile-likelihood intervals after the fit
    # inference.posterior.PosteriorSettings: the command line's fit samples after the
    # fit with it; identify does not (from Python: inference.posterior.sample)
    posterior: object = None
    screen: int = 0  # fits: screen this many points for the starts (optim.screening)

    def __post_init__(self):
        integers = (
            ("starts", 1),
            ("seed", 0),
            ("max_iter", 1),
            ("chunk", 1),
            ("screen", 0),
        )
        for name, least in integers:
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, np.integer))
                or value < least
            ):
                raise InputError(
                    f"Settings.{name} = {value!r} is not allowed: an integer >= {least}"
                )
        if self.optimizer not in ("lm", "lbfgs", "adam"):
            raise InputError(
                f"Settings.optimizer = {self.optimizer!r} is not allowed: lm, lbfgs or adam"
            )
        # until 2026-12-24 these failed after compiling (progress=True: 'bool' object
        # is not callable) or were taken (learning_rate < 0 climbed the loss)
        for name, rule, ok in (
            ("learning_rate", "> 0", lambda x: x > 0),
            ("gtol", ">= 0", lambda x: x >= 0),
            ("ftol", ">= 0", lambda x: x >= 0),
        ):
            value = getattr(self, name)
            number = None if isinstance(value, (bool, str)) else _float(value)
            if number is None or not math.isfinite(number) or not ok(number):
                raise InputError(
                    f"Settings.{name} = {value!r} is not allowed: a number {rule}"
                )
        if not isinstance(self.profile, (bool, np.bool_)):  # "no" ran the profiles
            raise InputError(
                f"Settings.profile = {self.profile!r} is not allowed: True or False"
            )
        if self.progress not in (None, False) and not callable(self.progress):
            raise InputError(
                f"Settings.progress = {self.progress!r} is not allowed: None or a"
                " function, called with an `Iteration` after each chunk (e.g. print)"
            )


def _float(value) -> float | None:
    """value as a float, or None where it is no number."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


@dataclasses.dataclass(frozen=True)
class StartResult:
    z_init: np.ndarray  # (p,) unconstrained starting values
    z: np.ndarray  # (p,) final unconstrained values
    loss: float
    grad_norm: float
    status: str  # "converged", "max_iter", "abandoned: ..." (LM) or "failed: ..."
    iterations: int  # L-BFGS, Adam: the steps from z_init to z (`minimize_loss`)
    # the lowest finite loss seen after a chunk of iterations, and after how many of the
    # start's `iterations` (L-BFGS and Adam; nan, 0 where none): above it `loss` says
    # the start ended worse than a point it passed, as Adam's steps do when they
    # overshoot
    lowest: float = math.nan
    lowest_at: int = 0


def start_points(transform: Transform, settings: Settings) -> np.ndarray:
    """(S, p) unconstrained starts: the given init first, then seeded random draws.

    Two-sided bounds: uniform between them; one-sided: log-uniform within a factor 4 of
    init; unbounded: init +- 2 |init| (+- 2 for an init of 0). Deterministic for a
    given seed.
    """
    rng = np.random.default_rng(settings.seed)
    z0 = transform.to_unconstrained([f.init for f in transform.free])
    rows = [z0]
    for _ in range(settings.starts - 1):
        z = np.where(
            transform.has_lo & transform.has_hi,
            rng.uniform(-2.5, 2.5, z0.shape),
            np.where(
                transform.has_lo | transform.has_hi,
                z0 + rng.uniform(-math.log(4), math.log(4), z0.shape),
                z0 + rng.uniform(-2, 2, z0.shape),
            ),
        )
        rows.append(z)
    return np.stack(rows)


# the status of a start whose next step would land on the penalty or a non-finite loss
# (`chunk_runner`)
EDGE = "stopped: its next step lands where the loss is not finite (the penalty)"

OPTIMIZERS = ("lm", "lbfgs", "adam")
SCALAR_OPTIMIZERS = ("lbfgs", "adam")  # those that minimise any scalar loss


def make_optimizer(settings: Settings):
    if settings.optimizer == "lm":
        raise InputError(
            'optimizer = "lm" is not allowed here: Levenberg-Marquardt needs a'
            " least-squares residual vector, this is a scalar objective; choose one of"
            f" {', '.join(SCALAR_OPTIMIZERS)}"
        )
    if settings.optimizer == "lbfgs":
        return optax.lbfgs()
    if settings.optimizer == "adam":
        return optax.adam(settings.learning_rate)
    raise InputError(
        f"optimizer = {settings.optimizer!r} is not allowed: choose one of"
        f" {', '.join(OPTIMIZERS)}"
    )


def chunk_runner(loss_with_aux, opt, settings: Settings, penalty=math.inf):
    """A jitted, vmapped function advancing every start by `steps` iterations, at most
    `settings.chunk` (one compiled length; the iterations past `steps` change nothing).
    A frozen start (converged, failed, inactive) sees a flat loss, so that its L-BFGS
    line search, whose loop vmap runs as long as any start's, ends at its first trial:
    on sweeps/optimize_crawl.toml a multiplier pass with one of its four starts active
    ran 30 iterations in 4.8 s, against 21.6 s before (2026-12-23).

    An L-BFGS step whose line search failed and that lands on a loss >= `penalty` from
    one below it (optax then takes its last trial, "an unsafe step") is not taken: the
    start stays where it was and is marked `edge` (returned), frozen for the rest of
    the chunk. Until 2026-12-24 it was taken, and a design optimisation whose optimum
    lies at the edge of the designs whose run is ok (a planar t_roll) ended every start
    there as failed. Where the trials past the edge are not finite (NaN or inf, not the
    penalty), optax takes a step of size 0 instead, and the start is marked `edge` the
    same way: until 2026-12-25 it stayed there, its loss unchanged chunk after chunk,
    and `minimize_loss`'s ftol test called it converged, its gradient far above gtol.

    Adam has no line search and learns where a step landed only at the next
    evaluation: a start whose loss went from below the penalty onto it goes back to the
    point before (its loss and gradient norm kept from that evaluation, no extra one)
    and is marked `edge` the same way. Until 2026-12-25 such a start ended
    as failed on the penalty. An Adam start whose loss is not finite, or on the penalty
    without stepping onto it from below, stops there (`minimize_loss` marks it failed);
    so does an L-BFGS start whose loss at its start is not finite (its loss then reads
    inf, whatever the loss returned; until 2026-12-25 that value, nan or inf).

    The L-BFGS program evaluates the loss only in the zoom line search (two copies of
    it in the program: its interval search and its zoom, both run under vmap); a fresh
    start's value and gradient come from an iteration of its own (`iterate`), not
    counted in `steps`: the loop runs `settings.chunk` + 1 iterations where `fresh`
    (the first chunk, its states from `init`), `settings.chunk` in a later one.

    run(z (S, p), state, frozen (S,), aux (S, k), steps (S,), fresh (a bool, one for
    all starts)) returns z, state, the loss and |grad| at z, edge and taken (S,): the
    steps that moved each start this chunk (an iteration whose step it did not take,
    took and went back from, or that left z as it was is not one)."""
    lbfgs = settings.optimizer == "lbfgs"

    def back(still, now, before):
        """Adam's step onto the penalty (docstring). now, before: a start's (z, loss,
        |grad|, steps taken) where it is and where it took its last step. Returns (onto:
        that step landed on the penalty from below it; `before` where onto, else
        `now`)."""
        onto = ~still & (now[1] >= penalty) & (before[1] < penalty)
        return onto, tuple(jnp.where(onto, b, n) for b, n in zip(before, now, strict=True))

    def iterate(aux, steps, _, carry):
        # taken: the steps that moved each start this chunk (`run`); before: Adam's (z,
        # loss, |grad|, taken) where each start last evaluated below a step it took; ()
        # for L-BFGS, which never steps onto the penalty
        z, state, frozen, edge, taken, ran, before = carry
        active = ran < steps  # ran: the iterations each start ran, L-BFGS's fill not one
        still = frozen | ~active | edge

        def loss(x):
            # a start that stays put sees a flat loss: zero value and gradient (the
            # where on x keeps a non-finite gradient out), so its line search, which
            # vmap runs as long as any start's, accepts its first trial at once
            value = loss_with_aux(jnp.where(still, jax.lax.stop_gradient(x), x), aux)
            return jnp.where(still, 0.0, value)

        fill = jnp.asarray(False)
        if lbfgs:
            # value and gradient at z: the line search's, at the point it accepted.
            # None yet (a fresh state, value inf; or the loss at z is not finite): this
            # iteration fills them in by the line search's own call of the loss, along
            # a zero direction, whose first trial is z itself, accepted at once (from a
            # value of inf any value is a decrease); it takes no step, and of the
            # optimiser's state only the value and gradient change. The program holds
            # one copy of the loss fewer than with optax.value_and_grad_from_state,
            # whose lax.cond vmap turned into an evaluation at every iteration
            # (docs/performance.md, 2026-12-25)
            value = optax.tree_utils.tree_get(state, "value")
            grad = optax.tree_utils.tree_get(state, "grad")
            fill = ~still & ~jnp.isfinite(value)
            value = jnp.where(still, 0.0, value)  # as loss: the state may hold another
            grad = jnp.where(still | fill, 0.0, grad)
            updates, new_state = opt.update(
                grad, state, z, value=value, grad=grad, value_fn=loss
            )
            # a step from below the penalty onto it is not taken; nor is the step of
            # size 0 that optax takes where its line search failed, its last trial's
            # loss not finite and no trial's low enough: z would stay as it is, every
            # later iteration repeating that search (docstring)
            landed = optax.tree_utils.tree_get(new_state, "value")
            error = optax.tree_utils.tree_get(new_state, "decrease_error")
            stepsize = optax.tree_utils.tree_get(new_state, "learning_rate")
            outside = ~fill & jnp.isinf(error) & (stepsize == 0)
            edge = edge | (~still & (value < penalty) & ((landed >= penalty) | outside))
            filled = optax.tree_utils.tree_set(
                state, value=landed, grad=optax.tree_utils.tree_get(new_state, "grad")
            )
            new_state = jax.tree.map(lambda a, b: jnp.where(fill, a, b), filled, new_state)
            updates = jnp.where(fill, 0.0, updates)
            # the loss at z is not finite: a failed start, which stops here, so that the
            # line search of every later iteration need not run all its steps for it
            frozen = frozen | (fill & ~jnp.isfinite(landed))
        else:
            value, grad = jax.value_and_grad(loss)(z)
            onto, now = back(still, (z, value, jnp.linalg.norm(grad), taken), before)
            z, taken = now[0], now[3]
            edge = edge | onto
            # a loss not finite (or on the penalty, not stepped onto from below) is a
            # failed start: it stops where it failed, as L-BFGS's line search, which
            # takes no step from there, does; Adam's momentum would carry it on
            frozen = frozen | (~still & ~onto & ~(value < penalty))
            updates, new_state = opt.update(grad, state, z)
        new_z = optax.apply_updates(z, updates)
        stay = frozen | ~active | edge | ~jnp.all(jnp.isfinite(new_z))
        if not lbfgs:
            before = tuple(jnp.where(stay, b, n) for b, n in zip(before, now, strict=True))
        taken = taken + (~stay & jnp.any(new_z != z))
        z = jnp.where(stay, z, new_z)
        state = jax.tree.map(lambda a, b: jnp.where(stay, a, b), state, new_state)
        ran = ran + ~fill
        return z, state, frozen, edge, taken, ran, before

    def run(z, state, frozen, aux, steps, fresh):
        inf, nan = jnp.asarray(math.inf, z.dtype), jnp.asarray(math.nan, z.dtype)
        taken = jnp.asarray(0)
        before = () if lbfgs else (z, inf, nan, taken)
        carry = (z, state, frozen, jnp.asarray(False), taken, taken, before)
        # L-BFGS: one iteration more where `fresh`, the fill of the starts whose state
        # holds no value; one number for all starts (not vmapped), so that the loop
        # is a while loop whose count it sets, in the same compiled program: in a
        # later chunk the fill's iteration, which evaluated the loss of every start
        # and changed nothing, is not run (docs/performance.md, 2026-12-25)
        (z, state, frozen, edge, taken, _, before) = jax.lax.fori_loop(
            0,
            settings.chunk + (fresh if lbfgs else 0),
            functools.partial(iterate, aux, steps),
            carry,
        )
        if lbfgs:
            # the line search keeps value and gradient at the accepted point: reusing
            # them keeps one copy fewer of the simulation in the compiled program
            value = optax.tree_utils.tree_get(state, "value")
            gnorm = jnp.linalg.norm(optax.tree_utils.tree_get(state, "grad"))
        else:
            value, grad = jax.value_and_grad(loss_with_aux)(z, aux)
            # the chunk's last step landed on the penalty: back to where it was taken
            onto, (z, value, gnorm, taken) = back(
                frozen | edge, (z, value, jnp.linalg.norm(grad), taken), before
            )
            edge = edge | onto
        return z, state, value, gnorm, edge, taken

    def init(z):
        # strongly typed: optax's zoom line search starts its info with Python numbers
        # (weakly typed), `run` returns them strongly typed, and until 2026-12-25 the
        # second chunk compiled `run` once more (docs/performance.md)
        return jax.tree.map(lambda a: jnp.asarray(a, a.dtype), opt.init(z))

    return jax.jit(jax.vmap(run, in_axes=(0, 0, 0, 0, 0, None))), jax.jit(jax.vmap(init))


@functools.lru_cache(maxsize=4)
def compiled_runner(loss_with_aux, settings: Settings, penalty=math.inf):
    """`chunk_runner` for this loss and settings, made once: calls that repeat a search
    with other per-start constants (aux) or from other points reuse its compiled
    programs (design optimisation's multiplier passes)."""
    return chunk_runner(loss_with_aux, make_optimizer(settings), settings, penalty)


@dataclasses.dataclass(frozen=True)
class Iteration:
    """Progress event: every start advanced by one chunk (str() is a one-line report)."""

    label: str
    iteration: int
    best: float  # lowest loss among the starts that have not failed
    running: int  # starts neither converged nor failed
    starts: int
    seconds: float

    def __str__(self) -> str:
        return (
            f"  {self.label}: iter {self.iteration:4d}  best loss {self.best:.6g}"
            f"  running {self.running}/{self.starts}  ({self.seconds:.1f} s)"
        )


def minimize(
    residual_fn,
    z_starts,
    settings: Settings,
    aux=None,
    label="fit",
    batch=None,
    evaluate=None,
):
    """Minimise 1/2 |residual_fn(z, aux)|^2 from each row of z_starts (S, p) with
    `settings.optimizer` ("lm": Levenberg-Marquardt; "lbfgs", "adam": optax on the
    loss).

    aux: (S, k) per-start constants (default none). Returns one StartResult per start;
    a start whose loss becomes non-finite is marked failed and frozen. `batch` and
    `evaluate` (LM only, see `levenberg_marquardt.minimize`): pad the starts to this
    many rows, so that calls with the same residual_fn and different numbers of starts
    share one compiled program; the caller's own program for residuals and Jacobian.
    """
    if settings.optimizer == "lm":
        return levenberg_marquardt.minimize(
            residual_fn, z_starts, settings, aux, label, batch, evaluate
        )
    loss = least_squares_loss(residual_fn)
    return minimize_loss(loss, z_starts, settings, aux, label, perfect=1e-24)


def minimize_loss(
    loss,
    z_starts,
    settings: Settings,
    aux=None,
    label="fit",
    perfect=-math.inf,
    penalty=math.inf,
    active=None,
):
    """The multi-start loop every optimisation uses: minimise a scalar loss(z, aux)
    (differentiable in z, e.g. with a forward-mode custom VJP) from each row of
    z_starts (S, p), all starts vmapped in one compiled program.

    Stopping rules per start, checked every `settings.chunk` iterations: converged when
    |grad| < gtol, the loss changed by <= ftol (relative) over a chunk, or the loss is
    below `perfect`; failed when the loss or z is not finite or the loss >= `penalty`
    (then frozen, never poisoning the others); EDGE when its next L-BFGS or Adam step
    would land on the penalty from below it, or L-BFGS's line search finds no step
    whose loss is both finite and lower enough (`chunk_runner`: it stays at its last
    point, whose loss is finite); "max_iter" when the budget ran out.
    A result's `iterations` are its steps from z_init to z, whenever in a chunk it
    stopped: the iterations that moved it (not one whose step it did not take, took and
    went back from, or that left z as it was, nor any after it failed or stopped). An
    Adam start stops at the first point where its loss is not finite; until 2026-12-25
    its momentum carried it on until the chunk's end, and every start not stopped
    before a chunk reported that chunk's end as its iterations (10 for an EDGE after 2
    steps).
    `settings.progress`, if set, is called with an `Iteration` after each chunk.
    active: None, or (S,) bools: the starts that are False stay where they are (status
    "inactive", 0 iterations), in the same compiled program as the others.
    """
    settings = dataclasses.replace(settings, chunk=min(settings.chunk, settings.max_iter))
    run, init = compiled_runner(loss, settings, penalty)
    z = jnp.asarray(z_starts)
    aux = jnp.zeros((len(z), 0)) if aux is None else jnp.asarray(aux)
    state = init(z)
    n = len(z_starts)
    status = np.array([""] * n, dtype=object)
    if active is not None:
        status[~np.asarray(active, bool)] = "inactive"
    last = np.full(n, np.inf)
    iterations = np.zeros(n, dtype=int)
    lowest, lowest_at = np.full(n, np.nan), np.zeros(n, dtype=int)
    t0 = time.perf_counter()
    value, gnorm = np.full(n, np.nan), np.full(n, np.nan)
    done_iter = 0
    while done_iter < settings.max_iter:  # the last chunk may be shorter: never more
        steps = min(settings.chunk, settings.max_iter - done_iter)
        fresh = jnp.asarray(done_iter == 0)  # the first chunk: from init's state
        done_iter += steps
        frozen = jnp.asarray(status != "")
        z, state, value, gnorm, edge, taken = run(
            z, state, frozen, aux, jnp.full(n, steps), fresh
        )
        value, gnorm, edge, taken = (np.asarray(a) for a in (value, gnorm, edge, taken))
        for s in range(n):
            if status[s]:
                continue
            iterations[s] += int(taken[s])
            finite = np.isfinite(value[s]) and np.all(np.isfinite(np.asarray(z[s])))
            if finite and value[s] < penalty and not value[s] >= lowest[s]:  # nan: none
                lowest[s], lowest_at[s] = value[s], iterations[s]
            if not finite or value[s] >= penalty:
                status[s] = "failed: non-finite loss"
            elif edge[s]:
                status[s] = EDGE
            elif (
                gnorm[s] < settings.gtol
                or value[s] < perfect
                or abs(last[s] - value[s]) <= settings.ftol * max(abs(value[s]), 1e-300)
            ):
                status[s] = "converged"
            last[s] = value[s]
        if settings.progress:
            kept = ("failed", "inactive")
            alive = [
                v for v, st in zip(value, status, strict=True) if not st.startswith(kept)
            ]
            settings.progress(
                Iteration(
                    label,
                    done_iter,
                    min(alive) if alive else float("nan"),
                    int(np.sum(status == "")),
                    n,
                    time.perf_counter() - t0,
                )
            )
        if np.all(status != ""):
            break
    status[status == ""] = "max_iter"
    z0 = np.asarray(z_starts)
    return [
        StartResult(
            z0[s],
            np.asarray(z[s]),
            float(value[s]),
            float(gnorm[s]),
            status[s],
            int(iterations[s]),
            float(lowest[s]),
            int(lowest_at[s]),
        )
        for s in range(n)
    ]


def best_start(results):
    """The lowest finite loss, preferring starts that did not stall; InputError if every
    start failed."""
    good = [
        r for r in results if not r.status.startswith("failed") and math.isfinite(r.loss)
    ]
    fitted = [r for r in good if not r.status.startswith("stalled")]
    good = fitted or good
    if not good:
        raise InputError(
            "every start of the fit failed (non-finite loss); check the recipe"
        )
    return min(good, key=lambda r: r.loss)
