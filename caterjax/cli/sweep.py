"""`caterjax sweep SPEC.toml --out DIR`: run a design sweep, write and summarise it.

Over several processes (sweeps/README.md, "Multi-process"): the same command in each,
with `--coordinator HOST:PORT --num-processes N --process-id I` (process 0 serves the
coordinator at HOST:PORT) or with `--distributed` (the cluster read from the
environment, as jax.distributed.initialize() does).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .common import plain, prepare_out, report_progress, show_notes


def add_parser(sub) -> None:
    sweep = sub.add_parser("sweep", help="run a design sweep (a TOML spec)")
    sweep.add_argument("spec")
    sweep.add_argument("--out", required=True, help="output folder")
    sweep.add_argument("--resume", action="store_true", help="skip chunks already written")
    sweep.add_argument(
        "--tol",
        type=plain(float),
        help="error tolerance of the final coordinates (m or rad; overrides sweep.tol):"
        " designs whose estimate exceeds it are re-run at halved steps",
    )
    sweep.add_argument(
        "--memory-mb", type=plain(float), help="memory budget per chunk (MB)"
    )
    sweep.add_argument(
        "--dtype",
        help="float64 (default) or float32 (overrides sweep.dtype): float32 runs about"
        " 2x faster, its rounding adds to each design's error (sweeps/README.md)",
    )
    sweep.add_argument(
        "--scheme",
        help="the integrator (overrides sweep.scheme): ars222 (default), imex_euler or"
        " exact_flow (the crawl's friction exact under a frozen load: within 1e-4 m at"
        " a 10x larger step or more, sweeps/README.md)",
    )
    sweep.add_argument(
        "--distributed",
        action="store_true",
        help="multi-process: jax.distributed.initialize(), the cluster (e.g. SLURM) read"
        " from the environment",
    )
    sweep.add_argument(
        "--coordinator",
        metavar="HOST:PORT",
        help="multi-process: address of process 0, which serves the coordinator"
        " (with --num-processes and --process-id)",
    )
    sweep.add_argument("--num-processes", metavar="N", help="multi-process: N >= 1")
    sweep.add_argument("--process-id", metavar="I", help="multi-process: 0 <= I < N")
    sweep.set_defaults(func=run)


PROCESS_FLAGS = ("--coordinator", "--num-processes", "--process-id")


def _integer(field: str, text: str, lower: int, upper: int, allowed: str) -> int:
    """`text` as an integer in lower..upper; InputError naming the field otherwise."""
    try:  # int() reads Python's "1_0" as 10 (--process-id 1_0 was process 10)
        value = int(text) if "_" not in text else None
    except ValueError:
        value = None
    if value is None or not lower <= value <= upper:
        raise InputError(f"{field} = {text!r} is not allowed; allowed: {allowed}")
    return value


def distributed_args(args) -> dict | None:
    """The keyword arguments of jax.distributed.initialize() that --coordinator,
    --num-processes and --process-id give (None without them), checked before any JAX
    work: PORT an integer 1..65535, N >= 1, 0 <= I < N, all three together."""
    given = [args.coordinator, args.num_processes, args.process_id]
    if all(v is None for v in given):
        return None
    if any(v is None for v in given):
        missing = [f for f, v in zip(PROCESS_FLAGS, given, strict=True) if v is None]
        named = [f for f, v in zip(PROCESS_FLAGS, given, strict=True) if v is not None]
        raise InputError(
            f"{' and '.join(named)} without {' and '.join(missing)} is not allowed;"
            f" allowed: all of {', '.join(PROCESS_FLAGS)} together, or none"
        )
    host, _, port = args.coordinator.rpartition(":")
    if not (host and port.isascii() and port.isdigit() and 1 <= int(port) <= 65535):
        raise InputError(
            f"--coordinator = {args.coordinator!r} is not allowed; allowed: HOST:PORT"
            " with PORT an integer 1..65535, e.g. localhost:1234 or 10.0.0.1:1234"
        )
    most = 2**31 - 1
    n = _integer(
        "--num-processes", args.num_processes, 1, most, f"an integer >= 1 (at most {most})"
    )
    i = _integer(
        "--process-id", args.process_id, 0, n - 1, f"an integer 0..{n - 1} (N = {n})"
    )
    return {"coordinator_address": args.coordinator, "num_processes": n, "process_id": i}


def status_lines(counts: list[dict]) -> list[str]:
    """'  2 designs (2 ok, 0 not ok): NOTE': one line per note of the designs' statuses
    (sweep.json's status_notes), over all the designs: a note may apply to designs that
    are ok (t_90 = inf, a spring that never switched) and to designs that are not."""
    return [
        f"  {e['designs']:,} design{'s' if e['designs'] != 1 else ''} ({e['ok']:,} ok,"
        f" {e['not_ok']:,} not ok): {e['note']}"
        for e in counts
    ]


def chunks_text(info: dict) -> str:
    """'1 chunk of 225 designs', '19 chunks of up to 212 designs': how sweep.json's run
    split its designs (the designs of one chunk, not its padding to the devices)."""
    count, size = info["chunks"], info["chunk_size"]
    designs = f"{size:,} design{'s' if size != 1 else ''}"
    return f"1 chunk of {designs}" if count == 1 else f"{count:,} chunks of up to {designs}"


def _progress(event) -> None:
    """The sweep's progress on stderr; its notes on the designs (before the first
    chunk) as `note: ...` lines on stdout, as `simulate` prints a run's."""
    from ..design.sweep_notes import SweepNotes

    if isinstance(event, SweepNotes):
        show_notes(event.lines())
    else:
        report_progress(event)


