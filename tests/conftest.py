"""Shared set-up for the caterjax test suite.

Float64 is enabled for the whole session (before any caterjax array is made), so the
default dtype of `simulate` is float64; tests that check float32 ask for it explicitly.
"""

from __future__ import annotations

import atexit
import collections
import itertools
import math
import os
import pathlib
import shutil
import sys
import tempfile

# The suite's time is mostly XLA compiling its many short runs (each test compiles its
# own programs), not running them, so the suite compiles with two options users' runs
# do not take: LLVM's backend optimisation level 0 and XLA's older CPU code generator
# (the fusion emitters off), which compile 1.4x (2026-12-17) and then 1.6x faster
# (tests/test_integrator.py 61 -> 38 s, the whole suite 9:17-11:05 -> 7:04,
# 2026-12-23). The operations are the same (no fast-math in either); results agree to
# rounding (a default 6 s crawl's positions within 1.1e-16 m). The older generator
# runs a batched float32 step 2.5x slower (docs/numerics_log.md (viii)), so users keep
# XLA's defaults. Which rounding a program gets depends on how it is compiled, so the
# tests of claims that two programs give bitwise the same numbers (marked
# `compiled_as_users`) run in a process of their own with the caller's XLA options
# alone. Set before jax starts its backend; flags the caller set in XLA_FLAGS are kept
# and, coming later, win.
_USERS_FLAGS = "CATERJAX_TEST_USERS_XLA_FLAGS"
_AS_USERS = "CATERJAX_TEST_AS_USERS"
if _USERS_FLAGS not in os.environ:  # the first process: the caller's options
    os.environ[_USERS_FLAGS] = os.environ.get("XLA_FLAGS", "")
if os.environ.get(_AS_USERS) != "1":
    os.environ["XLA_FLAGS"] = " ".join(
        [
            "--xla_backend_optimization_level=0",
            "--xla_cpu_use_fusion_emitters=false",
            os.environ[_USERS_FLAGS],
        ]
    ).strip()

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)

# The command line caches compiled programs on disk (default ~/.cache/caterjax): the
# suite keeps its cache in a temporary folder of its own, never in the user's home, and
# removes it at the end. The first process to import this file (pytest's, before it
# starts the xdist workers) makes the folder; the workers inherit it and cache every
# program they compile there from their start (the command line, in a worker or in a
# process a test starts, uses it too), so a program that another worker or an earlier
# test compiled is read, not compiled again. Measured (2026-12-18, the whole suite,
# `-n 2 --dist loadfile`, on this shared 2-core machine): 11:24 wall, 21.1 CPU-minutes
# with a cache per worker that only the command line's tests filled; 8:45 and 10:08
# wall, 16.4 and 18.8 CPU-minutes with this one.
_CACHE = "CATERJAX_TEST_CACHE_DIR"
if _CACHE not in os.environ:  # the first process: it makes the folder and removes it
    os.environ[_CACHE] = tempfile.mkdtemp(prefix="caterjax-test-cache-")
    atexit.register(shutil.rmtree, os.environ[_CACHE], True)
os.environ["CATERJAX_CACHE_DIR"] = os.environ[_CACHE]
jax.config.update("jax_compilation_cache_dir", os.environ[_CACHE])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
from hypothesis import HealthCheck, settings  # noqa: E402
from hypothesis.configuration import set_hypothesis_home_dir  # noqa: E402

# The property tests (tests/test_cli_errors.py) are part of the gate every commit must
# pass, so by default they draw the same examples on every run (derandomize) and keep
# no example database: a new example found at random in CI would fail a commit that
# changed nothing it tests. New examples are looked for on purpose, with
# `pytest tests/test_cli_errors.py --hypothesis-profile=explore` (1,000 random examples
# per test; a failure is printed as the @example that reproduces it, which then joins
# the test). Hypothesis keeps its files in the suite's temporary folder, not in
# .hypothesis/ of the working directory.
_COMMON = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
settings.register_profile(
    "gate", derandomize=True, database=None, max_examples=40, **_COMMON
)
settings.register_profile("explore", max_examples=1000, **_COMMON)
settings.load_profile("gate")
set_hypothesis_home_dir(os.path.join(os.environ[_CACHE], "hypothesis"))

# tests/reference.py (the independent scipy implementation) is imported as `reference`.
sys.path.insert(0, str(pathlib.Path(__file__).parent))

G = 9.81  # m/s^2, docs/model.md


def _as_floats(params) -> dict:
    """Parameters by name as floats (numpy arrays for per-segment values)."""
    out = {}
    for name, value in params.as_dict().items():
        arr = np.asarray(value, dtype=float)
        out[name] = float(arr) if arr.ndim == 0 else arr
    return out


