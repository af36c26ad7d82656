"""Higher-order variants of exact_flow's step and their errors: an experiment, not a
caterjax setting.

    python benchmarks/scheme_variants.py [--designs 200] [--seed 1]

(about two minutes on 2 cores for 200 designs; needs no extra.)

On bench.py's task (the 6 s two-segment instant crawl, random k_E_hot, k_C_hot,
delta_E, mu_off; `crawl_space`, drawn with --seed), float64, positions every SAMPLE s
against exact_flow at REFERENCE_DT. Each variant changes one part of the shipped step
(`solvers.exact_flow`, a1 and a_m its explicit loads at the start and the midpoint):

- "Kutta + Simpson": the frozen load (a1 + 4 a_m + a3) / 6, a3 the load at Kutta's end
  predictor (velocity by backward Euler over h from v + h (2 a_m - a1)): third order in
  the explicit part, as for a frictionless link;
- "Kutta + Simpson + Hermite": that, with the positions' trapezoid corrected by
  h^2/12 (y'(0) - y'(h)), y' the whole acceleration (friction included) at each end;
- "Hermite": the shipped step with that correction (a3 at the step's end);
- "end load / c": the shipped step with h^2/c (a1 - a3) added to the positions (c = 12
  removes the trapezoid's h^3 a'/12 error while a segment slides; other c to show the
  sensitivity);
- "linear load": the flow's end velocity corrected for the load's slope a' = (a_m -
  a1) / (h/2) over the step: to first order in a', a load a_m + a' (t - h/2) moves it by
  a' int_0^h e^{-kappa (h - s)} (s - h/2) ds (`slope_weight`), kappa = mu g sech^2(v1 /
  v_s) / v_s the friction's rate at the end. That is zero while a segment slides and
  a' / (2 kappa) where it sticks: the equilibrium velocity of the load at the step's end
  instead of at its middle;
- "linear load + midpoint 0.1": that, with the midpoint position q + h/2 v + beta h^2
  (a1 + a_I) at beta = 0.1 instead of 1/8 (docs/model.md 8.6: the oscillation's phase
  error x^3 (1/24 - beta/2) per step, x = omega h);
- "phase-corrected load": the frozen load minus h^2/24 K a, K = da_E/dq at the midpoint
  and a = (v1 - v) / h the step's mean acceleration, which cancels the phase error of
  an undamped linear link's oscillation (by the one-step map's eigenvalues), applied
  after the flow; and with the linear load too;
- "linear load + stop": the linear load, and the positions of a step in which a segment
  comes to rest (sliding at its start, |v| > 3 v_s, sticking at its end, |v| < 3 v_s)
  as the ramp down to v1 in t* = |v - v1| / |a_m + a_I(v)| and v1 for the rest of the
  step, where the trapezoid is wrong by up to (v - v1)(h - t*)/2; with the phase
  correction too; and with that and the load averaged over the step's drive at the
  midpoint state (Simpson's rule over the drives at t, t + h/2 and t + h);
- "linear load + stop + phase + reversal": that, and the positions of a step in which a
  sliding segment reverses (|v| > 3 v_s at both ends, opposite signs) as the ramp down
  to rest in t* = |v| / |a_m + a_I(v)| and the ramp up to v1 for the rest;
- "linear load + stop + Hermite on sliding + midpoint 1/6": the linear load and the
  stop, Hermite's h^2/12 (a(0) - a(h)) (a the load at each end) added to the positions
  of the segments that slide through the step (|v| > 3 v_s at both ends, one sign), and
  the midpoint at beta = 1/6: for the frictionless link a step whose local error is
  third order (by the one-step map, x = omega h: the positions' and velocities' x^3
  terms cancel; phase x^5/480, amplitude 1 - x^4/48), where the shipped step and the
  phase-corrected one are second order locally (docs/numerics_log.md (xxii)).

It prints each variant's worst and median error (m) and how many designs are above TOL
at each step: docs/numerics_log.md, items (xiii), (xx), (xxi) and (xxii). Options: the
steps as SAMPLE / k for --steps-per-sample k,k,... (default 40,25,20: 2.5e-3, 4e-3 and
5e-3 s), --variant NAME (repeated; default all), --w S (the gait signals' width, s;
default the model's) and --by-slip, which also splits the designs by how far their
anchored segments slip over the run (the larger of the sweep metrics `slip_1`, `slip_2`,
at SLIP_DT): below 1 mm, to 1 cm, and more.
"""

