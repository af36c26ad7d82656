"""Convergence diagnostics of MCMC draws (numpy): rank-normalised split R-hat and the
bulk effective sample size, following Vehtari et al. (2021), "Rank-normalization,
folding, and localization: an improved R-hat for assessing convergence of MCMC", and
the per-parameter summary of a posterior's draws."""

from __future__ import annotations

import math
import statistics

import numpy as np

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
