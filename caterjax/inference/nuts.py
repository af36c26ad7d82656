"""The NUTS machinery of the posterior (blackjax, imported only when sampling): the
chains split over device groups, the warmups (Stan's windows, or the step size alone by
dual averaging in the draws' own program), the chunked draws and the warmup's progress
through a host callback."""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

if TYPE_CHECKING:
    from .posterior import PosteriorSettings

INITIAL_STEP = 0.5  # whitened units: the warmup's first step size
CHUNK = 100  # draws per compiled call (progress granularity)
WARMUP_REPORT_S = 15.0  # seconds between progress lines during the warmup


def device_groups(chains: int) -> int:
    """How many device groups the chains run in: the largest divisor of `chains` that
    is at most the number of local devices (the command line makes one CPU device per
    core, `cli.main.configure_jax`)."""
    n = jax.local_device_count()
    return max(g for g in range(1, min(n, chains) + 1) if chains % g == 0)


def chains_parallel(fn, groups: int):
    """fn over a leading chain axis: vmapped within each of `groups` devices, the
    groups in parallel (pmap). vmapped chains move in lockstep, every NUTS step as long
    as the largest of their trees; a device's chains do not wait for another's.
    Measured (2026-12-13, 2 cores, the synthetic crawl's log-density gradient): 4 chains
    vmapped on one device 38 ms per leapfrog step, 2 devices of 2 chains 33 ms (one
    device of 2 chains: 32 ms), and the NUTS steps are as long as the largest tree of 2
    chains instead of 4."""
    if groups == 1:
        return jax.jit(jax.vmap(fn))
    run = jax.pmap(jax.vmap(fn))

    def split(a):
        return a.reshape(groups, a.shape[0] // groups, *a.shape[1:])

    def merge(a):
        return a.reshape(a.shape[0] * a.shape[1], *a.shape[2:])

    def call(*args):
        return jax.tree.map(merge, run(*jax.tree.map(split, args)))

    return call


class Reporting:
    """blackjax.nuts whose kernel sends each step's leapfrog count to tick(n) on the
    host (unordered). Once per NUTS step, outside the tree's loops: a callback in the
    log density itself (once per leapfrog step) made each gradient ~1.7x dearer and
    the warmup's compilation 10 s longer (measured)."""

    def __init__(self, tick):
        import blackjax

        self.nuts, self.tick = blackjax.nuts, tick
        self.init = self.nuts.init

    def build_kernel(self, *args, **kwargs):
        kernel = self.nuts.build_kernel(*args, **kwargs)

        def step(rng_key, state, logdensity_fn, step_size, inverse_mass_matrix, **kw):
            new, info = kernel(
                rng_key, state, logdensity_fn, step_size, inverse_mass_matrix, **kw
            )
            jax.debug.callback(self.tick, info.num_integration_steps)
            return new, info

        return step


class Ticker:
    """Counts warmup steps and leapfrog steps; sends a progress line at most every
    WARMUP_REPORT_S s."""

    def __init__(self, settings: PosteriorSettings, start: float, progress):
        self.settings, self.start, self.progress = settings, start, progress
        self.steps, self.leapfrogs, self.last = 0, 0, time.perf_counter()
        self.lock = threading.Lock()  # device groups call back from their own threads

    def __call__(self, n):
        n = np.asarray(n)
        with self.lock:
            self.steps += n.size  # chain-steps: one call per step (a group's chains)
            self.leapfrogs += int(n.sum())
            now = time.perf_counter()
            if now - self.last < WARMUP_REPORT_S:
                return
            self.last = now
            steps = self.steps // self.settings.chains
            self.progress(
                warmup_line(self.settings, steps, self.leapfrogs, now - self.start)
            )


def warmup_line(settings: PosteriorSettings, steps: int, leapfrogs: int, seconds: float):
    """The warmup's progress line: steps per chain so far, leapfrog steps (all
    chains), seconds since the posterior started."""
    return (
        f"posterior: warmup {steps}/{settings.warmup} steps per chain"
        f" ({settings.chains} chains), {leapfrogs:,} leapfrog steps so far,"
        f" {seconds:.0f} s"
    )


def window_warmup(algorithm, logdensity, dim: int, settings: PosteriorSettings):
    """(key, w0) -> (state, {step_size, inverse_mass_matrix}) of one chain: Stan's
    window adaptation (blackjax) of the step size and a dense inverse mass matrix,
    starting from the identity (the Gauss-Newton covariance, whitened)."""
    import blackjax

    warmup = blackjax.window_adaptation(
        algorithm,
        logdensity,
        is_mass_matrix_diagonal=False,
        initial_inverse_mass_matrix=jnp.eye(dim),
        initial_step_size=INITIAL_STEP,
        target_acceptance_rate=settings.target_accept,
    )

    def run(k, w0):
        (state, params), _ = warmup.run(k, w0, num_steps=settings.warmup)
        return state, params

    return run


def nuts_chunks(logdensity, settings: PosteriorSettings):
    """One chain's NUTS steps, a chunk per call: chunk(keys (n,), state, da, control)
    -> ((state, da), (positions (n, p), divergent (n,), leapfrog steps (n,))).

    control = {step_size, inverse_mass_matrix, adapting, fresh}. Where adapting, each
    step takes the dual-averaging step size of `da` (Hoffman & Gelman 2014, towards
    settings.target_accept) and updates it; else step_size. Where fresh, the state's
    log density and gradient are computed first (a start from a bare position). One
    compiled program serves the step-size warmup of metric "gauss-newton" and every
    chunk of draws."""
    import blackjax
    from blackjax.adaptation.step_size import dual_averaging_adaptation

    _, da_update, _ = dual_averaging_adaptation(settings.target_accept)
    kernel = blackjax.nuts.build_kernel()

    def where(flag, a, b):
        return jax.tree.map(lambda x, y: jnp.where(flag, x, y), a, b)

    def chunk(ks, state, da, control):
        state = where(
            control["fresh"], blackjax.nuts.init(state.position, logdensity), state
        )

        def step(carry, k):
            s, da = carry
            eps = jnp.where(
                control["adapting"], jnp.exp(da.log_step_size), control["step_size"]
            )
            s, info = kernel(k, s, logdensity, eps, control["inverse_mass_matrix"])
            da = where(control["adapting"], da_update(da, info.acceptance_rate), da)
            return (s, da), (s.position, info.is_divergent, info.num_integration_steps)

        return jax.lax.scan(step, (state, da), ks)

    return chunk


def run_in_chunks(run_chunk, keys, states, da, control, total: int, report):
    """`total` NUTS steps per chain through run_chunk (`nuts_chunks` over the chains),
    CHUNK per call, report(done, outputs so far) after each; returns (states, da,
    [positions, divergent, leapfrog steps], each (chains, total, ...))."""
    done, out = 0, []
    while done < total:
        n = min(CHUNK, total - done)
        keys, sub = jax.vmap(lambda k: tuple(jax.random.split(k)))(keys)
        chunk_keys = jax.vmap(lambda k, n=n: jax.random.split(k, n))(sub)
        # strong dtypes: a weakly typed input (a Python number's) is another program
        # to compile (measured: two extra, 16-17 s each)
        args = jax.tree.map(lambda a: jnp.asarray(a, a.dtype), (states, da, control))
        (states, da), got = run_chunk(chunk_keys, *args)
        control = {**control, "fresh": jnp.zeros(keys.shape[0], bool)}
        out.append(jax.tree.map(np.asarray, got))
        done += n
        report(done, out)
    return states, da, [np.concatenate(a, axis=1) for a in zip(*out, strict=True)]
