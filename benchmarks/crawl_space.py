"""The benchmarks' task: the 6 s two-segment instant crawl over random designs with
k_E_hot, k_C_hot in [5, 20] N/m, delta_E in [0.05, 0.15] m and mu_off in [0.05, 0.2]
(other parameters default), its positions saved every SAMPLE s and held to TOL.
Shared by the benchmarks here, with their option check."""

from __future__ import annotations

import argparse

import numpy as np

TOL = 1e-4  # m
SAMPLE = 0.1  # s, spacing of the saved samples (the error estimate compares them)
NAMES = ("k_E_hot", "k_C_hot", "delta_E", "mu_off")
RANGES = ((5.0, 20.0), (5.0, 20.0), (0.05, 0.15), (0.05, 0.2))  # N/m, N/m, m, -


def designs(n: int, seed: int = 0) -> np.ndarray:
    """n random designs (n, 4), uniform in RANGES, columns in NAMES order."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(lo, hi, n) for lo, hi in RANGES])


def columns(rows: np.ndarray, dtype=None) -> dict:
    """The designs (n, 4) as {name: (n,) array} in NAMES order, for CrawlParams.replace."""
    import jax.numpy as jnp

    return {k: jnp.asarray(rows[:, j], dtype) for j, k in enumerate(NAMES)}


def count_options(doc: str, **defaults: int):
    """The parsed command line of a benchmark whose options are counts (--name N, each
    >= 1, with these defaults); its description is the first paragraph of doc."""
    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    for name, default in defaults.items():
        parser.add_argument(f"--{name}", type=int, default=default)
    args = parser.parse_args()
    positive_counts(parser, args, defaults)
    return args


def positive_counts(parser, args, names) -> None:
    """parser.error (exit 2, one line) unless every option in `names` is >= 1."""
    for name in names:
        value = getattr(args, name)
        if value < 1:
            parser.error(f"--{name} = {value} is not allowed: it must be >= 1")
