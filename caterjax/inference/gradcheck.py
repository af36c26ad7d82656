"""`caterjax check-grad`: reverse mode, forward mode and central differences, per parameter.

For each model and activation, a scalar metric of a short run is differentiated with
respect to every parameter three ways, in float64:

- reverse mode (jax.grad through the scan),
- forward mode (jax.jacfwd: one tangent per parameter),
- central finite differences with step h_j = FD_STEP * max(|p_j|, 1e-3), all 2P
  perturbed runs in one vmapped call.

The table shows relative errors; a derivative is flagged when it fails an absolute plus
relative tolerance (see `check`), so one that is zero (a thermal parameter in instant
mode) must be zero every way, and one below the differences' rounding noise is not
flagged for that noise. Differences are evaluated inside jit so a step past an
allowed range (delta_C = 0 + h) is not refused.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..models.crawl import CrawlModel
from ..models.lift import LiftModel
from ..models.parameters import CrawlParams, LiftParams
from ..solvers.integrate import simulate
from ..solvers.trajectory import first_crossing

FD_STEP = 1e-6  # relative central-difference step: truncation ~1e-12, rounding ~1e-10
FD_RTOL = 1e-5  # AD against central differences: relative tolerance ...
FD_ATOL = 1e-7  # ... plus this fraction of |metric| per unit relative change (FD noise)
AD_RTOL = 1e-9  # reverse against forward mode


def crawl_metric(traj):
    """Weighted final state: sum x_i (m) + 1 s * sum v_i + 1e-3 m/K * sum (T - T(0))."""
    warm = jnp.sum(traj.T[-1] - traj.T[0]) * 1e-3
    return jnp.sum(traj.q[-1]) + jnp.sum(traj.v[-1]) + warm


def lift_metric(traj):
    """Angle at the end (rad) + time to 60 deg (s) + 1e-3 * temperature rise (K)."""
    t60, _ = first_crossing(traj.t, traj.q[:, 0], traj.v[:, 0], math.radians(60))
    warm = jnp.sum(traj.T[-1] - traj.T[0]) * 1e-3
    return traj.q[-1, 0] + t60 + warm


@dataclasses.dataclass(frozen=True)
class Case:
    """One model configuration to check: model, params, horizon (s) and metric."""

    name: str
    model: object
    params: object
    t_end: float
    metric: object


def cases() -> list[Case]:
    """Both models in both activations, on runs short enough to check quickly."""
    return [
        Case("crawl instant", CrawlModel(), CrawlParams(delta_C=-0.02), 1.5, crawl_metric),
        # a stronger supply so the thermal springs move within a short run
        Case(
            "crawl thermal",
            CrawlModel(activation="thermal"),
            CrawlParams(V=30.0, delta_E=0.01, delta_C=-0.01),
            1.5,
            crawl_metric,
        ),
        Case(
            "lift instant", LiftModel(), LiftParams(M_mag=0.1, t_heat=1.0), 1.5, lift_metric
        ),
        Case("lift thermal", LiftModel("thermal"), LiftParams(), 5.0, lift_metric),
    ]


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def check(case: Case) -> list[dict]:
    """One row per parameter: value, reverse, forward, fd, relative errors and a flag.

    A derivative passes when |a - b| s_j <= rtol |b| s_j + FD_ATOL |metric|, with
    s_j = max(|p_j|, 1e-3) the parameter's scale: derivatives whose effect is below the
    central differences' rounding noise cannot be told apart from zero.
    """
    names = case.params.names()
    p0 = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), case.params)

    def f(p):
        return case.metric(simulate(case.model, p, case.t_end))

    value0 = float(jax.jit(f)(p0))
    reverse = jax.jit(jax.grad(f))(p0)
    forward = jax.jit(jax.jacfwd(f))(p0)
    values = [float(getattr(p0, n)) for n in names]
    scales = [max(abs(v), 1e-3) for v in values]
    shifted = [
        p0.replace(**{n: v + sign * FD_STEP * s})
        for n, v, s in zip(names, values, scales, strict=True)
        for sign in (1.0, -1.0)
    ]
    plus_minus = np.asarray(jax.jit(jax.vmap(f))(_stack(shifted))).reshape(-1, 2)
    atol = FD_ATOL * max(abs(value0), 1e-300)
    rows = []
    for k, name in enumerate(names):
        s = scales[k]
        fd = float((plus_minus[k, 0] - plus_minus[k, 1]) / (2 * FD_STEP * s))
        rev, fwd = float(getattr(reverse, name)), float(getattr(forward, name))

        def close(a, b, rtol, s=s):
            return abs(a - b) * s <= rtol * abs(b) * s + atol

        def rel(a, b):
            big = max(abs(a), abs(b))
            return abs(a - b) / big if big > 0 else 0.0

        rows.append(
            {
                "parameter": name,
                "value": values[k],
                "reverse": rev,
                "forward": fwd,
                "fd": fd,
                "rel_rev_fwd": rel(rev, fwd),
                "rel_ad_fd": max(rel(rev, fd), rel(fwd, fd)),
                "ok": bool(
                    np.all(np.isfinite([rev, fwd, fd]))
                    and close(rev, fwd, AD_RTOL)
                    and close(rev, fd, FD_RTOL)
                    and close(fwd, fd, FD_RTOL)
                ),
            }
        )
    return rows


def table(case_name: str, rows: list[dict]) -> list[str]:
    head = (
        f"{'parameter':>10s} {'value':>10s} {'reverse':>12s} {'forward':>12s}"
        f" {'central FD':>12s} {'rev-fwd':>8s} {'AD-FD':>8s}"
    )
    lines = [f"{case_name}:", head]
    for r in rows:
        lines.append(
            f"{r['parameter']:>10s} {r['value']:10.4g} {r['reverse']:12.5g}"
            f" {r['forward']:12.5g} {r['fd']:12.5g} {r['rel_rev_fwd']:8.1e}"
            f" {r['rel_ad_fd']:8.1e}{'' if r['ok'] else '  DISAGREE'}"
        )
    return lines