def run(args) -> int:
    import jax

    from ..design.processes import stop_connected

    cluster = distributed_args(args)
    if cluster is None and not args.distributed:
        return _sweep(args, distributed=False)
    flag = "--coordinator" if cluster is not None else "--distributed"
    # JAX's preemption service puts its own SIGTERM handler in place of ours
    # (`main.Terminated`), one that only marks a sync point that a program polls:
    # until 2026-12-25 SIGTERM (kill, a batch system's time limit) was ignored and
    # the sweep ran on to its end. Without it SIGTERM stops every process.
    jax.config.update("jax_enable_preemption_service", False)
    # Once connected, an interrupt or an error stops every process (until 2026-12-25
    # process 0's ended the others with an abort): in run_sweep, which stops them
    # itself, or around it (`stop_connected`), e.g. a Ctrl-C while initialize waited
    # for the others to connect, raised as it returns
    try:  # multi-process: see caterjax/design/processes.py and sweeps/README.md
        jax.distributed.initialize(**(cluster or {}))
    except (RuntimeError, ValueError) as err:  # not connected: no process to stop
        message = str(err).replace("\n", " ")
        raise InputError(
            f"{flag}: jax.distributed.initialize() failed: {message}"
        ) from None
    except KeyboardInterrupt as err:
        stop_connected(err)
        raise
    try:
        return _sweep(args, distributed=True)
    except (KeyboardInterrupt, Exception) as err:
        stop_connected(err)
        raise


