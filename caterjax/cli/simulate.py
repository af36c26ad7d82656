"""`caterjax simulate MODEL --out DIR`: one run, its trajectory, summary and figure."""

from __future__ import annotations

from ..models import registry
from ..models.protocol import Model, coordinate_unit, failed_checks
from ..solvers.integrate import simulate
from ..solvers.run_limits import check_run, default_step, sample_bytes
from ..solvers.schemes import SCHEMES, scheme_named
from ..solvers.tolerance import MAX_REFINEMENTS, check_tol, next_level
from .common import parse_assignments, plain, prepare_out, show_notes


def _presets_text() -> str:
    """'paper (instant), prototype (thermal); default: paper': the registered models'
    presets with their activations, the first the default."""
    named = {}
    for name in registry.names():
        for preset, (_, activation) in registry.get(name).presets().items():
            named.setdefault(preset, activation)
    shown = ", ".join(f"{k} ({a} activation)" for k, a in named.items())
    return f"{shown}; default: {next(iter(named))}"


def add_parser(sub) -> None:
    sim = sub.add_parser("simulate", help="simulate one model run")
    sim.add_argument("model", choices=registry.names())
    sim.add_argument("--preset", help=f"a preset of the model: {_presets_text()}")
    sim.add_argument("--activation", help="instant or thermal (default: the preset's)")
    sim.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="a parameter or static option; `caterjax params MODEL` lists them",
    )
    sim.add_argument(
        "--programme",
        metavar="FILE.toml",
        help="a programme file (models with a programme option: planar);"
        " programmes/README.md",
    )
    sim.add_argument(
        "--t-end",
        type=plain(float),
        default=None,
        help="duration in s (default: the programme's length if played once, else 6)",
    )
    steps = ", ".join(f"{n} {registry.get(n).default_dt:g}" for n in registry.names())
    sim.add_argument(
        "--dt",
        type=plain(float),
        default=None,
        help=f"largest step in s (default: {steps}; half --t-end for a shorter run)",
    )
    sim.add_argument(
        "--tol",
        type=plain(float),
        default=None,
        help="error tolerance of the final coordinates (m or rad): the step is halved"
        " until the error estimate meets it (at most 4 times)",
    )
    sim.add_argument(
        "--scheme",
        default="ars222",
        help=f"the integrator: {', '.join(SCHEMES)} (default ars222; exact_flow: the"
        " crawl's friction exact under a frozen load, accurate at larger steps,"
        " docs/model.md 8.6)",
    )
    sim.add_argument("--plot", action="store_true", help="also write a PNG figure")
    sim.add_argument(
        "--animate", action="store_true", help="also write DIR/animation.gif of the body"
    )
    sim.add_argument("--out", required=True, help="output folder")
    sim.set_defaults(func=run)


