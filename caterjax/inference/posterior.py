"""The posterior of the free parameters, sampled with NUTS (blackjax, optional extra).

log p(z | data) = -1/2 |r(p(z))|^2 / s^2 + log prior(z)   in the unconstrained z of
`optim.bounds.Transform`, with r the problem's weighted residuals. The gradient of the
first term is J^T r from forward-mode sensitivities (`optim.engine.least_squares_loss`),
never reverse mode through the simulator's scan. s = 1, except when the fit's chi^2 test
found a misfit: then s = sqrt(chi^2/dof), the factor the fit's standard errors and
profiles were widened by (`uncertainty.misfit_test`), i.e. the sigmas taken as too small
by that common factor, so that the posterior and the intervals it is checked against
rest on the same reading of the data.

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
(`nuts.nuts_chunks`, the draws' own compiled program): on the synthetic crawl, 2.95 instead
of 4.00 leapfrog steps per draw and a higher ESS (fit/README.md "The posterior"). The
chains run vmapped, split over the local devices where there are several
(`nuts.chains_parallel`).
Diagnostics (rank-normalised split R-hat, bulk ESS; `mcmc_diagnostics`) follow Vehtari et
al. (2021); the priors in z: `priors`.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from ..optim.bounds import Transform
from ..optim.engine import least_squares_loss
from .mcmc_diagnostics import summarise
from .nuts import (
    INITIAL_STEP,
    Reporting,
    Ticker,
    chains_parallel,
    device_groups,
    nuts_chunks,
    run_in_chunks,
    warmup_line,
    window_warmup,
)
from .priors import log_jacobian, log_prior, prior_text

INSTALL = "pip install 'caterjax[bayes]'"
METHODS = ("nuts",)
# the warmup's metric: "adapt" (Stan's windows adapt a dense mass matrix and the step
# size) or "gauss-newton" (the fit's Gauss-Newton covariance is the metric, identity in
# the whitened coordinates; the warmup adapts the step size only, by dual averaging)
METRICS = ("adapt", "gauss-newton")
MAX_DRAWS_KEPT = 1000  # draws stored in result.json (thinned), all chains together
JITTER = 0.1  # start jitter, in Gauss-Newton standard deviations (z)
DISAGREE = 0.25  # interval ends differing by more than this x the posterior width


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


def sigma_scale(result) -> float:
    """s of the likelihood: sqrt(chi^2/dof) on a misfit (the fit's widening), else 1."""
    misfit = result.misfit
    return float(misfit.scale) if misfit is not None and misfit.misfit else 1.0


def log_density(problem, scale: float = 1.0):
    """z (p,) -> log posterior (up to a constant), the sigmas times `scale`; its
    gradient by forward mode."""
    transform = Transform(problem.free)
    loss = least_squares_loss(problem.fit_residuals)
    aux = jnp.zeros(2 * len(problem.free))
    prior = log_prior(problem.free, transform)

    def fn(z):
        value = -loss(z, aux) / scale**2 + prior(z)
        return jnp.where(jnp.isfinite(value), value, -jnp.inf)

    return fn


def whitened(logdensity, z_hat, chol):
    """The log density in w = chol^-1 (z - z_hat) (up to the constant log|chol|)."""
    z_hat, chol = jnp.asarray(z_hat), jnp.asarray(chol)

    def fn(w):
        return logdensity(z_hat + chol @ w)

    return fn


def _z_covariance(problem, transform, z_hat, scale):
    """Gauss-Newton covariance in z at the optimum (pseudo-inverse where singular), the
    sigmas times `scale`."""
    p_hat = transform.to_physical(jnp.asarray(z_hat))
    _, J = problem.jacobian(p_hat)
    dpdz = jnp.exp(log_jacobian(transform, jnp.asarray(z_hat)))
    Jz = np.asarray(J) * np.asarray(dpdz)[None, :] / scale
    hess = Jz.T @ Jz + 1e-8 * np.eye(len(z_hat))
    cov = np.linalg.pinv(hess)
    cov = 0.5 * (cov + cov.T)
    w, v = np.linalg.eigh(cov)
    w = np.clip(w, 1e-12, 1e2)  # a flat direction: at most 10 z units
    return (v * w) @ v.T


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
    sigma_scale: float = 1.0  # the sigmas' factor in the likelihood (sigma_scale())

    def thinned(self, limit: int = MAX_DRAWS_KEPT) -> np.ndarray:
        """(k, p) draws, all chains pooled, thinned evenly to at most `limit`."""
        flat = self.draws.reshape(-1, self.draws.shape[-1])
        step = max(1, math.ceil(len(flat) / limit))
        return flat[::step]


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
        # chains that never moved have an interval of no width, and the shift in its
        # percent was a 300-digit number (until 2026-12-25)
        if post[1] <= post[0]:
            why = "the posterior interval has no width: the chains did not move"
        elif shift / width < 100:
            why = f"an end differs by {shift / width:.0%} of the posterior width"
        else:
            why = f"an end differs by {shift / width:.3g} times the posterior width"
        note = (
            f"{kind} 95% [{ref[0]:.4g}, {ref[1]:.4g}] and posterior 95%"
            f" [{post[0]:.4g}, {post[1]:.4g}] "
            + (f"DISAGREE ({why})" if disagrees else "agree")
        )
        out[name] = {
            "reference": kind,
            "interval_95": list(ref),
            "posterior_95": list(post),
            "disagrees": disagrees,
            "note": note,
        }
    return out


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
    scale = sigma_scale(result)
    cov = _z_covariance(problem, transform, z_hat, scale)
    chol = np.linalg.cholesky(cov + 1e-12 * np.eye(len(z_hat)))
    logdensity = whitened(log_density(problem, scale), z_hat, chol)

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
        group = f"{chains} chain{'s' if chains != 1 else ''}"  # "1 chains" until 12-25
        progress(f"posterior: warmup, {group} x {settings.warmup} steps")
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
        ticker = Ticker(settings, start, progress)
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
        sigma_scale=scale,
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
        "sigma_scale": post.sigma_scale,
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