from __future__ import annotations

import argparse
import dataclasses

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from crawl_space import SAMPLE, TOL, columns, designs, positive_counts  # noqa: E402

import caterjax as cj  # noqa: E402
from caterjax.design.metrics import evaluate_batch  # noqa: E402
from caterjax.models.state import State  # noqa: E402
from caterjax.solvers import SCHEMES  # noqa: E402

T_END = 6.0  # s
REFERENCE_DT = 1.25e-4  # s: error about 1.6e-7 m (second order from 6.2e-5 at 2.5e-3 s)
SLIP_DT = 1e-4  # s, the step of the run whose metrics give the anchored slips
SLIP_SAMPLE = 1e-2  # s, the spacing of the samples those metrics are taken from
SLIP_GROUPS = ((0.0, 1e-3), (1e-3, 1e-2), (1e-2, np.inf))  # m


def slope_weight(kappa, h):
    """int_0^h e^{-kappa (h - s)} (s - h/2) ds (s^2): the end velocity's change per unit
    slope of the load, kappa (1/s) the friction's rate; its series below kappa h = 1e-3."""
    z = kappa * h
    e, zs = jnp.exp(-z), jnp.where(z < 1e-3, 1.0, z)
    closed = h * h * (0.5 * (1 - e) - (1 - e * (1 + zs)) / zs) / zs
    return jnp.where(z < 1e-3, h * h * (z / 12 - z * z / 24), closed)