def _observed_order(errors, ratio: float = 2.0) -> list[float]:
    """Observed convergence orders log(e_k / e_{k+1}) / log(ratio) of a step ladder."""
    return [math.log(a / b) / math.log(ratio) for a, b in itertools.pairwise(errors)]


@pytest.fixture(scope="session")
def as_floats():
    """Function: caterjax params -> dict of floats, the input of tests/reference.py."""
    return _as_floats


@pytest.fixture(scope="session")
def observed_order():
    """Function: errors at dt, dt/2, dt/4, ... -> list of observed orders."""
    return _observed_order


@pytest.fixture(autouse=True)
def _no_default_spot_check(monkeypatch):
    """Sweeps in this process default to no spot check (`[sweep] spot_check = 0`).

    The spot check compiles two more programs per sweep (measured 2026-12-18: the sweep,
    CLI, design and toy-model tests 69 -> 113 s with it), and only tests/test_spot_check.py
    is about it: its specs ask for it by name, and its test of the default restores it.
    Processes a test starts (the multi-process sweep) keep the default of 8.
    """
    from caterjax.design import spec

    monkeypatch.setattr(spec, "SPOT_DESIGNS", 0)


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "compiled_as_users: the test runs in a process of its own compiled with the"
        " caller's XLA options alone (see the top of tests/conftest.py)",
    )
    if hasattr(config.option, "loadscopereorder"):  # xdist: files in our order
        config.option.loadscopereorder = False


# Each file's share of the suite's summed time, in thousandths (about its seconds on a
# quiet machine), from two whole runs of the README's command on 2026-12-25. With
# `--dist loadfile` a worker takes the next file when it has 2 tests or fewer left,
# in the order of the collection; xdist's own order, most tests first, handed out
# the files of few but slow tests last (tests/test_planar_accuracy.py: 2 tests, 36;
# tests/test_gradcheck.py: 7 tests, 32), and one worker ran on alone at the end
# (measured: the workers' summed times 955 and 898 s, the run 978 s). Heaviest first,
# the last files are short and the workers end together. A file not listed weighs
# its number of tests (the suite's mean is about 0.9 s a test).
FILE_WEIGHTS = {
    "test_gradients.py": 131, "test_design_opt.py": 128, "test_posterior.py": 66,
    "test_sweep.py": 65, "test_integrator.py": 64, "test_error_estimate.py": 59,
    "test_planar.py": 51, "test_programme.py": 36, "test_planar_accuracy.py": 36,
    "test_crawl.py": 35, "test_gradcheck.py": 32, "test_fitting.py": 30,
    "test_compare_predict.py": 21, "test_sweep_distributed.py": 20,
    "test_exact_flow.py": 20, "test_numerical_error.py": 19, "test_tolerance.py": 18,
    "test_lockstep.py": 17, "test_cli.py": 16, "test_cli_errors.py": 15,
    "test_uncertainty.py": 15, "test_levenberg_marquardt.py": 14,
    "test_spot_check.py": 14, "test_trace_realities.py": 11, "test_lift.py": 11,
    "test_fit_report.py": 9, "test_stops.py": 9, "test_measurements.py": 6,
    "test_trajectory.py": 6, "test_optimizer.py": 5, "test_gait.py": 5,
    "test_march.py": 4, "test_smoothing.py": 2, "test_thermal.py": 2,
    "test_traces.py": 1, "test_recipe.py": 1, "test_toy_model.py": 1,
    "test_figures.py": 1, "test_screening.py": 1, "test_params.py": 0,
    "test_compile_ahead.py": 0, "test_files.py": 0,
}  # fmt: skip


def pytest_collection_modifyitems(config, items):
    """Files heaviest first (FILE_WEIGHTS), each file's tests in their own order."""
    counts = collections.Counter(item.path.name for item in items)

    def heaviest_first(item):
        name = item.path.name
        return -FILE_WEIGHTS.get(name, counts[name]), str(item.path)

    items.sort(key=heaviest_first)


@pytest.hookimpl(tryfirst=True)
def pytest_pyfunc_call(pyfuncitem):
    """A `compiled_as_users` test runs again in a pytest process of its own, with the
    caller's XLA options, and passes where that process passes."""
    if os.environ.get(_AS_USERS) == "1" or not pyfuncitem.get_closest_marker(
        "compiled_as_users"
    ):
        return None
    import subprocess

    env = {**os.environ, _AS_USERS: "1", "XLA_FLAGS": os.environ[_USERS_FLAGS]}
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"]
    done = subprocess.run(
        [*command, "-p", "no:xdist", pyfuncitem.nodeid],
        cwd=pyfuncitem.config.rootpath,
        env=env,
        capture_output=True,
        text=True,
        check=False,
        timeout=900,
    )
    if done.returncode != 0:
        pytest.fail(f"in a process compiled as users' runs:\n{done.stdout[-6000:]}", False)
    return True
