"""Gradient checks (`caterjax check-grad`): reverse, forward mode, central differences.

For each registered model's cases (`Model.gradcheck_cases`), a scalar metric of a short
run is differentiated with respect to every parameter three ways, in float64:

- reverse mode (jax.grad through the scan),
- forward mode (jax.jacfwd: one tangent per parameter),
- central finite differences with step h_j = FD_STEP * s_j, all 2P perturbed runs in
  one vmapped call.

The step is relative to the parameter's own scale s_j (`scale`): s_j = |p_j| where
p_j != 0; where p_j = 0, its declared typical magnitude (`ParamSet.info`'s "scale":
|default|, or the one a parameter whose default is 0 declares, e.g. delta_C 0.01 m,
M_mag 0.1 N m, phase_k 1 s). So the check does not depend on a parameter's units: every
parameter moves by the same fraction 1e-6 of itself, whose truncation error (~1e-12
relative) and rounding error (~1e-10) are the same in ohm metres as in metres. A floor
in SI units, max(|p_j|, 1e-3) as before, moved the resistivity rho_e (8e-7 Ohm m) by
1.25e-3 of itself and flagged right derivatives: with a 0.1 Ohm supply (the thermal
crawl case, R_s = 0.1) d/d rho_e is -2.5647e5 by both modes and by differences at the
relative step 1e-6, but -2.6142e5 by differences at the floored 1e-9 Ohm m, 1.9 % off
(tests/test_gradcheck.py).

The table shows relative errors; a derivative is flagged when it fails an absolute plus
relative tolerance (see `check`), so one that is zero (a thermal parameter in instant
mode) must be zero every way, and one below the differences' rounding noise is not
flagged for that noise. Differences are evaluated inside jit so a step past an
allowed range (delta_C = 0 + h) is not refused.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..models import registry
from ..models.protocol import GradCase
from ..solvers.integrate import simulate

FD_STEP = 1e-6  # relative central-difference step: truncation ~1e-12, rounding ~1e-10
FD_RTOL = 1e-5  # AD against central differences: relative tolerance ...
FD_ATOL = 1e-7  # ... plus this fraction of |metric| per unit relative change (FD noise)
AD_RTOL = 1e-9  # reverse against forward mode


def cases() -> list[GradCase]:
    """Every registered model's check-grad cases (both activations each)."""
    return [
        case for name in registry.names() for case in registry.get(name).gradcheck_cases()
    ]


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def scale(params, name: str) -> float:
    """The scale s_j the step and the tolerance of parameter `name` are relative to:
    |p_j|, or where p_j = 0 its declared typical magnitude (module docstring)."""
    value = abs(float(getattr(params, name)))
    if value > 0:
        return value
    declared = type(params).info(name).get("scale")
    if not declared:
        raise ValueError(
            f"{name} is 0 and declares no scale: give its param(...) a scale= (a typical"
            " magnitude) for check-grad's step"
        )
    return float(declared)


def check(case: GradCase, names: tuple[str, ...] | None = None) -> list[dict]:
    """One row per parameter (of `names`, default all): value, reverse, forward, fd,
    relative errors and a flag.

    A derivative passes when |a - b| s_j <= rtol |b| s_j + FD_ATOL |metric|, with s_j
    the parameter's scale (`scale`): derivatives whose effect is below the central
    differences' rounding noise cannot be told apart from zero.
    """
    names = tuple(case.params.names() if names is None else names)
    p0 = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), case.params)

    def f(chosen):  # the metric as a function of the chosen parameters
        return case.metric(simulate(case.model, p0.replace(**chosen), case.t_end))

    x0 = {n: getattr(p0, n) for n in names}
    values = [float(x0[n]) for n in names]
    scales = [scale(p0, n) for n in names]
    shifted = [
        {**x0, n: x0[n] + sign * FD_STEP * s}
        for n, s in zip(names, scales, strict=True)
        for sign in (1.0, -1.0)
    ]

    # the four in one program: it compiles in about two thirds of the time the four
    # take apart (8.1 s against 11.9 s for the instant crawl's, 2026-12-18)
    def everything(x, batch):
        return f(x), jax.grad(f)(x), jax.jacfwd(f)(x), jax.vmap(f)(batch)

    value0, reverse, forward, plus_minus = jax.jit(everything)(x0, _stack(shifted))
    value0, plus_minus = float(value0), np.asarray(plus_minus).reshape(-1, 2)
    atol = FD_ATOL * max(abs(value0), 1e-300)
    rows = []
    for k, name in enumerate(names):
        s = scales[k]
        fd = float((plus_minus[k, 0] - plus_minus[k, 1]) / (2 * FD_STEP * s))
        rev, fwd = float(reverse[name]), float(forward[name])

        def close(a, b, rtol, s=s):
            return abs(a - b) * s <= rtol * abs(b) * s + atol

        def rel(a, b):
            big = max(abs(a), abs(b))
            return abs(a - b) / big if big > 0 else 0.0

        agree = np.all(np.isfinite([rev, fwd, fd])) and close(rev, fwd, AD_RTOL)
        rows.append(
            {
                "parameter": name,
                "value": values[k],
                "reverse": rev,
                "forward": fwd,
                "fd": fd,
                "rel_rev_fwd": rel(rev, fwd),
                "rel_ad_fd": max(rel(rev, fd), rel(fwd, fd)),
                "ok": bool(agree and close(rev, fd, FD_RTOL) and close(fwd, fd, FD_RTOL)),
                # passed only by the absolute term: the derivative is below the central
                # differences' rounding noise, which then cannot confirm it
                "below_fd_noise": bool(abs(rev - fd) > FD_RTOL * abs(fd)),
            }
        )
    return rows


def metric_text(case: GradCase) -> str:
    """What a case differentiates: its metric's docstring, less its prefix."""
    doc = (case.metric.__doc__ or "a scalar metric").strip().splitlines()[0]
    return doc.removeprefix("check-grad's metric: ").rstrip(".")


def table(case_name: str, rows: list[dict]) -> list[str]:
    head = (
        f"{'parameter':>10s} {'value':>10s} {'reverse':>12s} {'forward':>12s}"
        f" {'central FD':>12s} {'rev-fwd':>8s} {'AD-FD':>8s}"
    )
    lines = [f"{case_name}:", head]
    for r in rows:
        mark = "" if not r["ok"] else ("  (below FD noise)" if r["below_fd_noise"] else "")
        lines.append(
            f"{r['parameter']:>10s} {r['value']:10.4g} {r['reverse']:12.5g}"
            f" {r['forward']:12.5g} {r['fd']:12.5g} {r['rel_rev_fwd']:8.1e}"
            f" {r['rel_ad_fd']:8.1e}{mark if r['ok'] else '  DISAGREE'}"
        )
    return lines
