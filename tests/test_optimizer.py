"""The optimiser loop: failed starts are dropped, Adam works, stopping rules."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from caterjax.errors import InputError
from caterjax.optim.engine import Settings, best_start, minimize

QUIET = Settings(progress=False, profile=False)


def test_failed_start_is_reported_and_dropped():
    """A start whose residuals go NaN is marked failed; the others still converge."""

    def residuals(z, aux):
        return jnp.where(z[0] > 3.0, jnp.nan, z - 1.0)

    starts = np.array([[5.0, 0.0], [0.0, 0.0], [2.0, -1.0]])
    results = minimize(residuals, starts, QUIET)
    assert results[0].status.startswith("failed")
    assert all(r.status == "converged" for r in results[1:])
    best = best_start(results)
    np.testing.assert_allclose(best.z, [1.0, 1.0], atol=1e-6)
    assert all(math.isfinite(r.loss) or r.status.startswith("failed") for r in results)


def test_adam_option_converges_on_a_quadratic():
    settings = Settings(optimizer="adam", learning_rate=0.1, max_iter=600, progress=False)
    results = minimize(lambda z, aux: 3.0 * (z - 2.0), np.zeros((2, 3)), settings)
    np.testing.assert_allclose(best_start(results).z, 2.0, atol=1e-3)


def test_max_iter_is_reported_when_not_converged():
    """A slow Adam run that hits max_iter says so instead of claiming convergence."""
    settings = Settings(optimizer="adam", learning_rate=1e-4, max_iter=20, progress=False)
    results = minimize(lambda z, aux: z - 5.0, np.zeros((1, 1)), settings)
    assert results[0].status == "max_iter" and results[0].iterations == 20


def test_iterations_never_exceed_max_iter():
    """max_iter = 5 with chunks of 10 runs 5 iterations (not a whole chunk), and 13 runs
    10 + 3: the same steps as one chunk of exactly that length. Adam with a tiny rate
    takes a fixed step per iteration, so z counts the iterations."""
    for max_iter in (5, 13):
        settings = Settings(
            optimizer="adam", learning_rate=1e-3, max_iter=max_iter, gtol=0.0, ftol=0.0
        )
        settings = dataclasses.replace(settings, progress=False)
        (r,) = minimize(lambda z, aux: z - 5.0, np.zeros((1, 1)), settings)
        assert r.status == "max_iter" and r.iterations == max_iter
        np.testing.assert_allclose(r.z, [max_iter * 1e-3], rtol=1e-3)


def test_inactive_starts_stay_put_and_a_repeated_search_reuses_its_program():
    """Starts marked inactive are not advanced (status "inactive", 0 iterations) while
    the others converge; a second call with the same loss and settings and other
    per-start constants makes no new runner: its compiled programs are reused."""
    from caterjax.optim import engine

    def loss(z, aux):
        return jnp.sum((z - aux) ** 2)

    settings = Settings(optimizer="lbfgs", max_iter=50, progress=False)
    starts = np.array([[0.0, 0.0], [3.0, 3.0], [-1.0, 2.0]])
    aux = np.array([[1.0, 2.0], [1.0, 2.0], [1.0, 2.0]])
    results = engine.minimize_loss(loss, starts, settings, aux, active=[True, False, True])
    assert results[1].status == "inactive" and results[1].iterations == 0
    np.testing.assert_array_equal(results[1].z, starts[1])
    for r in (results[0], results[2]):
        assert r.status == "converged"
        np.testing.assert_allclose(r.z, [1.0, 2.0], atol=1e-6)
    misses = engine.compiled_runner.cache_info().misses
    again = engine.minimize_loss(loss, starts, settings, -aux)
    assert engine.compiled_runner.cache_info().misses == misses
    for r in again:
        assert r.status == "converged"
        np.testing.assert_allclose(r.z, [-1.0, -2.0], atol=1e-6)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"progress": True}, r"Settings.progress = True is not allowed: None or a func"),
        ({"seed": 2.5}, r"Settings.seed = 2.5 is not allowed: an integer >= 0"),
        ({"seed": -1}, r"Settings.seed = -1 is not allowed: an integer >= 0"),
        ({"learning_rate": -1.0}, r"Settings.learning_rate = -1.0 is not allowed: a nu"),
        ({"gtol": math.nan}, r"Settings.gtol = nan is not allowed: a number >= 0"),
        ({"ftol": "1e-9"}, r"Settings.ftol = '1e-9' is not allowed: a number >= 0"),
        # found 2026-12-25: profile="no" ran the profiles (a truthy string)
        ({"profile": "no"}, r"^Settings.profile = 'no' is not allowed: True or False$"),
    ],
)
def test_settings_from_python_are_checked_as_a_recipe_s_are(change, match):
    """Found 2026-12-24 (an API pass): progress=True failed after compiling ('bool'
    object is not callable), seed=2.5 in numpy, and a negative learning rate or a NaN
    gtol were taken (Adam climbed the loss); a recipe's [fit] refuses each."""
    with pytest.raises(InputError, match=match):
        Settings(**change)
    Settings(progress=print, seed=3, learning_rate=0.1, gtol=0.0)
    Settings(progress=False)  # as the tests pass it


