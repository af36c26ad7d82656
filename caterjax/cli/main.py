"""The `caterjax` command line (MODEL_SPEC section 6).

    caterjax simulate crawl|lift [--preset paper|prototype] [--activation instant|thermal]
                     [--set NAME=VALUE ...] [--t-end S] [--dt S] [--plot] --out DIR
    caterjax fit RECIPE.toml --out DIR
    caterjax sweep SPEC.toml --out DIR [--resume] [--memory-mb MB] [--distributed]
    caterjax optimize SPEC.toml --out DIR
    caterjax check-grad [--model all|crawl|lift] [--activation all|instant|thermal]

Bad input prints one line naming the field, the value and what is allowed, and exits
with status 2 before anything is compiled or written.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..errors import InputError, closest, require_finite

STATIC_NAMES = ("n_segments",)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2, no usage dump
        raise InputError(message)


def parse_assignments(items, params_type) -> tuple[dict, dict]:
    """`NAME=VALUE` strings -> (parameter values, static settings such as n_segments).

    VALUE is a number, or for m a comma-separated list (one mass per segment).
    """
    values, static = {}, {}
    names = params_type.names()
    for item in items or []:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError(f"--set {item!r} is not allowed: write NAME=VALUE")
        if name in STATIC_NAMES:
            number = require_finite(name, text)
            static[name] = int(number) if number.is_integer() else number
            continue
        if name not in names:
            raise InputError(
                f"unknown parameter {name!r} in --set{closest(name, names + STATIC_NAMES)}"
            )
        parts = [require_finite(name, p) for p in text.split(",")]
        values[name] = parts[0] if len(parts) == 1 else parts
    return values, static


def _simulate_setup(args):
    """Validate everything and build (model, params) before any tracing."""
    from ..models.crawl import CrawlModel
    from ..models.lift import LiftModel
    from ..models.parameters import lift_params, preset

    params, activation = preset(args.model, args.preset)
    activation = args.activation or activation
    values, static = parse_assignments(args.set, type(params))
    if args.model == "crawl":
        model = CrawlModel(n_segments=static.get("n_segments", 2), activation=activation)
        params = params.replace(**values)
    else:
        if static:
            raise InputError("n_segments is not allowed for lift: it has one segment")
        model = LiftModel(activation=activation)
        params = lift_params(params, **values)
    params.check(model.n_segments)
    return model, params


def cmd_simulate(args) -> int:
    from ..io.files import trajectory_columns, write_json, write_table
    from ..solvers.integrate import _check_run, accelerations, simulate
    from ..solvers.trajectory import displacement, mean_speed, peak_angle, time_to_angle

    model, params = _simulate_setup(args)
    dt = model.default_dt if args.dt is None else args.dt
    _check_run(args.t_end, dt, 1)
    out = Path(args.out)
    traj = simulate(model, params, args.t_end, dt)
    summary = {
        "model": model.kind,
        "activation": model.activation,
        "preset": args.preset,
        "n_segments": model.n_segments,
        "t_end": args.t_end,
        "dt": float(traj.t[1] - traj.t[0]),
        "ok": bool(traj.ok),
        "params": params.as_dict(),
    }
    if model.kind == "crawl":
        summary["displacement"] = displacement(traj)
        summary["mean_speed"] = mean_speed(traj)
    else:
        t90, _ = time_to_angle(traj)
        summary["t_90"] = float(t90)
        summary["peak_angle"] = float(peak_angle(traj))
    write_table(out / "trajectory.csv", trajectory_columns(model, traj))
    write_json(out / "summary.json", summary)
    written = [out / "trajectory.csv", out / "summary.json"]
    if args.plot:
        from ..report.figures import plot_crawl, plot_lift

        figure = out / f"{model.kind}.png"
        if model.kind == "crawl":
            plot_crawl(model, traj, accelerations(model, params, traj), figure)
        else:
            plot_lift(model, traj, figure)
        written.append(figure)
    _report(model, summary, written)
    return 0


def _report(model, summary, written) -> None:
    if model.kind == "crawl":
        disp = ", ".join(f"{x:.4f}" for x in summary["displacement"].tolist())
        print(f"crawl, {model.activation}: displacement per segment (m): {disp}")
    else:
        t90 = summary["t_90"]
        shown = f"{t90:.4f} s" if t90 != float("inf") else "never reached"
        print(f"lift, {model.activation}: time to 90 deg: {shown}")
    if not summary["ok"]:
        print("warning: the run diverged (non-finite state); try a smaller --dt")
    for path in written:
        print(f"wrote {path}")


def cmd_fit(args) -> int:
    from ..report.fit_report import run_recipe

    return run_recipe(args.recipe, args.out)


def cmd_check_grad(args) -> int:
    from ..inference.gradcheck import cases, check, table
    from ..io.files import write_json

    chosen = [c for c in cases() if args.model in ("all", c.model.kind)]
    chosen = [c for c in chosen if args.activation in ("all", c.model.activation)]
    report, bad = {}, 0
    for case in chosen:
        rows = check(case)
        report[case.name] = rows
        bad += sum(not r["ok"] for r in rows)
        print("\n".join(table(case.name, rows)) + "\n")
    if args.out:
        write_json(Path(args.out) / "check_grad.json", report)
    n = sum(len(rows) for rows in report.values())
    print(f"{n - bad} of {n} derivatives agree (reverse, forward, central differences)")
    return 1 if bad else 0


def cmd_sweep(args) -> int:
    from ..design.sweep import sweep_command

    if args.distributed:
        import jax

        try:  # multi-host: see caterjax/sweep.py and sweeps/README.md
            jax.distributed.initialize()
        except (RuntimeError, ValueError) as err:
            raise InputError(
                f"--distributed: jax.distributed.initialize() failed: {err}"
            ) from None
    return sweep_command(args.spec, args.out, resume=args.resume, memory_mb=args.memory_mb)


def cmd_optimize(args) -> int:
    from ..design.optimize import optimize_command

    return optimize_command(args.spec, args.out)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="caterjax", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sim = sub.add_parser("simulate", help="simulate the crawl or lift model")
    sim.add_argument("model", choices=("crawl", "lift"))
    sim.add_argument("--preset", default="paper", help="paper (default) or prototype")
    sim.add_argument("--activation", help="instant or thermal (default: the preset's)")
    sim.add_argument("--set", action="append", metavar="NAME=VALUE", help="a parameter")
    sim.add_argument("--t-end", type=float, default=6.0, help="duration in s (6)")
    sim.add_argument("--dt", type=float, default=None, help="largest step in s")
    sim.add_argument("--plot", action="store_true", help="also write a PNG figure")
    sim.add_argument("--out", required=True, help="output folder")
    sim.set_defaults(func=cmd_simulate)
    fit = sub.add_parser("fit", help="fit parameters to measurements (a TOML recipe)")
    fit.add_argument("recipe")
    fit.add_argument("--out", required=True, help="output folder")
    fit.set_defaults(func=cmd_fit)
    sweep = sub.add_parser("sweep", help="run a design sweep (a TOML spec)")
    sweep.add_argument("spec")
    sweep.add_argument("--out", required=True, help="output folder")
    sweep.add_argument("--resume", action="store_true", help="skip chunks already written")
    sweep.add_argument("--memory-mb", type=float, help="memory budget per chunk (MB)")
    sweep.add_argument(
        "--distributed",
        action="store_true",
        help="multi-host: jax.distributed.initialize()",
    )
    sweep.set_defaults(func=cmd_sweep)
    opt = sub.add_parser("optimize", help="gradient-based design optimisation (TOML spec)")
    opt.add_argument("spec")
    opt.add_argument("--out", required=True, help="output folder")
    opt.set_defaults(func=cmd_optimize)
    grad = sub.add_parser(
        "check-grad", help="reverse vs forward mode vs central differences, per parameter"
    )
    grad.add_argument("--model", choices=("all", "crawl", "lift"), default="all")
    grad.add_argument("--activation", choices=("all", "instant", "thermal"), default="all")
    grad.add_argument("--out", help="also write DIR/check_grad.json")
    grad.set_defaults(func=cmd_check_grad)
    return parser


def main(argv=None) -> int:
    import jax

    # The command line computes in float64: files are for people, accuracy first.
    jax.config.update("jax_enable_x64", True)
    # Compiled programs are cached on disk, so a rerun of a recipe or sweep skips most
    # of its compilation; CATERJAX_CACHE_DIR="" turns this off.
    cache = os.environ.get("CATERJAX_CACHE_DIR", str(Path.home() / ".cache/caterjax/xla"))
    if cache:
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except InputError as err:
        print(f"caterjax: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