@dataclasses.dataclass(frozen=True)
class Variant:
    """exact_flow's step with its frozen load (`simpson`, `phase_load`), its end velocity
    (`linear_load`), its midpoint (`beta`) or positions (`hermite`, `end_load`: the c of
    h^2/c (a1 - a3), 0 for none) changed."""

    simpson: bool = False
    hermite: bool = False
    hermite_slide: bool = False
    end_load: float = 0.0
    beta: float = 0.125
    linear_load: bool = False
    phase_load: bool = False
    stop_position: bool = False
    reverse_position: bool = False
    drive_average: bool = False
    name = "variant"
    order = 2

    def unsupported(self, model):
        return None

    def stage_times(self, t, h):
        return t, t + 0.5 * h, t + h

    def step(self, model, params, drives, y, h):
        d1, d2, d3 = drives
        a1, r1 = model.explicit_rates(d1, y, params)
        v_mid = model.implicit_solve(d1, y.q, y.v + 0.5 * h * a1, 0.5 * h, params)
        q_mid = y.q + 0.5 * h * y.v + 2 * self.beta * h * (v_mid - y.v)
        mid = State(q_mid, v_mid, y.T + 0.5 * h * r1)
        a2, r2 = model.explicit_rates(d2, mid, params)
        load = a2
        if self.simpson:
            v_e = model.implicit_solve(d3, y.q, y.v + h * (2 * a2 - a1), h, params)
            a3 = model.explicit_rates(
                d3, State(y.q + 0.5 * h * (y.v + v_e), v_e, y.T), params
            )[0]
            load = (a1 + 4 * a2 + a3) / 6
        if self.drive_average:
            # the load's average over the step's drive at the midpoint state (Simpson)
            first = model.explicit_rates(d1, mid, params)[0]
            last = model.explicit_rates(d3, mid, params)[0]
            load = (first + 4 * a2 + last) / 6

        def rates(q):
            return model.explicit_rates(d2, State(q, mid.v, mid.T), params)[0]

        def friction(v):
            return model.implicit_accel(d2, mid.q, v, params)

        v1 = model.implicit_flow(d2, mid.q, y.v, load, h, params)
        if self.phase_load:
            v1 = v1 - h**3 / 24 * jax.jvp(rates, (mid.q,), ((v1 - y.v) / h,))[1]
        if self.linear_load:
            kappa = -jax.jvp(friction, (v1,), (jnp.ones_like(v1),))[1]
            v1 = v1 + (a2 - a1) / (0.5 * h) * slope_weight(kappa, h)
        dq = 0.5 * h * (y.v + v1)
        u0, u1 = y.v / params.v_s, v1 / params.v_s
        decel = jnp.abs(load + friction(y.v))
        decel = jnp.where(decel > 0, decel, 1.0)
        if self.stop_position:
            stop = (jnp.abs(u0) > 3) & (jnp.abs(u1) < 3)
            t_stop = jnp.clip(jnp.abs(y.v - v1) / decel, 0, h)
            dq_stop = 0.5 * (y.v + v1) * t_stop + v1 * (h - t_stop)
            dq = jnp.where(stop, dq_stop, dq)
        if self.reverse_position:
            reverse = (jnp.abs(u0) > 3) & (jnp.abs(u1) > 3) & (u0 * u1 < 0)
            t_rest = jnp.clip(jnp.abs(y.v) / decel, 0, h)
            dq = jnp.where(reverse, 0.5 * (y.v * t_rest + v1 * (h - t_rest)), dq)
        if not self.simpson and (self.hermite or self.hermite_slide or self.end_load):
            a3 = model.explicit_rates(d3, State(y.q + dq, v1, y.T), params)[0]
        if self.hermite:
            f0 = model.implicit_accel(d1, y.q, y.v, params)
            f1 = model.implicit_accel(d3, y.q, v1, params)
            dq = dq + h * h / 12 * ((a1 + f0) - (a3 + f1))
        if self.hermite_slide:
            dq = dq + jnp.where(u0 * u1 > 9, h * h / 12 * (a1 - a3), 0.0)
        if self.end_load:
            dq = dq + h * h / self.end_load * (a1 - a3)
        return State(y.q + dq, v1, y.T + h * r2), (dq, h * r2)


VARIANTS = {
    "shipped": SCHEMES["exact_flow"],
    "Kutta + Simpson": Variant(simpson=True),
    "Kutta + Simpson + Hermite": Variant(simpson=True, hermite=True),
    "Hermite": Variant(hermite=True),
    "end load / 12": Variant(end_load=12.0),
    "end load / -48": Variant(end_load=-48.0),
    "linear load": Variant(linear_load=True),
    "linear load + midpoint 0.1": Variant(linear_load=True, beta=0.1),
    "phase-corrected load": Variant(phase_load=True),
    "phase-corrected + linear load": Variant(phase_load=True, linear_load=True),
    "linear load + stop": Variant(linear_load=True, stop_position=True),
    "linear load + stop + phase": Variant(
        linear_load=True, stop_position=True, phase_load=True
    ),
    "linear load + stop + phase + reversal": Variant(
        linear_load=True, stop_position=True, phase_load=True, reverse_position=True
    ),
    "linear load + stop + Hermite on sliding + midpoint 1/6": Variant(
        linear_load=True, stop_position=True, hermite_slide=True, beta=1 / 6
    ),
    "linear load + stop + phase + drive average": Variant(
        linear_load=True, stop_position=True, phase_load=True, drive_average=True
    ),
}


def _params(rows: np.ndarray, w: float | None):
    values = columns(rows)
    params = cj.CrawlParams().replace(**values)
    return params if w is None else params.replace(w=w)