def test_an_lbfgs_step_onto_the_penalty_is_not_taken():
    """Found 2026-12-24 (a planar optimisation of t_roll: every start ended on a design
    whose run is not ok, "every start of the optimisation failed"): where the optimum
    lies at the edge of the region whose loss is finite, the zoom line search fails and
    optax takes its last trial, onto the penalty. The start now stays at its last point
    (finite loss, below the cliff) with the status EDGE instead of failing there."""
    from caterjax.optim.engine import EDGE, minimize_loss

    def loss(z, aux):  # the design optimisation's form: a flat penalty past x = 1
        return jnp.where(z[0] < 1.0, (z[0] - 3.0) ** 2 + z[1] ** 2, 1e6)

    settings = Settings(optimizer="lbfgs", max_iter=20, progress=False)
    starts = np.array([[0.0, 0.5], [-2.0, 0.1]])
    results = minimize_loss(loss, starts, settings, np.zeros((2, 0)), penalty=1e6)
    for r in results:
        assert r.status == EDGE, r
        assert r.z[0] < 1.0 and r.z[0] == pytest.approx(1.0, abs=1e-3)
        assert r.loss == pytest.approx(float(loss(r.z, None))) and r.loss < 4.2


@pytest.mark.parametrize("chunk", [10, 3])
def test_an_adam_step_onto_the_penalty_goes_back(chunk):
    """Adam has no line search: until 2026-12-25 a start whose step landed past the
    cliff ended there, "failed: non-finite loss" at the penalty (both starts, at 10 and
    6 iterations with chunks of 10 and 3). It now goes back to the point where it
    took that step, with that point's loss and gradient norm, status EDGE, whether the
    step was inside a chunk or its last (chunk = 3 puts landings at both places)."""
    from caterjax.optim.engine import EDGE, minimize_loss

    def loss(z, aux):
        return jnp.where(z[0] < 1.0, (z[0] - 3.0) ** 2 + z[1] ** 2, 1e6)

    settings = Settings(
        optimizer="adam", learning_rate=0.3, max_iter=60, chunk=chunk, progress=False
    )
    starts = np.array([[0.0, 0.5], [-2.0, 0.1]])
    results = minimize_loss(loss, starts, settings, np.zeros((2, 0)), penalty=1e6)
    for r in results:
        assert r.status == EDGE, r
        assert 0.6 < r.z[0] < 1.0  # the last point below the cliff, one step of 0.3
        assert r.loss == pytest.approx(float(loss(r.z, None)), rel=1e-12)
        gnorm = float(jnp.linalg.norm(jax.grad(loss)(jnp.asarray(r.z), None)))
        assert r.grad_norm == pytest.approx(gnorm, rel=1e-12)


