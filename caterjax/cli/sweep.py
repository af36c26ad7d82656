"""`caterjax sweep SPEC.toml --out DIR`: run a design sweep, write and summarise it."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .common import prepare_out, report_progress


def add_parser(sub) -> None:
    sweep = sub.add_parser("sweep", help="run a design sweep (a TOML spec)")
    sweep.add_argument("spec")
    sweep.add_argument("--out", required=True, help="output folder")
    sweep.add_argument("--resume", action="store_true", help="skip chunks already written")
    sweep.add_argument(
        "--tol",
        type=float,
        help="error tolerance of the final coordinates (m or rad; overrides sweep.tol):"
        " designs whose estimate exceeds it are re-run at halved steps",
    )
    sweep.add_argument("--memory-mb", type=float, help="memory budget per chunk (MB)")
    sweep.add_argument(
        "--distributed",
        action="store_true",
        help="multi-host: jax.distributed.initialize()",
    )
    sweep.set_defaults(func=run)


def run(args) -> int:
    import jax

    from ..design import metrics
    from ..design.spec import check_memory_mb, load_spec
    from ..design.sweep import run_sweep

    if args.distributed:
        try:  # multi-host: see caterjax/design/sweep.py and sweeps/README.md
            jax.distributed.initialize()
        except (RuntimeError, ValueError) as err:
            raise InputError(
                f"--distributed: jax.distributed.initialize() failed: {err}"
            ) from None
    memory_mb = args.memory_mb
    problem = None if memory_mb is None else check_memory_mb("--memory-mb", memory_mb)
    if problem:
        raise InputError(problem)
    spec = load_spec(args.spec)
    if args.tol is not None:
        import dataclasses

        from ..solvers.integrate import check_tol

        spec = dataclasses.replace(spec, tol=check_tol("--tol", args.tol))
    out = prepare_out(args.out)
    n_designs = spec.n_points * len(spec.setup.n_segments)
    main = jax.process_index() == 0
    if main:
        varied = ", ".join(spec.names) or "nothing (n_segments only)"
        print(f"sweep {args.spec}: {n_designs:,} {spec.method} designs over {varied}")
    result = run_sweep(
        spec, out, resume=args.resume, memory_mb=memory_mb, progress=report_progress
    )
    if not main:
        return 0
    from ..report.sweep_figures import plot_sweep

    plot_sweep(spec, result.table, result.best, out / "sweep.png")
    table, run_info = result.table, result.info["runs"][-1]
    failed = int(np.sum(table["ok"] == 0))
    missed = int(np.sum(table["tol_met"] == 0))
    worst = np.nanmax(table["err_est"]) if len(table["err_est"]) else np.nan
    tol_text = f"tol {spec.tol:g}: {missed:,} missed it; " if spec.tol else ""
    print(
        f"error estimate: {tol_text}largest err_est {worst:.2g}, step used"
        f" {np.nanmin(table['dt_used']):g}..{np.nanmax(table['dt_used']):g} s"
    )
    rate = run_info["designs_per_s"]
    shown = f", {rate:,.0f} designs/s" if rate else ""
    print(
        f"{n_designs - failed:,} ok, {failed:,} not ok (diverged or ran away); chunks of"
        f" {result.info['chunk_size']:,} on {len(run_info['devices'])} device(s),"
        f" {run_info['seconds']:.1f} s{shown}"
    )
    best = result.best
    if best is None:
        print("no design ran without diverging")
    else:
        unit = metrics.unit(spec.setup.model(max(spec.setup.n_segments)), spec.metric)
        values = ", ".join(f"{n} = {best[n]:.6g}" for n in (*spec.names, "n_segments"))
        print(
            f"best ({'max' if spec.maximize else 'min'} {spec.metric}): design"
            f" {best['design']}: {values}: {spec.metric} = {best[spec.metric]:.6g} {unit}"
        )
    print(f"wrote {out}/results.csv, sweep.json, sweep.png")
    return 0
