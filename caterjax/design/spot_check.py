"""A sweep's spot check: a few of its designs re-run against a float64 reference at a
sixteenth of their step, so that the sweep states the true error of a sample beside its
estimates.

The step-doubling estimate (`err_est`) compares two runs of the same program, so it
cannot see an error both share. Such an error happened: until 2026-12-18 the exact
flow's float32 clamp put one design in 100 of the benchmark's space 1.2e-4 m off at
every step while its estimate said 2.1e-6 m (docs/model.md 8.6). A float64 run at
dt_used / REFINEMENT has neither the float32 rounding nor, to 1/REFINEMENT^p of it,
the step's error: measured (2026-12-18, 12 random 2 s crawls at 2e-3 s, float64)
within 1.1 % (ARS(2,2,2)) and 0.6 % (exact_flow) of the error against a 256x finer
run; with dt_used / 4 ARS(2,2,2)'s reference was itself too coarse.

For each checked design: its run as the sweep made it (the sweep's dtype, scheme and
step, its parameters rounded to the sweep's dtype, in the batched layout), and the
reference, saved at the same times. `error` is the max over the saved samples and
coordinates of their difference (m or rad), the quantity err_est estimates; a design
whose err_est is below it is `missed`. In float32 a run's error includes its rounding,
which differs between layouts (a single `simulate` against the batch): on the 12
designs up to 80 % of the error with ARS(2,2,2) (stick-slip amplifies it), 44 % with
exact_flow; the sweep's own run may differ from the re-run in the same way.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from ..solvers.integrate import simulate_batch
from ..solvers.schemes import SCHEMES
from . import metrics

SPOT_DESIGNS = 8  # designs a sweep checks by default ([sweep] spot_check)
REFINEMENT = 16  # the reference's step is the design's dt_used / REFINEMENT


def check_spot_check(field: str, value) -> int:
    """A spot-check size: an int >= 0 (0: none); InputError naming field otherwise."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InputError(
            f"{field} = {value!r} is not allowed: give a whole number of designs >= 0"
            " (0 turns the spot check off)"
        )
    return value


@dataclasses.dataclass(frozen=True)
class SpotCheck:
    """The checked designs (their `design` numbers in the table), each one's error
    against the reference and its err_est (m or rad), and the reference's step
    factor."""

    designs: tuple[int, ...]
    error: tuple[float, ...]
    err_est: tuple[float, ...]
    refinement: int = REFINEMENT

    @property
    def missed(self) -> tuple[int, ...]:
        """The designs whose err_est is below their error (the estimate missed)."""
        pairs = zip(self.designs, self.error, self.err_est, strict=True)
        return tuple(d for d, e, est in pairs if not est >= e)

    def to_json(self, unit: str = "") -> dict:
        """The record sweep.json keeps ("spot_check"); unit: err_est's."""
        return {
            "designs": list(self.designs),
            "error": list(self.error),
            "err_est": list(self.err_est),
            "reference": f"float64 at dt_used / {self.refinement}",
            "max_error": max(self.error),
            "missed": list(self.missed),
            "unit": unit,
        }


def summary(record: dict) -> str:
    """One line on a spot check's record (`SpotCheck.to_json`, sweep.json's
    "spot_check"; {"skipped": why} when the reference was too long a run)."""
    if "skipped" in record:
        return f"spot check skipped: {record['skipped']}"
    pairs = zip(record["error"], record["err_est"], strict=True)
    # a design that did not move (error and err_est 0) is bounded, not infinitely off
    ratio = max(e / est if est > 0 else (0.0 if e == 0 else np.inf) for e, est in pairs)
    head = (
        f"spot check: {len(record['designs'])} random ok"
        f" design{'s' if len(record['designs']) != 1 else ''} re-run in"
        f" {record['reference']}: error at most {record['max_error']:.2g}"
        f" {record['unit']}, at most {ratio:.2g}x its err_est ({record['seconds']:.1f} s)"
    )
    missed = record["missed"]
    if not missed:
        return f"{head}; err_est bounded every one"
    return (
        f"{head}; err_est MISSED on {len(missed)} (design"
        f" {', '.join(map(str, missed))}): this sweep's err_est understates its error"
        " (sweeps/README.md, Spot check)"
    )