def test_each_start_keeps_the_lowest_loss_it_passed():
    """Adam at a large rate on a rippled bowl overshoots: the second start ends at a
    loss above one it had after 30 iterations, and its result says so (`lowest`,
    `lowest_at`; found 2026-12-25, when a design optimisation with Adam printed a best
    loss of -2.33 after 10 iterations and reported its start at -1.61, with no word of
    it). L-BFGS's line search never goes up: its lowest is where it ended. `lowest_at`
    counts a start's own iterations (steps), as `iterations` does, so it may be below
    the first chunk's 10 (L-BFGS's first start: 8 on 2026-12-25)."""
    from caterjax.optim.engine import minimize_loss

    def loss(z, aux):
        return jnp.sum((z - 1.0) ** 2) + 0.1 * jnp.sum(jnp.cos(8 * z))

    starts = np.array([[0.0], [3.0]])
    for optimizer in ("adam", "lbfgs"):
        settings = Settings(
            optimizer=optimizer, learning_rate=0.5, max_iter=40, gtol=0.0, ftol=0.0
        )
        settings = dataclasses.replace(settings, progress=False)
        results = minimize_loss(loss, starts, settings, np.zeros((2, 0)))
        for r in results:
            assert r.lowest <= r.loss and 1 <= r.lowest_at <= r.iterations
        if optimizer == "adam":
            assert results[1].loss > results[1].lowest + 0.01, results[1]
            assert results[1].lowest_at == 30
        else:
            assert all(r.lowest == r.loss for r in results), results


def _adam_steps(loss, z, rate, steps):
    """z after `steps` plain optax Adam iterations on loss(z, None)."""
    import optax

    opt = optax.adam(rate)
    state = opt.init(z)
    for _ in range(steps):
        updates, state = opt.update(jax.grad(loss)(z, None), state, z)
        z = optax.apply_updates(z, updates)
    return np.asarray(z)


@pytest.mark.parametrize("chunk", [10, 3])
def test_iterations_are_the_steps_from_the_start_to_where_it_ended(chunk):
    """Found 2026-12-25 (a review): a start that stopped or failed inside a chunk
    reported the chunk's end as its iterations (10 for an Adam start that stopped after
    2 steps; 10 for one that started at the optimum and never moved). `iterations` is
    now the number of steps from z_init to z: Adam at rate 0.4 from 0 takes steps of
    about 0.4 towards 3, past a cliff at 1; its third step lands past it. On the
    penalty it goes back to its second point (EDGE, 2); where the loss is NaN instead
    it fails there (3: the point where it failed, not wherever its momentum carried it
    afterwards). L-BFGS at the optimum takes none; its EDGE start ends where a search
    of max_iter = its iterations ends, at max_iter."""
    from caterjax.optim.engine import EDGE, minimize_loss

    def bowl(z):
        return (z[0] - 3.0) ** 2 + z[1] ** 2

    def cliff(z, aux):
        return jnp.where(z[0] < 1.0, bowl(z), 1e6)

    def nan_cliff(z, aux):
        return jnp.where(z[0] < 1.0, bowl(z), jnp.nan)

    z0 = jnp.array([0.0, 0.5])
    adam = Settings(optimizer="adam", learning_rate=0.4, max_iter=30, chunk=chunk)
    adam = dataclasses.replace(adam, progress=False)
    (edge,) = minimize_loss(cliff, z0[None], adam, np.zeros((1, 0)), penalty=1e6)
    assert edge.status == EDGE and edge.iterations == 2, edge
    np.testing.assert_allclose(edge.z, _adam_steps(cliff, z0, 0.4, 2), rtol=1e-12)
    (failed,) = minimize_loss(nan_cliff, z0[None], adam, np.zeros((1, 0)))
    assert failed.status.startswith("failed") and failed.iterations == 3, failed
    np.testing.assert_allclose(failed.z, _adam_steps(cliff, z0, 0.4, 3), rtol=1e-12)

    lbfgs = dataclasses.replace(adam, optimizer="lbfgs")
    starts = np.array([[3.0, 0.0], [0.0, 0.5]])  # at the optimum of the bowl; below
    at_optimum, _ = minimize_loss(lambda z, aux: bowl(z), starts, lbfgs, np.zeros((2, 0)))
    assert at_optimum.status == "converged" and at_optimum.iterations == 0, at_optimum
    (stopped,) = minimize_loss(cliff, z0[None], lbfgs, np.zeros((1, 0)), penalty=1e6)
    assert stopped.status == EDGE and 0 < stopped.iterations < chunk, stopped
    # fewer steps would have stopped it before max_iter, more would end elsewhere
    steps = dataclasses.replace(lbfgs, max_iter=stopped.iterations, gtol=0.0, ftol=0.0)
    (r,) = minimize_loss(cliff, z0[None], steps, np.zeros((1, 0)), penalty=1e6)
    assert r.status == "max_iter" and r.iterations == stopped.iterations, r
    np.testing.assert_array_equal(r.z, stopped.z)