def run(args) -> int:
    from ..errors import InputError
    from ..io.files import staged, trajectory_table, write_json, write_table

    cls = registry.get(args.model)
    values, options = parse_assignments(args.set, cls)
    if args.programme is not None:
        if "programme" not in cls.options:
            raise InputError(
                f"--programme is not allowed for {cls.name}: it has no programme"
                " (models with one: "
                + ", ".join(
                    m for m in registry.names() if "programme" in registry.get(m).options
                )
                + ")"
            )
        from ..io.programme import load_programme

        options["programme"] = programme = load_programme(args.programme)
        wanted = options.get("n_segments", programme.n_segments)
        if isinstance(wanted, int) and wanted != programme.n_segments:
            raise InputError(
                f"--set n_segments = {wanted} is not allowed with --programme"
                f" {args.programme}: that programme is for {programme.n_segments}"
                f" segments; allowed: n_segments = {programme.n_segments} (the default"
                " with it) or a programme for that many"
            )
    model, params = registry.build(
        args.model,
        preset_name=args.preset,
        activation=args.activation,
        options=options,
        values=values,
    )
    natural = model.run_time(params)
    t_end = args.t_end if args.t_end is not None else (natural or 6.0)
    dt = default_step(model, t_end) if args.dt is None else args.dt
    # a message names what the user wrote (--t-end, --dt), or says whose default it is
    default_t = "t_end (the programme's length)" if natural else "t_end (the default)"
    per_sample = sample_bytes(model, params)  # the saved trajectory fits in memory
    check_run(
        t_end,
        dt,
        1,
        per_sample,
        horizon="--t-end" if args.t_end is not None else default_t,
        step="--dt" if args.dt is not None else f"dt (the {model.name} model's default)",
        remedy="a larger --dt or a shorter --t-end",
    )
    if args.animate and type(model).scene is Model.scene:  # not overridden
        drawn = [n for n in registry.names() if registry.get(n).scene is not Model.scene]
        raise InputError(
            f"--animate is not allowed for {model.name}: it has no scene; allowed: a"
            f" model that draws one ({', '.join(drawn) or 'none registered'})"
        )
    scheme = scheme_named("--scheme", args.scheme, model)
    tol = check_tol("--tol", args.tol)
    out = prepare_out(args.out)
    notes = model.run_notes(params, t_end)  # plain Python, on the values given
    level = 0
    while True:  # the step halvings the estimate asks for (solvers.tolerance.next_level)
        h = dt / 2**level
        traj = simulate(model, params, t_end, h, estimate_error=True, scheme=scheme)
        err_est = float(traj.err_est)
        if tol is None or err_est <= tol or level >= MAX_REFINEMENTS:
            break
        finer = int(next_level(level, err_est, tol, scheme.order, MAX_REFINEMENTS))
        try:  # a halving past the run limits ends the refinement, said (not refused)
            check_run(t_end, dt / 2**finer, 1, per_sample)
        except InputError as err:
            # until 2026-12-25 refused after the runs before it, naming a dt never given
            notes.append(
                f"--tol {tol:g} not met: the estimate asked for dt = {dt / 2**finer:g} s,"
                f" which is refused: {err}"
            )
            break
        level = finer
    tol_met = tol is None or err_est <= tol
    # with the numbers: the sweep's note named its row's columns, "(err_est, dt_used)",
    # and summary.json has no dt_used (until 2026-12-25)
    missed = (
        []
        if tol_met
        else [
            f"the error estimate {err_est:.3g} {coordinate_unit(model)} exceeds --tol"
            f" {tol:g} at the smallest step tried, dt = {float(traj.h):g} s"
        ]
    )
    if traj.ok:  # the metric flags' notes (a sweep row's), read from the states
        values, flags = model.metrics(params, traj)
        said = model.flag_notes({k: float(v) for k, v in values.items()})
        # not those the headline states (until 2026-12-25 a lift that never lifted
        # said "never reached" and then "note: 90 deg not reached (t_90 = inf)")
        shown = [k for k in said if k in flags and k not in model.headline_flags]
        notes += [said[k] for k in shown if not bool(flags[k])]
    summary = {
        "model": model.name,
        "activation": model.activation,
        "preset": args.preset or next(iter(cls.presets())),
        "n_segments": model.n_segments,
        "t_end": t_end,
        "dt": float(traj.h),
        "scheme": scheme.name,
        "err_est": err_est,
        "tol": tol,
        "tol_met": tol_met,
        "ok": bool(traj.ok) and tol_met,
        "not_ok": failed_checks(model, traj) + missed,
        "notes": notes,
        "params": params.as_dict(),
        **model.summary(params, traj),
    }
    written = ["trajectory.csv", "summary.json"]
    # an earlier run's figure of any model (or animation) is not left beside this one's
    outputs = [*written, *(f"{name}.png" for name in registry.names()), "animation.gif"]
    with staged(out, outputs) as stage:
        write_table(stage / "trajectory.csv", trajectory_table(model, traj))
        write_json(stage / "summary.json", summary)
        if args.plot:
            from ..report.figures import plot_run

            written.append(f"{model.name}.png")
            plot_run(model, params, traj, stage / written[-1], summary["not_ok"])
        if args.animate:
            from ..report.animation import animate

            written.append("animation.gif")
            animate(model, params, traj, stage / written[-1], not_ok=summary["not_ok"])
    print(model.headline(summary))
    show_notes(notes)
    if not summary["ok"]:
        print(f"warning: the run is not ok: {'; '.join(summary['not_ok'])}")
    for name in written:
        print(f"wrote {out / name}")
    return 0