def _sweep(args, distributed: bool) -> int:
    """`run` once jax.distributed is initialized where the flags ask for it."""
    import jax

    from ..design import metrics
    from ..design.spec import check_dtype, check_memory_mb, load_spec
    from ..design.spot_check import summary as spot_summary
    from ..design.sweep import check_resume, rate_text, run_sweep
    from ..design.table import no_best_reason

    memory_mb = args.memory_mb
    problem = None if memory_mb is None else check_memory_mb("--memory-mb", memory_mb)
    if problem:
        raise InputError(problem)
    dtype = None if args.dtype is None else check_dtype("--dtype", args.dtype)
    spec = load_spec(args.spec)
    if args.tol is not None or dtype is not None or args.scheme is not None:
        import dataclasses

        from ..design.spec import check_scheme
        from ..solvers.tolerance import check_tol

        tol = spec.tol if args.tol is None else check_tol("--tol", args.tol)
        scheme = spec.scheme
        if args.scheme is not None:
            scheme = check_scheme("--scheme", args.scheme, spec.setup)
        spec = dataclasses.replace(spec, tol=tol, dtype=dtype or spec.dtype, scheme=scheme)
        problem = None if dtype is None else spec.repeated_point("--dtype")
        if problem:
            raise InputError(f"spec {args.spec}: {problem}")
    out = prepare_out(args.out)
    if args.resume:  # a refused resume prints its error only, no banner before it
        check_resume(spec, out)
    n_designs = spec.n_points * len(spec.setup.n_segments)
    main = jax.process_index() == 0
    if main:
        varied = ", ".join(spec.names) or "nothing (n_segments only)"
        print(
            f"sweep {args.spec}: {n_designs:,} {spec.method}"
            f" design{'s' if n_designs != 1 else ''} over {varied}"
            f" ({spec.dtype}, {spec.scheme})"
        )
    result = run_sweep(
        spec, out, resume=args.resume, memory_mb=memory_mb, progress=_progress
    )
    if distributed:
        # every process leaves the coordination service together, here, with the
        # backends still up, as JAX's documentation asks; left to JAX's exit hook
        # (after it has torn the backends down) process 0 once aborted in its gRPC
        # server's teardown after a complete sweep (2026-12-24, exit status -6)
        jax.distributed.shutdown()
    if not main:
        return 0
    from ..report.sweep_figures import plot_sweep

    plot_sweep(spec, result.table, result.best, out / "sweep.png")
    table, run_info = result.table, result.info["runs"][-1]
    model = spec.setup.model(max(spec.setup.n_segments))
    failed = int(np.sum(table["ok"] == 0))
    missed = int(np.sum(table["tol_met"] == 0))
    # NaN: a one-step run has no estimate (numpy warned of an all-NaN slice and the
    # line said "nan", until 2026-12-25)
    estimated = table["err_est"][~np.isnan(table["err_est"])]
    worst = f"{np.max(estimated):.2g}" if len(estimated) else "none (all NaN)"
    tol_text = f"tol {spec.tol:g}: {missed:,} missed it; " if spec.tol else ""
    print(
        f"error estimate: {tol_text}largest err_est {worst}, step used"
        f" {np.nanmin(table['dt_used']):g}..{np.nanmax(table['dt_used']):g} s"
    )
    rate = run_info["designs_per_s"]
    shown = f", {rate_text(rate)}" if rate else ""
    n_proc = result.info["processes"]
    where = f" in {n_proc} processes" if n_proc > 1 else ""
    print(
        f"{n_designs - failed:,} ok, {failed:,} not ok;"
        f" {chunks_text(result.info)} on {len(run_info['devices'])} device(s){where},"
        f" {run_info['seconds']:.1f} s{shown}"
    )
    if result.info["status_notes"]:  # (until 2026-12-25 of the designs not ok only)
        print(f"the notes in the designs' status, over all {n_designs:,}:")
        for line in status_lines(result.info["status_notes"]):
            print(line)
    if result.info["spot_check"] is not None:
        print(spot_summary(result.info["spot_check"]))
    if missed and spec.dtype == "float32":
        # a possible cause, not a finding: until 2026-12-25 this said "float64 meets
        # it", which crawl_gait_timing.toml --tol 1e-4 refutes (its two resonant
        # designs miss tol at dt/8 in float64 too, err_est 3.3e-4 m)
        print(
            "float32's rounding can keep a design's estimate above tol at every step"
            " (sweeps/README.md, Throughput): rerun in float64 (--dtype float64) to"
            " tell that from a run that the halvings did not resolve"
        )
    best = result.best
    if best is None:
        print(no_best_reason(spec, table))
    else:
        unit = metrics.unit(model, spec.metric)
        # n_segments where the model has that option (a lift's best said "= 1")
        shown = (*spec.names, *(["n_segments"] if "n_segments" in model.options else []))
        values = ", ".join(f"{n} = {best[n]:.6g}" for n in shown)
        print(
            f"best ({'max' if spec.maximize else 'min'} {spec.metric}): design"
            f" {best['design']}: {values}: {spec.metric} = {best[spec.metric]:.6g} {unit}"
        )
    parquet = ", results.parquet" if result.info["parquet"] else ""
    print(f"wrote {out}/results.csv{parquet}, sweep.json, sweep.png")
    return 0