@pytest.mark.parametrize("optimizer", ["lbfgs", "adam"])
def test_a_search_of_several_chunks_compiles_its_chunk_program_once(optimizer, caplog):
    """Found 2026-12-25 (timing `caterjax optimize`): optax's zoom line search starts its
    info with Python numbers (weakly typed) and the chunk program returns them strongly
    typed, so the second chunk of every L-BFGS search compiled the program again, as
    long as the first (12-17 s of a 49 s small crawl optimisation). Three chunks here."""
    import logging
    import re

    from caterjax.optim.engine import minimize_loss

    def loss(z, aux):  # Rosenbrock's; a new function: no runner made by another test
        return (1.0 - z[0]) ** 2 + 100.0 * (z[1] - z[0] ** 2) ** 2

    chunks = []
    settings = Settings(optimizer=optimizer, max_iter=30, progress=chunks.append)
    settings = dataclasses.replace(settings, learning_rate=1e-3, gtol=0.0, ftol=0.0)
    # off the suite's persistent cache: a program another test compiled would load
    jax.config.update("jax_enable_compilation_cache", False)
    try:
        with jax.log_compiles(), caplog.at_level(logging.WARNING):
            minimize_loss(loss, np.array([[-1.2, 1.0], [-1.5, 2.0]]), settings)
    finally:
        jax.config.update("jax_enable_compilation_cache", True)
    assert len(chunks) == 3, chunks
    names = re.findall(r"Finished XLA compilation of (\S+)", caplog.text)
    assert names.count("jit(run)") == 1, names


def test_lbfgs_takes_the_steps_of_optax_own_loop_with_two_copies_of_the_loss():
    """The chunk program evaluates the loss only inside the zoom line search (two call
    sites: its interval search and its zoom), where until 2026-12-25 it held a third,
    optax.value_and_grad_from_state's, which vmap ran at every iteration; a fresh
    start's first value and gradient now come from the line search along a zero
    direction. The steps are those of optax's documented loop over two chunks, to
    rounding (the curved valley amplifies the last bits in which the compiled program's
    arithmetic and the loop's differ: 1.2e-12 relative after 12 iterations with the
    suite's XLA options); a start whose loss is not finite fails where it is."""
    import optax

    from caterjax.optim.engine import minimize_loss

    traced = []

    def loss(z, aux):  # Rosenbrock's, NaN past z[0] = 2
        traced.append(1)
        value = (1.0 - z[0]) ** 2 + 100.0 * (z[1] - z[0] ** 2) ** 2
        return jnp.where(z[0] < 2.0, value, jnp.nan)

    settings = Settings(optimizer="lbfgs", max_iter=12, gtol=0.0, ftol=0.0)
    settings = dataclasses.replace(settings, progress=False)
    starts = np.array([[-1.2, 1.0], [0.5, -0.5], [3.0, 0.0]])
    results = minimize_loss(loss, starts, settings)
    assert len(traced) == 2
    assert results[2].status.startswith("failed") and results[2].iterations == 0
    np.testing.assert_array_equal(results[2].z, starts[2])

    opt = optax.lbfgs()
    value_and_grad = optax.value_and_grad_from_state(lambda z: loss(z, None))
    for r, z in zip(results[:2], jnp.asarray(starts[:2]), strict=True):
        state = opt.init(z)
        for _ in range(12):
            value, grad = value_and_grad(z, state=state)
            updates, state = opt.update(
                grad, state, z, value=value, grad=grad, value_fn=lambda x: loss(x, None)
            )
            z = optax.apply_updates(z, updates)
        assert r.status == "max_iter" and r.iterations == 12, r
        np.testing.assert_allclose(r.z, z, rtol=1e-10)
        assert r.loss == pytest.approx(float(loss(z, None)), rel=1e-9)


