"""`caterjax simulate MODEL --out DIR`: one run, its trajectory, summary and figure."""

from __future__ import annotations

from ..models import registry
from ..models.protocol import failed_checks
from ..solvers.integrate import check_run, simulate
from .common import parse_assignments, prepare_out


def add_parser(sub) -> None:
    sim = sub.add_parser("simulate", help="simulate one model run")
    sim.add_argument("model", choices=registry.names())
    sim.add_argument("--preset", help="a preset of the model (default: its first)")
    sim.add_argument("--activation", help="instant or thermal (default: the preset's)")
    sim.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="a parameter or static option; `caterjax params MODEL` lists them",
    )
    sim.add_argument("--t-end", type=float, default=6.0, help="duration in s (6)")
    sim.add_argument("--dt", type=float, default=None, help="largest step in s")
    sim.add_argument("--plot", action="store_true", help="also write a PNG figure")
    sim.add_argument("--out", required=True, help="output folder")
    sim.set_defaults(func=run)


def run(args) -> int:
    from ..io.files import trajectory_columns, write_json, write_table

    cls = registry.get(args.model)
    values, options = parse_assignments(args.set, cls)
    model, params = registry.build(
        args.model,
        preset_name=args.preset,
        activation=args.activation,
        options=options,
        values=values,
    )
    dt = model.default_dt if args.dt is None else args.dt
    check_run(args.t_end, dt, 1)
    out = prepare_out(args.out)
    traj = simulate(model, params, args.t_end, dt)
    summary = {
        "model": model.name,
        "activation": model.activation,
        "preset": args.preset or next(iter(cls.presets())),
        "n_segments": model.n_segments,
        "t_end": args.t_end,
        "dt": float(traj.t[1] - traj.t[0]),
        "ok": bool(traj.ok),
        "not_ok": failed_checks(model, traj),
        "params": params.as_dict(),
        **model.summary(params, traj),
    }
    write_table(out / "trajectory.csv", trajectory_columns(model, traj))
    write_json(out / "summary.json", summary)
    written = [out / "trajectory.csv", out / "summary.json"]
    if args.plot:
        from ..report.figures import plot_run

        figure = out / f"{model.name}.png"
        plot_run(model, params, traj, figure)
        written.append(figure)
    print(model.headline(summary))
    if not summary["ok"]:
        print(f"warning: the run is not ok: {'; '.join(summary['not_ok'])}")
    for path in written:
        print(f"wrote {path}")
    return 0
