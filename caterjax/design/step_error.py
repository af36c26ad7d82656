"""The step's error of one design's metrics: its run's `err_est` and each metric's error
estimated from a run at half the step (docs/model.md 8.5), for `caterjax optimize`'s
start and best designs.

With q the scheme's order, a metric f computed at the step h and at h/2 on the same
sample times has the error f_exact - f_h ~ (f_{h/2} - f_h) 2^q / (2^q - 1)
(Richardson's), in the metric's own units.
"""

from __future__ import annotations

import jax

from ..solvers.integrate import simulate
from ..solvers.run_limits import saved_samples
from ..solvers.schemes import DEFAULT_SCHEME
from . import metrics
from .setup import Setup


def step_error_program(setup: Setup, names: tuple):
    """Jitted p (p,) -> (step used (s), err_est (m or rad), {metric: estimated error
    f_exact - f_h, its units}) of the design with `names` = p of the setup's run (one
    program: the run with its estimate and the run at half its step)."""
    model, base = setup.model(setup.n_segments[0]), setup.base_params()
    k = metrics.save_every(setup.dt, setup.metric_dt)
    steps = saved_samples(setup.t_end, setup.dt, k) * k  # as `simulate` chooses them
    half = setup.t_end / (2 * steps)
    gain = 2**DEFAULT_SCHEME.order / (2**DEFAULT_SCHEME.order - 1)

    def run(p):
        params = setup.with_values(base, dict(zip(names, p, strict=True)))
        coarse = simulate(
            model, params, setup.t_end, setup.dt, save_every=k, estimate_error=True
        )
        # 2 steps of half for each of dt's: the same sample times
        fine = simulate(model, params, setup.t_end, half, save_every=2 * k)
        f_h, f_half = model.metrics(params, coarse)[0], model.metrics(params, fine)[0]
        error = {m: (f_half[m] - f_h[m]) * gain for m in f_h}
        return coarse.h, coarse.err_est, error

    return jax.jit(run)


def step_error(program, values) -> dict:
    """{"dt_used": s, "err_est": m or rad, "metric_error": {metric: f_exact - f_h}} of
    the design `values` (p,) by a `step_error_program`."""
    h, err, error = jax.tree.map(float, program(values))
    return {"dt_used": h, "err_est": err, "metric_error": error}