@pytest.mark.parametrize("chunk", [10, 3])
@pytest.mark.parametrize("beyond", [jnp.nan, jnp.inf])
def test_an_lbfgs_start_stuck_at_the_edge_of_a_non_finite_loss_is_not_converged(
    chunk, beyond
):
    """Found 2026-12-25: where the loss is NaN (or inf) past some value, as a simulation
    that fails there makes it, and its minimum lies past that value, the zoom line
    search's trials beyond the edge fail, none before them decreased the loss enough,
    and optax takes a step of size 0. The start then stays where it is, its loss the
    same chunk after chunk, and the engine's ftol test called it "converged" with a
    gradient norm of 2.8 (gtol 1e-6). It is now EDGE, where it stopped, with its own
    loss and gradient norm; a fit from least-squares residuals the same way."""
    from caterjax.optim.engine import EDGE, minimize_loss

    def bowl(z):  # its minimum at (3, 3), past the edge at z[0] = 2
        return jnp.sum((z - 3.0) ** 2)

    def loss(z, aux):
        return jnp.where(z[0] < 2.0, bowl(z), beyond)

    settings = Settings(optimizer="lbfgs", max_iter=40, chunk=chunk, progress=False)
    starts = np.array([[0.0, 0.0], [1.0, 5.0], [-3.0, 1.0]])
    results = minimize_loss(loss, starts, settings, np.zeros((3, 0)))
    for r in results:
        assert r.status == EDGE, r
        assert r.z[0] < 2.0 and r.z[0] == pytest.approx(2.0, abs=1e-3), r
        assert 0 < r.iterations < 40, r
        assert r.loss == pytest.approx(float(bowl(jnp.asarray(r.z))), rel=1e-12)
        gnorm = float(jnp.linalg.norm(jax.grad(bowl)(jnp.asarray(r.z))))
        assert r.grad_norm == pytest.approx(gnorm, rel=1e-9) and r.grad_norm > 2.0

    def residuals(z, aux):
        return jnp.where(z[0] < 2.0, z - 3.0, beyond)

    for r in minimize(residuals, starts, settings):
        assert r.status == EDGE and r.z[0] == pytest.approx(2.0, abs=1e-3), r


def test_lbfgs_evaluates_the_loss_as_often_in_chunks_as_in_one():
    """A fresh L-BFGS start spends one iteration of the chunk's loop on its first value
    and gradient (a line search along a zero direction). Until 2026-12-25 every chunk
    ran that iteration, in a later chunk evaluating every start (twice: the line
    search's step runs both branches under vmap) and changing nothing: the same 30
    iterations in three chunks evaluated the loss 86 times, in one 82. Now only the
    first chunk runs it: the same steps, the same evaluations."""
    from caterjax.optim.engine import minimize_loss

    evaluations = []

    def loss(z, aux):  # Rosenbrock's: 38 steps from (-1.2, 1) to its minimum
        jax.debug.callback(lambda: evaluations.append(1))
        return (1.0 - z[0]) ** 2 + 100.0 * (z[1] - z[0] ** 2) ** 2

    results = {}
    for chunk in (30, 10):
        settings = Settings(optimizer="lbfgs", max_iter=30, chunk=chunk, gtol=0.0, ftol=0.0)
        settings = dataclasses.replace(settings, progress=False)
        evaluations.clear()
        (r,) = minimize_loss(loss, np.array([[-1.2, 1.0]]), settings)
        jax.effects_barrier()
        results[chunk] = r, len(evaluations)
    (one, n_one), (three, n_three) = results[30], results[10]
    assert one.iterations == three.iterations == 30, (one, three)
    np.testing.assert_array_equal(three.z, one.z)
    assert n_one > 30 and n_three == n_one, (n_one, n_three)