@dataclasses.dataclass(frozen=True)
class SpotCheckRun:
    """Progress event: a group of the spot check's designs (one n_segments and step)
    about to be re-run against its reference (str() is a one-line report): a
    reference at a sixteenth of a refined step can take minutes."""

    index: int  # 1-based, of the groups
    of: int
    designs: int
    dt: float  # s, the group's dt_used
    steps: int  # the reference run's steps

    def __str__(self) -> str:
        return (
            f"sweep: spot check {self.index}/{self.of}: re-running {self.designs}"
            f" design(s) run at dt_used {self.dt:.3g} s in float64 at dt_used /"
            f" {REFINEMENT} ({self.steps:,} steps)"
        )


def spot_check(spec, table: dict, count: int, progress=None) -> SpotCheck | None:
    """Re-run `count` random ok designs of a sweep's table (columns by name, as
    `run_sweep` returns) against the float64 reference; None when no design is ok or
    count is 0. The designs are drawn with the spec's seed, so a rerun checks the same
    ones. `progress`, if given, is called with a `SpotCheckRun` before each group of
    designs that share a step."""
    ok = np.flatnonzero(np.asarray(table["ok"]) == 1)
    if count == 0 or ok.size == 0:
        return None
    rng = np.random.default_rng([spec.seed, 0x5C07])
    rows = np.sort(rng.choice(ok, size=min(count, ok.size), replace=False))
    dtype = jnp.dtype(spec.dtype)
    designs, errors, estimates = [], [], []
    groups = {(int(table["n_segments"][r]), float(table["dt_used"][r])) for r in rows}
    for index, (n_segments, dt) in enumerate(sorted(groups), 1):
        group = [
            r
            for r in rows
            if (table["n_segments"][r], table["dt_used"][r]) == (n_segments, dt)
        ]
        if progress:
            steps = round(spec.setup.t_end / dt) * REFINEMENT
            progress(SpotCheckRun(index, len(groups), len(group), dt, steps))
        # each group padded to a power of two designs (repeating its last), at most
        # the count checked: the steps of one n_segments run one program per size
        # (simulate_batch's substeps), and a group of the finest steps, the costly
        # ones, is not run count times. Measured (2026-12-24, cold compilation cache,
        # --tol 1e-3 / 1e-5): sweeps/planar_roll_time.toml's 6 designs in 5 groups of
        # 1-2, every group padded to 6 before: 160.4 -> 46.3 s; crawl_stroke_stiffness's
        # 8 in groups of 5, 1, 1, 1 (one more size to compile) 8.3-9.1 -> 9.2-11.6 s
        size = min(1 << (len(group) - 1).bit_length(), rows.size)
        padded = group + group[-1:] * (size - len(group))
        values = {n: np.asarray(table[n][padded]).astype(dtype) for n in spec.names}
        error = _errors(spec, n_segments, dt, values, dtype)[: len(group)]
        designs += [int(table["design"][r]) for r in group]
        errors += error.tolist()
        estimates += [float(table["err_est"][r]) for r in group]
    order = np.argsort(designs)
    return SpotCheck(
        tuple(designs[i] for i in order),
        tuple(errors[i] for i in order),
        tuple(estimates[i] for i in order),
    )


def _errors(spec, n_segments: int, dt: float, values: dict, dtype) -> np.ndarray:
    """Max |q - q_ref| (m or rad) per design of one n_segments and step."""
    setup = spec.setup
    model = setup.model(n_segments)
    params = setup.with_values(setup.base_params(), values)
    # the step the sweep asked for (dt_used is t_end / steps, at most that: setup.dt
    # split into 2^level) and the save interval of the first level: its samples, which
    # err_est compared
    substeps = 2 ** round(np.log2(setup.dt / dt))
    k = metrics.save_every(setup.dt, setup.metric_dt)
    scheme = SCHEMES[spec.scheme]
    run = simulate_batch(
        model,
        params,
        setup.t_end,
        setup.dt,
        save_every=k,
        dtype=dtype,
        scheme=scheme,
        substeps=substeps,
    )
    wide = {n: np.asarray(v, np.float64) for n, v in values.items()}
    ref = simulate_batch(
        model,
        setup.with_values(setup.base_params(), wide),
        setup.t_end,
        setup.dt,
        save_every=k,
        dtype=jnp.float64,
        scheme=scheme,
        substeps=substeps * REFINEMENT,
    )
    diff = np.abs(np.asarray(run.q, np.float64) - np.asarray(ref.q))
    return diff.reshape(diff.shape[0], -1).max(axis=1)
