"""The posterior of the free parameters, sampled with NUTS (blackjax, optional extra).

log p(z | data) = -1/2 |r(p(z))|^2 + log prior(z)   in the unconstrained z of
`optim.bounds.Transform`, with r the problem's weighted residuals. The gradient of the
first term is J^T r from forward-mode sensitivities (`optim.engine.least_squares_loss`),
never reverse mode through the simulator's scan.

Priors (per parameter, recipe `[free.NAME] prior`):

- none given ("bounds"): flat in z. In physical units that is the Jacobian |dz/dp|:
  two bounds (logistic) -> density ~ 1 / ((p - lower) (upper - p)), i.e. Beta(0, 0)
  (Haldane) on the fraction u = (p - lower)/(upper - lower); one bound (log) -> density
  ~ 1 / |p - bound|, log-uniform (scale-invariant) in the distance to the bound; no
  bound -> flat in p. All three are improper: the data must determine the parameter,
  or a chain drifts towards a bound (reported by R-hat and by the draws' range).
- `{ normal = [mu, sd] }`: p ~ Normal(mu, sd) in the parameter's units, truncated to
  the bounds; `{ lognormal = [median, sd_log] }`: ln p ~ Normal(ln median, sd_log).
  Sampling in z adds log|dp/dz|, so the physical density is exactly the one stated.

The chains run in whitened coordinates w = L^-1 (z - z_hat), L the Cholesky factor of
the Gauss-Newton covariance in z at the fit's optimum z_hat, where the posterior is close
to N(0, I). Stan-style window adaptation (step size and dense mass matrix, per chain)
assumes that unit scale: it shrinks each window's covariance estimate towards 1e-3 I. In
raw z the synthetic crawl's posterior s.d. are 0.0015-0.0035, so that shrinkage inflated
the metric up to ~80x in some directions; the adapted step fell to ~0.05 and the trees
grew to 7-31 leapfrog steps (measured). Chains start at w = 0.1 x a standard normal
(0.1 Gauss-Newton s.d.) with the identity as the initial inverse mass matrix; with
metric "gauss-newton" it stays the metric and the warmup adapts the step size only
(`nuts_chunks`, the draws' own compiled program): on the synthetic crawl, 2.95 instead
of 4.00 leapfrog steps per draw and a higher ESS (fit/README.md "The posterior"). The
chains run vmapped, split over the local devices where there are several
(`chains_parallel`).
Diagnostics (rank-normalised split R-hat, bulk ESS) follow Vehtari et al. (2021).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import statistics
import threading
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from ..optim.bounds import Transform
from ..optim.engine import least_squares_loss

INSTALL = "pip install 'caterjax[bayes]'"
METHODS = ("nuts",)
# the warmup's metric: "adapt" (Stan's windows adapt a dense mass matrix and the step
# size) or "gauss-newton" (the fit's Gauss-Newton covariance is the metric, identity in
# the whitened coordinates; the warmup adapts the step size only, by dual averaging)
METRICS = ("adapt", "gauss-newton")
INITIAL_STEP = 0.5  # whitened units: the warmup's first step size
PRIOR_KINDS = ("normal", "lognormal")
MAX_DRAWS_KEPT = 1000  # draws stored in result.json (thinned), all chains together
JITTER = 0.1  # start jitter, in Gauss-Newton standard deviations (z)
DISAGREE = 0.25  # interval ends differing by more than this x the posterior width
CHUNK = 100  # draws per compiled call (progress granularity)
WARMUP_REPORT_S = 15.0  # seconds between progress lines during the warmup


@dataclasses.dataclass(frozen=True)
class PosteriorSettings:
    method: str = "nuts"
    samples: int = 1000  # draws per chain after warmup
    warmup: int = 500  # window-adaptation steps per chain
    chains: int = 4
    # the warmup's target for the mean acceptance statistic: Stan's default 0.8. On a
    # near-Gaussian posterior 0.65 (the optimum for HMC in high dimension, Beskos et
    # al. 2013) takes larger steps and fewer leapfrog steps per draw: measured on a
    # 4-d standard normal, 4 chains x 1500 draws, 3 seeds: 5.2-5.4 -> 4.0-4.2 steps
    # per draw, bulk ESS 5,600-6,100 -> 5,800-7,000
    target_accept: float = 0.8
    metric: str = "adapt"  # one of METRICS
    seed: int = 0


def have_blackjax() -> bool:
    return importlib.util.find_spec("blackjax") is not None


def log_jacobian(transform: Transform, z):
    """log |dp/dz| per parameter (p,)."""
    lo = np.where(transform.has_lo, transform.lower, 0.0)
    hi = np.where(transform.has_hi, transform.upper, 1.0)
    both = jnp.log(hi - lo) + jax.nn.log_sigmoid(z) + jax.nn.log_sigmoid(-z)
    one = jnp.log(transform.scale) + z
    free = jnp.log(transform.scale) + 0.0 * z
    return jnp.where(
        transform.has_lo & transform.has_hi,
        both,
        jnp.where(transform.has_lo | transform.has_hi, one, free),
    )


def log_prior(free, transform: Transform):
    """log prior density in z (up to a constant): z (p,) -> scalar."""
    kinds = [f.prior[0] if f.prior else "bounds" for f in free]
    mu = np.array([f.prior[1] if f.prior else 0.0 for f in free])
    sd = np.array([f.prior[2] if f.prior else 1.0 for f in free])
    is_normal = np.array([k == "normal" for k in kinds])
    is_lognormal = np.array([k == "lognormal" for k in kinds])
    explicit = is_normal | is_lognormal
    log_mu = np.log(np.where(is_lognormal, mu, 1.0))

    def fn(z):
        p = transform.to_physical(z)
        normal = -0.5 * ((p - mu) / sd) ** 2
        safe = jnp.where(is_lognormal, p, 1.0)
        lognormal = -0.5 * ((jnp.log(safe) - log_mu) / sd) ** 2 - jnp.log(safe)
        density = jnp.where(is_normal, normal, jnp.where(is_lognormal, lognormal, 0.0))
        jac = jnp.where(explicit, log_jacobian(transform, z), 0.0)
        return jnp.sum(density + jac)

    return fn


def log_density(problem):
    """z (p,) -> log posterior (up to a constant); its gradient by forward mode."""
    transform = Transform(problem.free)
    loss = least_squares_loss(problem.fit_residuals)
    aux = jnp.zeros(2 * len(problem.free))
    prior = log_prior(problem.free, transform)

    def fn(z):
        value = -loss(z, aux) + prior(z)
        return jnp.where(jnp.isfinite(value), value, -jnp.inf)

    return fn


def whitened(logdensity, z_hat, chol):
    """The log density in w = chol^-1 (z - z_hat) (up to the constant log|chol|)."""
    z_hat, chol = jnp.asarray(z_hat), jnp.asarray(chol)

    def fn(w):
        return logdensity(z_hat + chol @ w)

    return fn


def _z_covariance(problem, transform, z_hat):
    """Gauss-Newton covariance in z at the optimum (pseudo-inverse where singular)."""
    p_hat = transform.to_physical(jnp.asarray(z_hat))
    _, J = problem.jacobian(p_hat)
    dpdz = jnp.exp(log_jacobian(transform, jnp.asarray(z_hat)))
    Jz = np.asarray(J) * np.asarray(dpdz)[None, :]
    hess = Jz.T @ Jz + 1e-8 * np.eye(len(z_hat))
    cov = np.linalg.pinv(hess)
    cov = 0.5 * (cov + cov.T)
    w, v = np.linalg.eigh(cov)
    w = np.clip(w, 1e-12, 1e2)  # a flat direction: at most 10 z units
    return (v * w) @ v.T


# ---------------------------------------------------------------- diagnostics (numpy)


# the standard normal quantile in plain Python: JAX's ndtri compiled a program per
# array shape, 1.3 s of a summary (measured)
_ndtri = np.vectorize(statistics.NormalDist().inv_cdf, otypes=[float])


def _rank_normalise(x):
    """(chains, draws) -> normal scores of the pooled ranks (average ties)."""
    flat = x.ravel()
    order = np.argsort(flat, kind="mergesort")
    ranks = np.empty(flat.size)
    ranks[order] = np.arange(1, flat.size + 1)
    # average ranks of ties
    _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    if np.any(counts > 1):
        sums = np.bincount(inverse, weights=ranks)
        ranks = sums[inverse] / counts[inverse]
    u = (ranks - 0.375) / (flat.size + 0.25)
    return _ndtri(u).reshape(x.shape)


def _split(x):
    """(chains, draws) -> (2 chains, draws // 2), the halves of each chain."""
    n = x.shape[1] // 2
    return np.concatenate([x[:, :n], x[:, x.shape[1] - n :]], axis=0)


def _rhat_basic(x):
    m, n = x.shape
    means = x.mean(axis=1)
    w = x.var(axis=1, ddof=1).mean()
    b = n * means.var(ddof=1)
    if w <= 0:
        return 1.0 if b <= 0 else math.inf
    var = (n - 1) / n * w + b / n
    return float(np.sqrt(var / w))


def rhat(x) -> float:
    """Rank-normalised split R-hat (max of bulk and folded), x (chains, draws)."""
    s = _split(np.asarray(x, dtype=float))
    bulk = _rhat_basic(_rank_normalise(s))
    folded = np.abs(s - np.median(s))
    tail = _rhat_basic(_rank_normalise(folded))
    return max(bulk, tail)


def _autocov(x):
    """Autocovariance of each row (FFT), lags 0 .. n-1."""
    n = x.shape[-1]
    size = 2 ** int(np.ceil(np.log2(2 * n)))
    c = x - x.mean(axis=-1, keepdims=True)
    f = np.fft.rfft(c, size, axis=-1)
    acov = np.fft.irfft(f * np.conj(f), size, axis=-1)[..., :n]
    return acov / n


def _ess(x):
    """ESS of x (chains, draws) with Geyer's initial monotone sequence (Stan's)."""
    m, n = x.shape
    if n < 4:
        return float(m * n)
    acov = _autocov(x)
    chain_var = acov[:, 0] * n / (n - 1)
    mean_var = chain_var.mean()
    var_plus = mean_var * (n - 1) / n
    if m > 1:
        var_plus += x.mean(axis=1).var(ddof=1)
    if var_plus <= 0:
        return float(m * n)
    rho = 1.0 - (mean_var - acov.mean(axis=0)) / var_plus
    rho[0] = 1.0
    # pairs Gamma_k = rho_2k + rho_2k+1, kept while positive, made monotone
    total = 0.0
    prev = math.inf
    for k in range(0, n - 1, 2):
        gamma = rho[k] + rho[k + 1]
        if gamma <= 0:
            break
        gamma = min(gamma, prev)
        total += gamma
        prev = gamma
    tau = -1.0 + 2.0 * total
    tau = max(tau, 1.0 / math.log10(m * n))
    return float(m * n / tau)


def bulk_ess(x) -> float:
    """Bulk effective sample size: ESS of the rank-normalised split chains."""
    return _ess(_rank_normalise(_split(np.asarray(x, dtype=float))))


# ---------------------------------------------------------------- sampling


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


class _Ticker:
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


@dataclasses.dataclass(frozen=True)
class Posterior:
    names: tuple
    draws: np.ndarray  # (chains, samples, p) physical
    summary: dict  # name -> mean, sd, q2.5, q50, q97.5, rhat, ess_bulk
    divergences: int
    seconds: float
    settings: PosteriorSettings
    priors: dict  # name -> text
    step_size: list  # per chain
    mean_tree_steps: float
    comparison: dict  # name -> {reference, interval, posterior_95, disagrees, note}

    def thinned(self, limit: int = MAX_DRAWS_KEPT) -> np.ndarray:
        """(k, p) draws, all chains pooled, thinned evenly to at most `limit`."""
        flat = self.draws.reshape(-1, self.draws.shape[-1])
        step = max(1, math.ceil(len(flat) / limit))
        return flat[::step]


def prior_text(f) -> str:
    if f.prior is None:
        lo, hi = f.lower, f.upper
        if math.isfinite(lo) and math.isfinite(hi):
            return f"flat in logit((p - {lo:g})/({hi:g} - {lo:g})): ~ 1/((p-lo)(hi-p))"
        if math.isfinite(lo) or math.isfinite(hi):
            b = lo if math.isfinite(lo) else hi
            return f"flat in ln|p - {b:g}|: ~ 1/|p - {b:g}|"
        return "flat in p"
    kind, a, b = f.prior
    if kind == "normal":
        return f"normal(mean {a:g}, sd {b:g}) within the bounds"
    return f"lognormal(median {a:g}, sd of ln {b:g}) within the bounds"


def compare_intervals(result, summary) -> dict:
    """Per parameter: the fit's 95 % interval (profile where closed, else +-1.96 s.e.)
    against the posterior's; `disagrees` when an end differs by > 25 % of the posterior
    interval's width."""
    out = {}
    for name in result.names:
        post = (summary[name]["q2.5"], summary[name]["q97.5"])
        prof = result.profile.get(name)
        se = result.stderr.get(name)
        if prof and None not in prof:
            ref, kind = tuple(prof), "profile"
        elif se is not None:
            v = result.params[name]
            ref, kind = (v - 1.96 * se, v + 1.96 * se), "gauss-newton"
        else:
            out[name] = {
                "reference": None,
                "interval_95": None,
                "posterior_95": list(post),
                "disagrees": None,
                "note": "no closed fit interval to compare with",
            }
            continue
        width = max(post[1] - post[0], 1e-300)
        shift = max(abs(ref[0] - post[0]), abs(ref[1] - post[1]))
        disagrees = bool(shift > DISAGREE * width)
        note = (
            f"{kind} 95% [{ref[0]:.4g}, {ref[1]:.4g}] and posterior 95%"
            f" [{post[0]:.4g}, {post[1]:.4g}] "
            + (
                f"DISAGREE (an end differs by {shift / width:.0%} of the posterior width)"
                if disagrees
                else "agree"
            )
        )
        out[name] = {
            "reference": kind,
            "interval_95": list(ref),
            "posterior_95": list(post),
            "disagrees": disagrees,
            "note": note,
        }
    return out


def summarise(names, draws) -> dict:
    out = {}
    for j, name in enumerate(names):
        x = draws[:, :, j]
        q = np.quantile(x, [0.025, 0.5, 0.975])
        out[name] = {
            "mean": float(x.mean()),
            "sd": float(x.std(ddof=1)),
            "q2.5": float(q[0]),
            "q50": float(q[1]),
            "q97.5": float(q[2]),
            "rhat": rhat(x),
            "ess_bulk": bulk_ess(x),
        }
    return out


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


def sample(problem, result, settings: PosteriorSettings, progress=None) -> Posterior:
    """NUTS draws of the free parameters, started at the fit's optimum."""
    if not have_blackjax():
        raise InputError(f"a posterior needs the blackjax sampler: {INSTALL}")
    import blackjax
    from blackjax.adaptation.step_size import dual_averaging_adaptation
    from blackjax.mcmc.hmc import HMCState

    start = time.perf_counter()
    transform = Transform(problem.free)
    names = problem.names
    p_hat = np.array([result.params[n] for n in names])
    z_hat = transform.to_unconstrained(p_hat)
    cov = _z_covariance(problem, transform, z_hat)
    chol = np.linalg.cholesky(cov + 1e-12 * np.eye(len(z_hat)))
    logdensity = whitened(log_density(problem), z_hat, chol)

    chains, dim = settings.chains, len(z_hat)
    key = jax.random.PRNGKey(settings.seed)
    k_jitter, k_warm, k_sample = jax.random.split(key, 3)
    w0 = JITTER * jax.random.normal(k_jitter, (chains, dim))

    groups = device_groups(chains)
    run_chunk = chains_parallel(nuts_chunks(logdensity, settings), groups)
    da_init, _, da_final = dual_averaging_adaptation(settings.target_accept)
    da = jax.vmap(da_init)(jnp.full(chains, INITIAL_STEP))
    eye = jnp.broadcast_to(jnp.eye(dim), (chains, dim, dim))

    def control(step_size, imm, adapting: bool, fresh: bool):
        return {
            "step_size": step_size,
            "inverse_mass_matrix": imm,
            "adapting": jnp.full(chains, adapting),
            "fresh": jnp.full(chains, fresh),
        }

    if progress:
        progress(f"posterior: warmup, {chains} chains x {settings.warmup} steps")
    keys = jax.random.split(k_warm, chains)
    if settings.metric == "gauss-newton":
        # the step-size warmup runs in the draws' own compiled program
        def warm_report(done, out):
            if progress:
                leapfrogs = int(sum(a[2].sum() for a in out))
                seconds = time.perf_counter() - start
                progress(warmup_line(settings, done, leapfrogs, seconds))

        bare = HMCState(w0, jnp.zeros(chains), jnp.zeros_like(w0))
        ctl = control(jnp.full(chains, INITIAL_STEP), eye, True, True)
        states, da, _ = run_in_chunks(
            run_chunk, keys, bare, da, ctl, settings.warmup, warm_report
        )
        params = {"step_size": jax.vmap(da_final)(da), "inverse_mass_matrix": eye}
    else:
        # Stan's windows, blackjax's compiled scan; it reports how far it got through
        # a host callback once per NUTS step (`Reporting`), every WARMUP_REPORT_S s
        ticker = _Ticker(settings, start, progress)
        algorithm = Reporting(ticker) if progress else blackjax.nuts
        adapt = chains_parallel(window_warmup(algorithm, logdensity, dim, settings), groups)
        states, params = adapt(keys, w0)

    def draw_report(done, out):
        if progress:
            progress(
                f"posterior: {done}/{settings.samples} draws per chain,"
                f" {int(sum(a[1].sum() for a in out))} divergent,"
                f" {time.perf_counter() - start:.0f} s"
            )

    ctl = control(params["step_size"], params["inverse_mass_matrix"], False, False)
    keys = jax.random.split(k_sample, chains)
    _, _, (positions, divergent, n_steps) = run_in_chunks(
        run_chunk, keys, states, da, ctl, settings.samples, draw_report
    )
    z = z_hat + positions @ chol.T  # (chains, samples, p)
    draws = np.asarray(jax.vmap(jax.vmap(transform.to_physical))(jnp.asarray(z)))
    summary = summarise(names, draws)
    return Posterior(
        names=names,
        draws=draws,
        summary=summary,
        divergences=int(np.sum(divergent)),
        seconds=time.perf_counter() - start,
        settings=settings,
        priors={f.name: prior_text(f) for f in problem.free},
        step_size=[float(s) for s in np.asarray(params["step_size"])],
        mean_tree_steps=float(np.mean(n_steps)),
        comparison=compare_intervals(result, summary),
    )


def document(post: Posterior) -> dict:
    """The result.json `posterior` section."""
    kept = post.thinned()
    return {
        "method": post.settings.method,
        "settings": dataclasses.asdict(post.settings),
        "priors": post.priors,
        "summary": post.summary,
        "divergences": post.divergences,
        "seconds": post.seconds,
        "step_size": post.step_size,
        "mean_leapfrog_steps": post.mean_tree_steps,
        "interval_check": post.comparison,
        "draws": {n: kept[:, j].tolist() for j, n in enumerate(post.names)},
        "draws_note": (
            f"{len(kept)} of {post.draws.shape[0] * post.draws.shape[1]} draws (all chains"
            " pooled, thinned evenly), physical units"
        ),
    }


def predictive_columns(problem, draws, panels, limit: int = 100) -> dict:
    """{(experiment, column): (t, lo 2.5 %, hi 97.5 %)} of the model curve over up to
    `limit` posterior draws (one vmapped simulation per experiment)."""
    from .measurements import column

    step = max(1, math.ceil(len(draws) / limit))
    chosen = jnp.asarray(draws[::step])
    by_name = {e.name: e for e in problem.experiments}

    def curves(p):
        trajs = problem.trajectories(p)
        return {f"{e}|{c}": column(by_name[e].model, trajs[e], c)[0] for e, c in panels}, {
            e: trajs[e].t for e in {e for e, _ in panels}
        }

    ys, ts = jax.jit(jax.vmap(curves))(chosen)
    out = {}
    for e, c in panels:
        y = np.asarray(ys[f"{e}|{c}"])
        lo, hi = np.quantile(y, [0.025, 0.975], axis=0)
        out[(e, c)] = (np.asarray(ts[e])[0], lo, hi)
    return out