def positions(rows: np.ndarray, dt: float, scheme, w: float | None = None) -> np.ndarray:
    """The saved positions (designs, samples, segments) at step dt (s); w: the gait
    signals' width (s), None for the default."""
    traj = cj.simulate_batch(
        cj.CrawlModel(), _params(rows, w), T_END, dt,
        save_every=round(SAMPLE / dt), dtype=jnp.float64, scheme=scheme,
    )  # fmt: skip
    return np.asarray(traj.q)


def anchored_slip(rows: np.ndarray, w: float | None = None) -> np.ndarray:
    """The larger of each design's two anchored slips (m) over T_END, at SLIP_DT with
    samples every SLIP_SAMPLE."""
    found = evaluate_batch(cj.CrawlModel(), _params(rows, w), T_END, SLIP_DT, SLIP_SAMPLE)[
        0
    ]
    return np.maximum(np.asarray(found["slip_1"]), np.asarray(found["slip_2"]))


def cell(err: np.ndarray) -> str:
    """The designs' errors (m) as "worst / median, designs above TOL"; "-" for none."""
    if not len(err):
        return "-"
    return f"{err.max():.2e} / {np.median(err):.2e}, {(err > TOL).sum():4d}"


def variant_parser(doc: str, designs: int, seed: int, steps: str):
    """The options that this script and error_budget.py share (--designs, --seed,
    --steps-per-sample, --variant), with these defaults; the description from doc."""
    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("--designs", type=int, default=designs)
    parser.add_argument("--seed", type=int, default=seed)
    parser.add_argument("--steps-per-sample", default=steps)
    parser.add_argument("--variant", action="append", choices=tuple(VARIANTS))
    return parser


def checked_steps(parser, args) -> list:
    """The steps SAMPLE / k (s) of --steps-per-sample k,k,... after checking --designs;
    parser.error (one line, exit 2) unless each k is an integer >= 1."""
    positive_counts(parser, args, ("designs",))
    try:
        ks = tuple(int(k) for k in args.steps_per_sample.split(","))
    except ValueError:
        ks = (0,)
    if any(k < 1 for k in ks):
        parser.error(
            f"--steps-per-sample = {args.steps_per_sample!r} is not allowed: integers"
            " >= 1, separated by commas"
        )
    return [SAMPLE / k for k in ks]


def main():
    parser = variant_parser(__doc__, designs=200, seed=1, steps="40,25,20")
    parser.add_argument("--by-slip", action="store_true")
    parser.add_argument("--w", type=float, default=None)
    args = parser.parse_args()
    steps = checked_steps(parser, args)
    if args.w is not None and not args.w > 0:
        parser.error(f"--w = {args.w} is not allowed: it must be > 0 (s)")
    rows = designs(args.designs, seed=args.seed)
    ref = positions(rows, REFERENCE_DT, SCHEMES["exact_flow"], args.w)
    groups = {"all": np.ones(len(rows), bool)}
    if args.by_slip:
        slip = anchored_slip(rows, args.w)
        for lo, hi in SLIP_GROUPS:
            groups[f"slip {lo:g}-{hi:g} m"] = (slip >= lo) & (slip < hi)
    print(
        f"{args.designs} designs (seed {args.seed}"
        + ("" if args.w is None else f", w = {args.w:g} s")
        + f"), worst / median error (m), designs above {TOL:g} m"
    )
    print(f"{'variant':44s}" + "".join(f"{f'dt {dt:.4g} s':>28s}" for dt in steps))
    for name in args.variant or VARIANTS:
        errs = [
            np.abs(positions(rows, dt, VARIANTS[name], args.w) - ref).max(axis=(1, 2))
            for dt in steps
        ]
        for group, members in groups.items():
            label = name if group == "all" else f"  {group} ({members.sum()})"
            cells = "".join(f"{cell(err[members]):>28s}" for err in errs)
            print(f"{label:44s}" + cells, flush=True)


if __name__ == "__main__":
    main()
