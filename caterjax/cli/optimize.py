"""`caterjax optimize SPEC.toml --out DIR`: improve a design by gradient, report it."""

from __future__ import annotations

import dataclasses
import math
import time

from .common import prepare_out, report_progress, show_notes


def add_parser(sub) -> None:
    opt = sub.add_parser("optimize", help="gradient-based design optimisation (TOML spec)")
    opt.add_argument("spec")
    opt.add_argument("--out", required=True, help="output folder")
    opt.set_defaults(func=run)


def run(args) -> int:
    import jax
    import jax.numpy as jnp

    from ..design import metrics
    from ..design.optimize import optimize
    from ..design.optimize_spec import load_optimize_spec
    from ..io.files import write_json
    from ..models.protocol import coordinate_unit
    from ..version import version

    t0 = time.perf_counter()
    spec = load_optimize_spec(args.spec)
    model = spec.setup.model(spec.setup.n_segments[0])
    # " m/s" after a number, nothing for a dimensionless objective (cost_of_transport:
    # until 2026-12-24 "start 592914 , best ..." with a space before the comma)
    unit = f" {metrics.unit(model, spec.objective)}".rstrip()
    out = prepare_out(args.out)
    goal = "maximise" if spec.maximize else "minimise"
    print(f"optimize {args.spec}: {goal} {spec.objective} over {', '.join(spec.names)}")
    spec = dataclasses.replace(
        spec, settings=dataclasses.replace(spec.settings, progress=report_progress)
    )
    result = optimize(spec)
    seconds = time.perf_counter() - t0
    document = dict(
        dataclasses.asdict(result),
        spec_file=str(args.spec),
        spec=spec.document,
        caterjax_version=version(),
        jax_version=jax.__version__,
        dtype=jnp.dtype(jnp.result_type(float)).name,
        seconds=seconds,
    )
    write_json(out / "optimize.json", document)
    # each parameter in its unit (until 2026-12-25 none: "V  8  9.33716")
    print(f"{'parameter':>12s} {'start':>12s} {'best':>12s}  unit")
    for name in spec.names:
        shown = spec.setup.params_type.info(name)["unit"]
        print(f"{name:>12s} {result.start[name]:12.6g} {result.best[name]:12.6g}  {shown}")
    rel = result.relative_improvement
    shown = f" ({100 * rel:+.1f} %)" if rel is not None else ""
    print(
        f"{spec.objective}: start {result.start_value:.6g}{unit}, best"
        f" {result.best_value:.6g}{unit}; improvement {result.improvement:+.6g}{unit}"
        f"{shown}"
    )
    for i, s in enumerate(result.starts):
        passes = f" in {s['passes']} multiplier passes" if s["passes"] > 1 else ""
        # a failed start (objective NaN) is infeasible too, but violates no constraint
        violates = not s["feasible"] and math.isfinite(s["objective"])
        print(
            f"  start {i}: {spec.objective} = {s['objective']:.6g}"
            f"{unit if math.isfinite(s['objective']) else ''}, {s['status']},"
            f" {s['iterations']} iterations{passes}"
            f"{', violates a constraint' if violates else ''}"
        )
    for r in result.refits:
        print(
            f"  refit from the best ({r['reason']}): {spec.objective} ="
            f" {r['objective']:.6g}{unit}, {r['status']}, {r['iterations']} iterations"
        )
    start, best = result.accuracy["start"], result.accuracy["best"]
    coordinate = coordinate_unit(model)
    tol = (
        ""
        if result.tol is None
        else f" (tol {result.tol:g}: {'met' if result.tol_met else 'NOT met'})"
    )
    print(
        f"step error (docs/model.md 8.5): dt {best['dt_used']:.4g} s; err_est start"
        f" {start['err_est']:.3g}, best {best['err_est']:.3g} {coordinate}{tol};"
        f" {spec.objective} start {start['metric_error'][spec.objective]:+.3g}, best"
        f" {best['metric_error'][spec.objective]:+.3g}{unit} (its error at this step)"
    )
    for h in result.constraints:
        state = "holds" if h["holds"] else "VIOLATED"
        if h["holds"] and not h["exactly"]:
            state = f"holds within ctol = {spec.ctol:g} of its bound"
        shadow = "".join(
            f"; d {spec.objective} / d {side} bound {x:+.3g}{unit} per"
            f" {metrics.unit(model, h['metric']) or '1'}"
            for side, x in h["sensitivity"].items()
            if x
        )
        held = f" {metrics.unit(model, h['metric'])}".rstrip()
        print(f"  constraint {h['constraint']}: {h['value']:.6g}{held} ({state}){shadow}")
    show_notes(result.notes)
    print(f"wrote {out}/optimize.json ({seconds:.1f} s)")
    return 0
