"""The posterior (NUTS, blackjax): coverage of a known truth, diagnostics, the two prior
conventions, and the recipe's posterior field refused in one line."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from recipes import GOOD_TRACE, LIFT_RECIPE
from test_toy_model import Oscillator, OscParams, exact

import caterjax as cj
from caterjax.cli.main import main
from caterjax.inference import nuts
from caterjax.inference.mcmc_diagnostics import bulk_ess, rhat
from caterjax.inference.posterior import PosteriorSettings, sample

pytest.importorskip("blackjax")

T = np.linspace(0.1, 3.0, 30)


def _problem(free, sigma, seed=0):
    data = exact(6.0, 0.1, 1.0, 1.0, T)
    data = data + np.random.default_rng(seed).normal(0.0, sigma, T.shape)
    exp = cj.Experiment("osc", Oscillator(), OscParams(), t_end=3.0, dt=1e-2)
    trace = cj.TraceMeasurement("osc", "x", T, data, np.full_like(T, sigma), "x")
    return cj.Problem((exp,), (trace,), tuple(free))


@pytest.fixture(scope="module")
def registered():
    cj.register(Oscillator)
    yield Oscillator
    cj.models.unregister(Oscillator.name)


def _fit_and_sample(problem, samples=400, **settings):
    result = cj.identify(problem, cj.Settings(starts=2, profile=False))
    settings = {"warmup": 300, "chains": 2, **settings}
    post = sample(problem, result, PosteriorSettings(samples=samples, **settings))
    return result, post


@pytest.mark.parametrize(
    "settings", [{}, {"metric": "gauss-newton", "warmup": 100}], ids=["adapt", "gn"]
)
def test_credible_intervals_contain_the_truth_and_chains_mix(registered, settings):
    problem = _problem(
        [cj.FreeParameter("k", 5.0, 1.0, 20.0), cj.FreeParameter("c", 0.2, 0.0)], 0.02
    )
    result, post = _fit_and_sample(problem, **settings)
    assert post.divergences == 0
    for name, truth in (("k", 6.0), ("c", 0.1)):
        q = post.summary[name]
        assert q["q2.5"] < truth < q["q97.5"], (name, q)
        assert q["rhat"] <= 1.01, (name, q)
        assert q["ess_bulk"] > 100, (name, q)
        # a well-determined, nearly linear problem: Gauss-Newton and posterior agree
        assert post.comparison[name]["disagrees"] is False


def test_on_a_misfit_the_posterior_is_widened_as_the_fit_intervals_are(registered):
    """Stated sigmas 10x too small: the fit's chi^2 test finds a misfit and widens its
    intervals by sqrt(chi^2/dof) ~ 10; the posterior takes the sigmas as too small by
    that factor too, so the two agree (at the stated sigmas it was ~10x narrower)."""
    data = exact(6.0, 0.1, 1.0, 1.0, T) + np.random.default_rng(0).normal(
        0.0, 0.02, T.shape
    )
    exp = cj.Experiment("osc", Oscillator(), OscParams(), t_end=3.0, dt=1e-2)
    trace = cj.TraceMeasurement("osc", "x", T, data, np.full_like(T, 0.002), "x")
    free = (cj.FreeParameter("k", 5.0, 1.0, 20.0), cj.FreeParameter("c", 0.2, 0.0))
    problem = cj.Problem((exp,), (trace,), free)
    result, post = _fit_and_sample(problem, metric="gauss-newton", warmup=100)
    assert result.misfit.misfit and 5 < result.misfit.scale < 20
    assert post.sigma_scale == result.misfit.scale
    for name in ("k", "c"):
        assert post.comparison[name]["disagrees"] is False, post.comparison[name]
        width = post.summary[name]["q97.5"] - post.summary[name]["q2.5"]
        assert width == pytest.approx(2 * 1.96 * result.stderr[name], rel=0.25)


@pytest.mark.parametrize("metric", ["adapt", "gauss-newton"])
def test_the_warmup_reports_progress(registered, monkeypatch, metric):
    monkeypatch.setattr(nuts, "WARMUP_REPORT_S", 0.0)  # a line per NUTS step
    problem = _problem([cj.FreeParameter("k", 5.0, 1.0, 20.0)], 0.02)
    result = cj.identify(problem, cj.Settings(starts=1, profile=False))
    lines = []
    settings = PosteriorSettings(samples=10, warmup=20, chains=2, metric=metric)
    sample(problem, result, settings, lines.append)
    warm = [
        line for line in lines if line.startswith("posterior: warmup ") and "/20" in line
    ]
    # "adapt": a line per NUTS step (all chains); "gauss-newton" (the draws' compiled
    # program): a line per chunk of CHUNK steps; the last one at the end of the warmup
    assert len(warm) >= (20 if metric == "adapt" else 1), lines[:3]
    assert warm[-1].startswith("posterior: warmup 20/20 steps per chain (2 chains),")
    # NUTS takes at least one leapfrog step per warmup step and chain
    leapfrogs = int(warm[-1].split("), ")[1].split(" leapfrog")[0].replace(",", ""))
    assert leapfrogs >= 2 * 20
    assert lines[-1].startswith("posterior: 10/10 draws per chain")


@pytest.mark.parametrize("metric", ["adapt", "gauss-newton"])
def test_every_chunk_of_draws_reuses_one_compiled_program(registered, monkeypatch, metric):
    # a weakly typed input (a Python number's) makes jit compile the chunk again (16-17
    # s each on the synthetic crawl, measured): every call must see the same types
    from caterjax.inference import posterior

    seen, parallel = [], posterior.chains_parallel

    def recording(fn, groups):
        run = parallel(fn, groups)

        def call(*args):
            seen.append(
                tuple((a.shape, a.dtype, a.weak_type) for a in jax.tree.leaves(args))
            )
            return run(*args)

        return call

    monkeypatch.setattr(nuts, "CHUNK", 10)
    monkeypatch.setattr(posterior, "chains_parallel", recording)
    problem = _problem([cj.FreeParameter("k", 5.0, 1.0, 20.0)], 0.02)
    result = cj.identify(problem, cj.Settings(starts=1, profile=False))
    sample(
        problem, result, PosteriorSettings(samples=30, warmup=20, chains=2, metric=metric)
    )
    chunk_calls = [s for s in seen if len(s) > 2]  # the chunk, not the window warmup
    assert len(chunk_calls) == (5 if metric == "gauss-newton" else 3)
    assert len(set(chunk_calls)) == 1, set(chunk_calls)


def _grid_mean(problem, log_prior_of_k, lo, hi):
    k = np.linspace(lo, hi, 4001)[1:-1]
    chi2 = np.asarray(jax.vmap(lambda x: jnp.sum(problem.residuals(x[None]) ** 2))(k))
    logp = -0.5 * chi2 + log_prior_of_k(k)
    w = np.exp(logp - logp.max())
    return float(np.sum(w * k) / np.sum(w))


@pytest.mark.parametrize(
    "prior, lo, hi, log_prior_of_k",
    [
        # none given: flat in z = logit((k - 4)/(8 - 4)), i.e. ~ 1/((k - 4)(8 - k)) in k
        (None, 4.0, 8.0, lambda k: -np.log((k - 4.0) * (8.0 - k))),
        # explicit: exactly normal in k within the bounds (the sampler adds log|dk/dz|)
        (("normal", 6.3, 0.1), 5.0, 7.0, lambda k: -0.5 * ((k - 6.3) / 0.1) ** 2),
    ],
)
def test_priors_behave_as_documented(registered, prior, lo, hi, log_prior_of_k):
    # noisy data: the prior matters, the posterior mean shows which one was used
    free = [cj.FreeParameter("k", 6.0, lo, hi, prior=prior)]
    problem = _problem(free, 0.3, seed=3)
    # the metric changes how the chains move, not the density they sample; the
    # Gauss-Newton one needs no adaptation windows (this test took 17 s with them)
    _, post = _fit_and_sample(problem, samples=600, metric="gauss-newton", warmup=100)
    expected = _grid_mean(problem, log_prior_of_k, lo, hi)
    q = post.summary["k"]
    assert q["rhat"] <= 1.01
    mc_error = q["sd"] / math.sqrt(q["ess_bulk"])
    assert abs(q["mean"] - expected) < 4 * mc_error + 1e-3, (q, expected)


def test_diagnostics_flag_chains_that_disagree():
    rng = np.random.default_rng(0)
    good = rng.normal(size=(4, 500))
    assert rhat(good) < 1.01
    assert 1500 < bulk_ess(good) < 2600
    bad = good + np.array([0.0, 0.0, 0.0, 3.0])[:, None]
    assert rhat(bad) > 1.1


@pytest.mark.parametrize(
    "fit, prior, words",
    [
        ('posterior = { method = "mcmc" }', "", "method"),
        ("posterior = { chain = 2 }", "", "chain"),
        ("posterior = { samples = 0 }", "", "samples"),
        ("posterior = { target_accept = 1.0 }", "", "target_accept"),
        ("posterior = { target_accept = 0.3 }", "", "0.5 to below 1"),
        ('posterior = { metric = "diag" }', "", "adapt, gauss-newton"),
        ("posterior = 3", "", "posterior"),
        ("", "prior = { normal = [1.9] }", "prior"),
        ("", "prior = { cauchy = [1.9, 0.1] }", "prior"),
        ("", "prior = { lognormal = [-1.0, 0.1] }", "median"),
        # until 2026-12-25 run: the posterior was the prior's far tail, on a bound
        (
            "",
            "prior = { normal = [50.0, 0.1] }",
            "of its mass within M_max's bounds [1.6, 5]",
        ),
        ("", "prior = { lognormal = [0.01, 0.1] }", "0 of its mass within"),
    ],
)
def test_a_bad_posterior_or_prior_field_is_one_line(tmp_path, capsys, fit, prior, words):
    (tmp_path / "trace.csv").write_text(GOOD_TRACE)
    recipe = tmp_path / "r.toml"
    recipe.write_text(
        LIFT_RECIPE.replace("[free.M_max]", f"[fit]\n{fit}\n[free.M_max]").replace(
            "upper = 5.0", f"upper = 5.0\n{prior}"
        )
    )
    assert main(["fit", str(recipe), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
    assert not (tmp_path / "out").exists()


DEVICE_GROUPS = """
import sys
sys.path.insert(0, {tests!r})
import jax, numpy as np
jax.config.update("jax_enable_x64", True)
import caterjax as cj
from caterjax.inference import posterior
from test_posterior import _problem
from test_toy_model import Oscillator
assert jax.local_device_count() == 2
cj.register(Oscillator)
problem = _problem([cj.FreeParameter("k", 5.0, 1.0, 20.0)], 0.02)
result = cj.identify(problem, cj.Settings(starts=1, profile=False))
settings = posterior.PosteriorSettings(samples=20, warmup=30, chains=4)
assert posterior.device_groups(4) == 2 and posterior.device_groups(3) == 1
split = posterior.sample(problem, result, settings).draws
posterior.device_groups = lambda chains: 1
together = posterior.sample(problem, result, settings).draws
print(float(np.max(np.abs(split - together) / np.abs(together))))
"""


def test_chains_split_over_devices_give_the_same_draws(tmp_path):
    """4 chains on 2 devices (2 each, in parallel) and on one device draw the same
    numbers: each chain's NUTS does not depend on which chains share its device."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = DEVICE_GROUPS.format(tests=str(Path(__file__).parent))
    flags = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    env = {**os.environ, "XLA_FLAGS": flags}  # conftest's flags kept
    out = subprocess.run(
        [sys.executable, "-c", script],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    # vmapped over 2 or 4 chains XLA rounds differently, and NUTS carries it along
    # the chain (measured 5.7e-10 after 30 + 20 steps); a chain given another's key
    # or state would differ by O(1)
    assert float(out.stdout.strip().splitlines()[-1]) < 1e-6


def test_the_interval_check_says_when_the_chains_did_not_move():
    """Found 2026-12-25: with a prior of sd 1e-300 every step diverged, the draws were
    all one value, and the check read "an end differs by 3196072730...% (a number of
    300 digits) of the posterior width"; a large shift is now in times."""
    from types import SimpleNamespace

    from caterjax.inference.posterior import compare_intervals

    fit = SimpleNamespace(
        names=("a", "b", "c"),
        profile={"a": (1.59, 1.65), "b": (1.59, 1.65), "c": (1.59, 1.65)},
        stderr={},
        params={},
    )
    summary = {
        "a": {"q2.5": 1.624, "q97.5": 1.624},
        "b": {"q2.5": 1.62, "q97.5": 1.6202},
        "c": {"q2.5": 1.60, "q97.5": 1.63},
    }
    notes = {k: v["note"] for k, v in compare_intervals(fit, summary).items()}
    assert notes["a"].endswith(
        "DISAGREE (the posterior interval has no width: the chains did not move)"
    )
    assert notes["b"].endswith("DISAGREE (an end differs by 150 times the posterior width)")
    assert notes["c"].endswith("DISAGREE (an end differs by 67% of the posterior width)")


@pytest.mark.parametrize(
    "kind, a, b, lower, upper",
    [
        ("normal", 1.9, 0.1, 1.6, 5.0),
        ("normal", 0.0, 1.0, 0.0, math.inf),  # a half-normal
        ("normal", 6.0, 0.1, 1.6, 5.0),  # far beyond the upper bound (7.6e-24)
        ("normal", -30.0, 2.0, 1.6, 5.0),  # far below the lower bound
        ("lognormal", 2.0, 0.5, 0.0, 3.0),
        ("lognormal", 1e3, 0.2, 1.0, 10.0),
    ],
)
def test_prior_mass_is_scipys(kind, a, b, lower, upper):
    """The share of a prior within its bounds, against scipy's distributions (far
    tails included: relative 1e-9, where 1 - cdf would round to 0)."""
    from scipy import stats

    from caterjax.inference.priors import prior_mass

    dist = stats.norm(a, b) if kind == "normal" else stats.lognorm(b, scale=a)
    expected = (
        (dist.sf(lower) - dist.sf(upper))
        if dist.cdf(lower) > 0.5
        else (dist.cdf(upper) - dist.cdf(lower))
    )
    assert expected > 0
    assert prior_mass(kind, a, b, lower, upper) == pytest.approx(expected, rel=1e-9)
