"""Uncertainty and identifiability at the optimum of a fit.

Gauss-Newton: with weighted residuals r (already divided by sigma) and J = dr/dp,
cov(p) ~ (J^T J)^-1. Identifiability is read off the singular values of the relative
sensitivity matrix J_s = J diag(|p|) (columns: dr/d ln p; a value near 0 is scaled by
1e-3 of its starting value instead, or of its bounds' where it starts at 0): a
singular value s means that an e-fold change along its direction changes chi^2 by
s^2. Directions with
s <= NULL_RATIO * s_max (or beyond the number of residuals) are not determined at all;
directions with s < 1 are weak (their one-sigma range exceeds a factor e). Profile
likelihood intervals re-optimise the other parameters along a grid of each one.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from ..optim.bounds import Transform
from ..optim.engine import Settings, minimize
from .problem import Problem, masked_residuals

NULL_RATIO = 1e-8
LOADING = 0.05  # a parameter takes part in a direction when |loading| exceeds this
CHI2_95 = 3.841458820694124  # chi^2 quantile, 1 degree of freedom, 95 %
PROFILE_ITER = 60  # iterations per profile point at most
PROFILE_REACH = 5.0  # standard errors: the profile's farthest point on each side


@dataclasses.dataclass(frozen=True)
class Identifiability:
    names: tuple
    values: np.ndarray  # (p,)
    stderr: np.ndarray  # (p,), NaN where not identifiable
    correlation: np.ndarray  # (p, p), NaN rows/columns where not identifiable
    singular_values: np.ndarray  # (p,), descending, zeros past the residual count
    directions: list  # dicts: singular_value, loadings, status, text
    verdicts: dict  # name -> plain-language verdict
    covariance: np.ndarray | None = (
        None  # (p, p) physical units, NaN where not identifiable
    )

    @property
    def rank(self) -> int:
        """How many independent combinations of the parameters the data determine: the
        singular values above NULL_RATIO times the largest (the fit's degrees of
        freedom are the residuals less this, not less the parameters' count)."""
        s = np.asarray(self.singular_values, float)
        s_max = s.max() if s.size and s.max() > 0 else 1.0
        return int(np.sum(s > NULL_RATIO * s_max))


def _direction_text(names, v, s, status) -> str:
    terms = [(n, x) for n, x in zip(names, v, strict=True) if abs(x) > LOADING]
    listing = ", ".join(f"{x:+.2f} ln {n}" for n, x in terms)
    cost = (
        "leaves the residuals unchanged"
        if status == "null"
        else (f"changes chi^2 by only {s * s:.3g} per unit step")
    )
    if len(terms) == 1:
        head = f"{terms[0][0]} alone"
    else:
        mags = [abs(x) for _, x in terms]
        same_sign = len({np.sign(x) for _, x in terms}) == 1
        head = ", ".join(n for n, _ in terms)
        if same_sign and max(mags) / min(mags) < 1.1:
            head += " scaled by one common factor: only their ratios are determined"
        else:
            head += " together: only the combinations across this direction are determined"
    what = "not determined" if status == "null" else "weakly determined"
    return f"{what}: {head}; moving along ({listing}) {cost}"


MISFIT_LEVEL = 0.01  # a chi^2 test at 1 %: below this p-value the model does not fit


@dataclasses.dataclass(frozen=True)
class Misfit:
    """The chi^2 goodness-of-fit test of a fit with stated sigmas.

    p_value: P(chi^2_dof >= chi2), the upper tail; misfit: p_value < MISFIT_LEVEL;
    scale: sqrt(chi2 / dof), the factor by which the standard errors grow when the
    misfit is read as sigmas stated too small by a common factor; note: the verdict
    text ('' when the fit is plausible).
    """

    p_value: float | None
    misfit: bool
    scale: float
    note: str


def chi2_survival(chi2: float, dof: int) -> float:
    """P(X >= chi2) for X ~ chi^2 with dof degrees of freedom: the regularised upper
    incomplete gamma Q(dof/2, chi2/2), by its series below a + 1 and its continued
    fraction (modified Lentz) above (Numerical Recipes, 6.2), to ~1e-14 relative. Plain
    Python: JAX's gammaincc compiled a program for one number (0.6 s of a fit)."""
    a, x = dof / 2.0, max(chi2, 0.0) / 2.0
    if x == 0.0:
        return 1.0
    log_front = a * math.log(x) - x - math.lgamma(a)
    if x < a + 1.0:
        term = total = 1.0 / a
        n = a
        while abs(term) > 1e-16 * abs(total):
            n += 1.0
            term *= x / n
            total += term
        return max(0.0, 1.0 - total * math.exp(log_front))
    tiny = 1e-300
    b = x + 1.0 - a
    c, d = 1.0 / tiny, 1.0 / b
    h = d
    for i in range(1, 10_000):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = tiny if abs(d) < tiny else d
        c = b + an / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        h *= d * c
        if abs(d * c - 1.0) < 1e-15:
            break
    return math.exp(log_front) * h


def misfit_test(chi2: float, dof: int) -> Misfit:
    """Whether chi2 is plausible for dof degrees of freedom at the 1 % level."""
    if dof <= 0:
        return Misfit(None, False, 1.0, "")
    p = chi2_survival(chi2, dof)
    scale = math.sqrt(chi2 / dof)
    if p >= MISFIT_LEVEL:
        return Misfit(p, False, scale, "")
    note = (
        f"the model does not fit these data: chi^2 = {chi2:.4g} for {dof} degrees of"
        f" freedom (p = {p:.2g} < {MISFIT_LEVEL}); standard errors below are scaled by"
        f" sqrt(chi^2/dof) = {scale:.3g}, which is right only if the sigmas are too small"
        " by a common factor and the model is otherwise right"
    )
    return Misfit(p, True, scale, note)


def _magnitude(free) -> float:
    """A free parameter's typical magnitude: its start's, or where it starts at 0 (a
    trace's time offset by default) its bounds', else 1."""
    if free.init != 0:
        return abs(free.init)
    bounds = [abs(b) for b in (free.lower, free.upper) if math.isfinite(b) and b != 0]
    return max(bounds, default=1.0)


def analyse(problem, p_hat) -> Identifiability:
    """Standard errors, correlations, singular values and verdicts at p_hat (p,)."""
    names = problem.names
    p_hat = np.asarray(p_hat, dtype=float)
    _, J = problem.jacobian(jnp.asarray(p_hat))
    J = np.asarray(J, dtype=float)
    n_res, n_par = J.shape
    # relative sensitivities; a value fitted to (nearly) 0 is scaled by its start
    # instead, so "relative to 0" does not make it look unidentifiable
    starts = np.array([_magnitude(f) for f in problem.free])
    scale = np.maximum(np.abs(p_hat), 1e-3 * starts)
    scale = np.where(scale > 0, scale, 1.0)
    Js = J * scale
    if n_res > n_par:
        # the p x p triangle R of Js = QR has Js's singular values and right vectors:
        # a million-row trace never makes an n x n matrix
        Js = np.linalg.qr(Js, mode="r")
    _, s, vt = np.linalg.svd(Js, full_matrices=True)  # vt is (p, p) either way
    s = np.concatenate([s, np.zeros(n_par - len(s))])
    s_max = s.max() if s.size and s.max() > 0 else 1.0
    null = s <= NULL_RATIO * s_max
    weak = (s < 1.0) & ~null
    V = vt.T
    keep = ~null
    cov_s = (V[:, keep] / s[keep] ** 2) @ V[:, keep].T
    with np.errstate(over="ignore"):  # a value near the float's range: inf, not identified
        cov = cov_s * np.outer(scale, scale)
    stderr = np.sqrt(np.clip(np.diag(cov), 0, None))
    unidentified = (
        np.any(np.abs(V[:, null]) > LOADING, axis=1)
        if null.any()
        else (np.zeros(n_par, bool))
    )
    stderr = np.where(unidentified, np.nan, stderr)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(stderr, stderr)
    corr[unidentified, :] = np.nan
    corr[:, unidentified] = np.nan
    cov = cov.copy()
    cov[unidentified, :] = np.nan
    cov[:, unidentified] = np.nan
    directions = []
    for i in np.flatnonzero(null | weak):
        status = "null" if null[i] else "weak"
        directions.append(
            {
                "singular_value": float(s[i]),
                "status": status,
                "loadings": {n: float(x) for n, x in zip(names, V[:, i], strict=True)},
                "text": _direction_text(names, V[:, i], s[i], status),
            }
        )
    verdicts = {}
    for j, name in enumerate(names):
        if unidentified[j]:
            partners = sorted(
                {
                    names[k]
                    for i in np.flatnonzero(null)
                    for k in range(n_par)
                    if k != j and abs(V[k, i]) > LOADING and abs(V[j, i]) > LOADING
                }
            )
            with_whom = f" together with {', '.join(partners)}" if partners else ""
            verdicts[name] = (
                f"not identifiable from these data: it can change{with_whom} without"
                f" changing any residual ({n_res} residual(s) for {n_par} parameter(s))"
            )
            continue
        verdicts[name] = _precision(stderr[j], p_hat[j], _magnitude(problem.free[j]))
    for name, note in _bound_notes(problem, p_hat).items():
        verdicts[name] += note
    return Identifiability(names, p_hat, stderr, corr, s, directions, verdicts, cov)


def _percent(rel: float) -> str:
    """A small relative error as a percentage: two decimals ('2.89%'), or two
    significant digits below 0.1 % ('0.004%', '1.2e-05%'), where two decimals read
    '0.00%' (a 1e6-sample trace's k_E_hot +- 0.004 %, until 2026-12-25)."""
    return f"{rel:.2%}" if rel >= 1e-3 else f"{100 * rel:.2g}%"


def _precision(se: float, value: float, magnitude: float) -> str:
    """The verdict on an identifiable parameter from its standard error: relative to
    its value, or, for a value near 0 (below 1e-3 of its `magnitude`, `_magnitude`: a
    time offset fitted to 0 s), relative to that magnitude, where a percentage of the
    value says nothing (a time offset of 1e-11 s known to 3e-5 s read "+-1e8 %")."""
    if abs(value) < 1e-3 * magnitude:
        rel = se / magnitude
        of = (
            f"+-{se:.3g} (1 s.e.) about {value:.3g}, {_percent(rel)} of its scale"
            f" {magnitude:g}"
        )
        well, weak, poor = of, of, of
    else:
        rel = se / abs(value)
        well, weak = f"+-{_percent(rel)} (1 s.e.)", f"+-{rel:.0%} (1 s.e.)"
        poor = f"the 1 s.e. range (+-{rel:.0%}) exceeds it"
    if rel < 0.1:
        return f"well determined: {well}"
    if rel < 1.0:
        return f"weakly determined: {weak}"
    return f"poorly determined: {poor}"


def _bound_notes(problem, p_hat) -> dict[str, str]:
    """The verdicts' note on each parameter fitted onto one of its bounds."""
    notes = {}
    for f, value in zip(problem.free, p_hat, strict=True):
        for side, bound in (("lower", f.lower), ("upper", f.upper)):
            if math.isfinite(bound) and abs(value - bound) <= 1e-6 * _magnitude(f):
                notes[f.name] = (
                    f"; at its {side} bound {bound:g}: the data push it past the allowed"
                    " range, so its uncertainty is not a two-sided interval"
                )
    return notes


def rescaled(ident: Identifiability, problem, factor: float, note: str) -> Identifiability:
    """`ident` with its standard errors scaled by `factor`, as a misfit asks
    (`misfit_test`), and every verdict restated from the scaled errors after `note`;
    parameters that are not identifiable keep their verdict. The covariance stays the
    unscaled (J^T J)^-1 (result.json's `covariance`, with `stderr_scale` beside it)."""
    stderr = ident.stderr * factor
    bounds = _bound_notes(problem, ident.values)
    verdicts = {}
    for j, name in enumerate(ident.names):
        text = ident.verdicts[name]
        if np.isfinite(stderr[j]):
            text = _precision(stderr[j], ident.values[j], _magnitude(problem.free[j]))
            text += bounds.get(name, "")
        verdicts[name] = f"{note}; {text}"
    return dataclasses.replace(ident, stderr=stderr, verdicts=verdicts)


def _crossing(offsets, delta, side):
    """Offset on one side (side = -1 or +1) where chi^2 first rises by CHI2_95.

    Interpolated linearly in sqrt(delta chi^2) (the signed root of the profile), which
    is exactly linear in the offset where the profile is a parabola, so the grid can
    be coarse."""
    mine = np.sign(offsets) == side
    order = np.argsort(np.abs(offsets[mine]))
    xs = np.concatenate([[0.0], offsets[mine][order]])
    ys = np.concatenate([[0.0], delta[mine][order]])
    for k in range(1, len(xs)):
        if not np.isfinite(ys[k]):
            return None
        if ys[k] >= CHI2_95:
            lo, hi = math.sqrt(max(ys[k - 1], 0.0)), math.sqrt(ys[k])
            frac = (math.sqrt(CHI2_95) - lo) / (hi - lo)
            return xs[k - 1] + frac * (xs[k] - xs[k - 1])
    return None


def profile_batch(problem, settings: Settings) -> int:
    """Rows of the fit's optimiser program, shared with the profiles: one per start, and
    two per free parameter (both sides of a profile advance together)."""
    return max(settings.starts, 2 * len(problem.free))


def profile(
    problem, p_hat, ident: Identifiability, settings: Settings, scale: float = 1.0
) -> dict:
    """95 % profile-likelihood interval per free parameter: name -> (lo, hi) or None.

    scale: on a misfit the sigmas are taken as too small by this common factor (the
    standard errors in `ident` are scaled by it, `rescaled`), so chi^2 is divided by
    scale^2: an interval ends where chi^2 has risen by 3.84 scale^2, as wide as the
    scaled standard errors say.

    Each identifiable parameter is held at p_hat +- k s.e. (k = 1, 2, 3, 5, inside its
    bounds; `_crossing` interpolates between them) while the others are re-optimised
    (at most PROFILE_ITER iterations). The grid is walked outwards from the optimum,
    each point warm-started from its neighbour's solution, every parameter and both
    sides vmapped in one call per step; a side stops once chi^2 has risen by 3.84,
    where its interval ends. An end beyond the grid or a bound is None (open).
    """
    p_hat = np.asarray(p_hat, dtype=float)
    chi2_hat = float(np.sum(np.asarray(problem.jacobian(p_hat)[0]) ** 2))
    # a near-parabolic profile crosses between k = 1 and 2: two optimiser calls (the
    # earlier grid 0.5, 1, 1.5, 2 took four)
    ks = np.array([1, 2, 3, PROFILE_REACH], dtype=float)
    n = len(problem.free)
    out = {}
    # warm-started from the neighbouring point, the re-optimisations need few iterations
    quiet = dataclasses.replace(
        settings, progress=False, starts=1, max_iter=min(settings.max_iter, PROFILE_ITER)
    )
    names = [f.name for f in problem.free]
    fit = [j for j, se in enumerate(ident.stderr) if np.isfinite(se) and se != 0 and n > 1]
    points = {j: ([], []) for j in range(n)}  # j -> (offsets, delta chi^2)
    profiled = set(fit)
    if n == 1 and np.isfinite(ident.stderr[0]) and ident.stderr[0] != 0:
        f, se = problem.free[0], ident.stderr[0]
        profiled.add(0)
        offsets = np.concatenate([-ks[::-1], ks]) * se
        values = p_hat[0] + offsets
        inside = [
            (off, v)
            for off, v in zip(offsets, values, strict=True)
            if f.lower < v < f.upper
        ]
        if inside:
            r = problem.evaluate_rows(np.array([[v] for _, v in inside]))[0]
            for (off, _), ri in zip(inside, r, strict=True):
                points[0][0].append(off)
                points[0][1].append((float(np.sum(ri**2)) - chi2_hat) / scale**2)
    z_hat = Transform(problem.free).to_unconstrained(p_hat)
    rows = [(j, side) for j in fit for side in (-1.0, 1.0)]
    warm = {row: z_hat for row in rows}
    batch = profile_batch(problem, settings)
    # a fit's Problem: its own compiled program, the fit's, is reused
    own = isinstance(problem, Problem)
    residuals = (
        problem.fit_residuals if own else masked_residuals(problem.residuals, problem.free)
    )
    for k in ks:
        live = []
        for j, side in rows:
            f, value = problem.free[j], p_hat[j] + side * k * ident.stderr[j]
            if f.lower < value < f.upper:
                live.append((j, side, value))
        if not live:
            break
        aux = np.zeros((len(live), 2 * n))
        for i, (j, _, value) in enumerate(live):
            aux[i, j], aux[i, n + j] = 1.0, value
        z0 = np.stack([warm[(j, side)] for j, side, _ in live])
        results = minimize(
            residuals,
            z0,
            quiet,
            aux,
            batch=batch,
            evaluate=problem.fit_jacobian if own else None,
        )
        rows = []
        for (j, side, value), r in zip(live, results, strict=True):
            delta = 2 * r.loss - chi2_hat if not r.status.startswith("failed") else np.nan
            delta /= scale**2
            points[j][0].append(value - p_hat[j])
            points[j][1].append(delta)
            if np.isfinite(delta) and delta < CHI2_95:
                rows.append((j, side))  # not crossed yet: go on outwards
                warm[(j, side)] = r.z
    for j, name in enumerate(names):
        if j not in profiled:
            out[name] = None
            continue
        offsets, delta = np.array(points[j][0]), np.array(points[j][1])
        lo, hi = _crossing(offsets, delta, -1), _crossing(offsets, delta, +1)
        out[name] = (
            None if lo is None else float(p_hat[j] + lo),
            None if hi is None else float(p_hat[j] + hi),
        )
    return out


def profile_notes(problem, p_hat, stderr, prof: dict) -> dict[str, str]:
    """The verdicts' note on each parameter whose profile (`profile`, walked out to
    PROFILE_REACH standard errors `stderr`, the ones it used) stayed open on a side
    that lies inside the parameter's bounds: chi^2 rose by less than 3.84 there, so the
    Gauss-Newton standard error overstates how well the data determine it (a flat or
    rippled valley; an end at a bound is no such sign)."""
    notes = {}
    for j, f in enumerate(problem.free):
        interval = prof.get(f.name)
        if interval is None or not np.isfinite(stderr[j]):
            continue
        reach = PROFILE_REACH * stderr[j]
        sides = [
            side
            for side, end, far in (
                ("lower", interval[0], p_hat[j] - reach),
                ("upper", interval[1], p_hat[j] + reach),
            )
            if end is None and f.lower < far < f.upper
        ]
        if sides:
            notes[f.name] = (
                f"; but its 95 % profile interval is open on the {' and '.join(sides)}"
                f" side{'s' if len(sides) > 1 else ''}: chi^2 rises by less than 3.84"
                f" within {PROFILE_REACH:g} s.e., so the data determine it less well than"
                " this s.e. says"
            )
    return notes
