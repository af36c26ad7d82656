"""Design sweeps: batched, chunked, sharded over devices, streamed to disk, resumable.

    result = run_sweep(load_spec("sweeps/crawl_stroke_stiffness.toml"), "results/s")

Execution. Each n_segments value compiles one program that simulates a chunk of
designs with `caterjax.simulate_batch` (states laid out (channels, designs)) and
returns only the model's metrics (`design.metrics`), vmapped over the designs. Varied
parameters carry the design axis; all others are passed once, unbatched, so work that
depends on them only (the gait signals, when t_phase and w are fixed) is done once per
step. Designs run in chunks of one size: as few as a memory budget allows, of equal
size, rounded up to a multiple of the device count (the last chunk is padded, so each
program compiles once; designs that fit in one chunk are one chunk, padded to the
multiple). Every chunk's batched inputs are placed with
NamedSharding(Mesh(local devices, ('d',)), P('d')), and XLA partitions the program over
the devices; with one device this is plain jit.

Output (out = DIR): a part per chunk, then the merged results.csv (results.parquet with
pyarrow) and sweep.json (the spec, provenance, chunking, devices, timing, best design,
the model's notes on the designs, `design.sweep_notes`, and the spot check of a few
designs against a float64 reference, `design.spot_check`);
the command line adds DIR/sweep.png. How the folder is written, resumed and replaced:
`design.output_folder`. Several processes (one machine or many) share the chunks:
`design.processes`.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import platform
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ..errors import InputError, require_type
from ..io.files import atomic_path, write_json
from ..solvers.schemes import SCHEMES
from ..solvers.tolerance import MAX_REFINEMENTS, refine_to_tol
from ..version import version
from . import metrics
from .chunks import chunk_size, plan
from .columns import chunk_rows, columns, unit
from .constraints import VIOLATED_NOTE
from .output_folder import (
    clear,
    comparable_options,
    comparable_spec,
    part_done,
    read_table,
    resumed_run,
    run_folder,
    swap,
    write_merged,
)
from .processes import (
    Processes,
    ProcessesStopping,
    interrupted_record,
    process_text,
    total_record,
)
from .spec import SweepSpec, check_memory_mb
from .spot_check import spot_check
from .sweep_notes import SweepNotes, design_notes
from .table import best_design, to_csv


def _program(spec: SweepSpec, model, devices):
    """(varied (C,) arrays by name, coarse, substeps) -> ((metrics, flags), samples) as
    numpy, sharded over the devices, at largest step spec.setup.dt / substeps (None: 1),
    with the error estimate; the fixed parameters are placed once, replicated.
    substeps is a run-time value (simulate_batch's), so every refinement level runs one
    program. The samples are kept at the first level's times at every level (spaced as
    metric_dt asks at spec.setup.dt), so that with a tolerance a refinement's estimate
    can use its last run's samples (coarse given, not None; `refine_to_tol`); without
    one, or for a model whose estimate compares every step (Model.estimate_every_step),
    there are none (samples None)."""
    setup = spec.setup
    spacing = metrics.sample_spacing(setup.dt, setup.metric_dt)
    # a model whose estimate compares every step cannot reuse a run's samples
    keep = spec.tol is not None and not model.estimate_every_step

    def chunk(varied, base, coarse, substeps):
        params = setup.with_values(base, varied)
        out = metrics.evaluate_batch(
            model,
            params,
            setup.t_end,
            setup.dt,
            spacing,
            estimate_error=True,
            dtype=jnp.dtype(spec.dtype),
            scheme=SCHEMES[spec.scheme],
            samples=keep,
            coarse=coarse,
            substeps=substeps,
        )
        return out if keep else (out, None)

    mesh = Mesh(np.array(devices), ("d",))
    batch = NamedSharding(mesh, PartitionSpec("d"))
    whole = NamedSharding(mesh, PartitionSpec())
    base = jax.device_put(setup.base_params(), whole)
    # (coarse None or not, substeps None or not: programs compiled as each is first
    # called)
    fn = jax.jit(chunk, in_shardings=(batch, whole, batch, whole))

    def program(varied, coarse, substeps):
        coarse = None if coarse is None else jax.device_put(coarse, batch)
        varied = jax.device_put(varied, batch)
        return jax.tree.map(np.asarray, fn(varied, base, coarse, substeps))

    return program


def _fixing(spec: SweepSpec) -> dict:
    """What fixes the numbers: the spec (less its memory budget), its dtype, scheme and
    tol, caterjax's version and, where the model has any, its static options by their
    content (a planar programme's phases: the spec names only its file) (a resume must
    have them all alike)."""
    fixing = {
        "spec": comparable_spec(spec.document),
        "dtype": spec.dtype,
        "scheme": spec.scheme,
        "version": version(),
        "tol": spec.tol,
    }
    if spec.setup.options:  # (absent otherwise: the crawl's and lift's fingerprints)
        fixing["options"] = comparable_options(spec.setup.options)
    return fixing


def _fingerprint(spec: SweepSpec) -> str:
    """Hash of `_fixing`."""
    text = json.dumps(_fixing(spec), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def check_resume(spec: SweepSpec, out) -> None:
    """InputError when `run_sweep(spec, out, resume=True)` would refuse to continue
    what DIR holds (a sweep.json that is not a sweep record, or one of another spec,
    dtype, scheme, tol or caterjax version); reads DIR, writes nothing. The command
    line asks this before it prints anything, so that a refused run prints only its
    error."""
    resumed_run(Path(out), _fingerprint(spec), _fixing(spec))


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """table: columns by name (as read_table); best: best_design; info: sweep.json."""

    table: dict
    best: dict | None
    info: dict


@dataclasses.dataclass(frozen=True)
class ChunkDone:
    """Progress event: one chunk of designs computed (str() is a one-line report)."""

    index: int  # 1-based, of this process's chunks
    of: int
    n_segments: int | None  # None for a model without that option (the lift)
    designs: int
    seconds: float
    compiling: bool  # the time includes compiling the chunk's program
    process: tuple[int, int] = (0, 1)  # (index, count) of the processes

    def __str__(self) -> str:
        note = " (includes compiling)" if self.compiling else ""
        # a lift's said "(n_segments 1)", an option it does not have (until 2026-12-25)
        shown = "" if self.n_segments is None else f" (n_segments {self.n_segments})"
        return (
            f"sweep: {process_text(self.process)}chunk {self.index}/{self.of}{shown}:"
            f" {self.designs:,} design{'s' if self.designs != 1 else ''} in"
            f" {self.seconds:.2f} s,"
            f" {rate_text(self.designs / self.seconds)}{note}"
        )


def rate_text(rate: float) -> str:
    """'12,345 designs/s', or three significant digits below 100 ('0.25 designs/s':
    a slow design, thermal or long, is not shown as 0)."""
    return f"{rate:,.0f} designs/s" if rate >= 100 else f"{rate:.3g} designs/s"


@dataclasses.dataclass(frozen=True)
class ChunksSkipped:
    """Progress event: chunks already written by an earlier run (on resume)."""

    count: int
    process: tuple[int, int] = (0, 1)  # (index, count) of the processes

    def __str__(self) -> str:
        where = process_text(self.process)
        return f"sweep: {where}{self.count} chunk(s) already written, not recomputed"


@dataclasses.dataclass(frozen=True)
class SweepInterrupted:
    """Progress event: the run was interrupted (Ctrl-C, SIGTERM, a broken pipe); what
    DIR now holds. folder: where the parts and sweep.json are (DIR, or DIR/.next beside
    a previous complete result)."""

    chunks_written: int  # parts in the folder, this run's and earlier runs'
    chunks: int
    designs_written: int
    designs: int
    folder: str

    def __str__(self) -> str:
        return (
            f"sweep: stopped with {self.chunks_written:,} of {self.chunks:,} chunks"
            f" written ({self.designs_written:,} of {self.designs:,} designs) in"
            f" {self.folder}/parts; {self.folder}/sweep.json records this run"
        )


# the last gather of a run: a process there does no more work (`Processes.wait_stopped`)
END = "merged"


class Tally:
    """What this process's run has done so far, as sweep.json's run record (also of a
    run that is interrupted: `record(interrupted=True)`)."""

    def __init__(self, devices, process: tuple[int, int], group: Processes):
        self.group = group  # the processes: `publish` posts to them, `check` asks them
        self.started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self.t0 = time.perf_counter()
        self.devices, self.process = devices, process
        self.computed = self.skipped = self.designs = 0
        self.steady, self.steady_s, self.refined = 0, 0.0, 0

    def record(self, interrupted: bool = False) -> dict:
        seconds = time.perf_counter() - self.t0
        run = {
            "started": self.started,
            "seconds": seconds,
            "chunks_computed": self.computed,
            "chunks_skipped": self.skipped,
            "designs_computed": self.designs,
            "designs_per_s": self.designs / seconds if self.designs else None,
            "designs_per_s_without_compiling": (
                self.steady / self.steady_s if self.steady else None
            ),
            "designs_refined": self.refined,
            "devices": [str(d) for d in self.devices],
            "process": list(self.process),
        }
        return {**run, "interrupted": True} if interrupted else run

    def publish(self) -> None:
        """Post the record so far to the other processes (`Processes.post`): what an
        interrupted process 0 counts of this one (`interrupted_record`)."""
        self.group.post("tally", self.record())


def run_sweep(
    spec: SweepSpec, out=None, *, resume=False, memory_mb=None, progress=None
) -> SweepResult:
    """Run every design of `spec`; with `out`, stream it to disk (module doc).

    memory_mb overrides the spec's budget per chunk. `progress`, if given, is called
    with the `SweepNotes` on the designs before the first chunk (where the model has
    notes on some: a planar phase too short for the smoothing; also in sweep.json's
    `notes`, `design_notes`), a `ChunkDone` per chunk (and `ChunksSkipped` on resume),
    and a `SpotCheckRun` before each of the spot check's runs.
    A diverged design is flagged in its row. The figure is drawn by the caller
    (`report.plot_sweep`). In a multi-process run every process calls it alike (module
    doc).
    """
    # until 2026-12-25 run_sweep("sweeps/x.toml") failed with an AttributeError
    require_type("spec", spec, SweepSpec, "a SweepSpec: load_spec(path) or parse_spec")
    devices = jax.local_devices()
    # as --memory-mb is (until 2026-12-24 a budget <= 0 ran one design per chunk and
    # one beyond MAX_MEMORY_MB was taken)
    problem = None if memory_mb is None else check_memory_mb("memory_mb", memory_mb)
    if problem is not None:
        raise InputError(problem)
    # until 2026-12-25 a progress that is no function failed (TypeError) once the first
    # chunk was computed, and an out that is a file with FileExistsError
    if progress not in (None, False) and not callable(progress):
        raise InputError(
            f"progress = {progress!r} is not allowed: None (or False) or a function of"
            " one event"
        )
    if out is not None and Path(out).exists() and not Path(out).is_dir():
        raise InputError(
            f"out = {str(out)!r} is not allowed: it is a file; allowed: None or a"
            " folder's path (created if missing)"
        )
    if jnp.dtype(jnp.result_type(float)).itemsize < jnp.dtype(spec.dtype).itemsize:
        raise InputError(
            f"sweep.dtype = {spec.dtype!r} needs float64 enabled:"
            " jax.config.update('jax_enable_x64', True) before any JAX work (the"
            " command line does); allowed without it: sweep.dtype = 'float32'"
        )
    fingerprint = _fingerprint(spec)
    notes = design_notes(spec)  # plain values, before anything runs
    out = None if out is None else Path(out)
    if out is None and jax.process_count() > 1:
        raise InputError("a multi-process sweep needs an output folder (out)")
    group = Processes()
    on_interrupt = None  # how process 0 records an interrupt, once sweep.json is written
    try:
        _check_alike(group, spec, resume)
        counts = group.gather("devices", len(devices))  # local devices of every process
        # process 0's: a memory budget is no part of the fingerprint and may differ
        chunk = group.gather("chunk", chunk_size(spec, math.lcm(*counts), memory_mb))[0]
        stage, previous = (None, None)
        if out is not None:
            stage, previous = run_folder(out, fingerprint, resume, progress, _fixing(spec))
        chunk, runs = previous or (chunk, [])
        group.barrier("decided")  # every process has read DIR as it was
        main = jax.process_index() == 0
        if out is not None and main:
            stage.mkdir(parents=True, exist_ok=True)
            clear(out, stage, previous is None)
        group.barrier("start")
        chunks = plan(spec, chunk)
        padded = math.ceil(chunk / len(devices)) * len(devices)
        info = {
            "spec_file": spec.source,
            "spec": spec.document,
            "fingerprint": fingerprint,
            "caterjax_version": version(),
            "jax_version": jax.__version__,
            "numpy_version": np.__version__,
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "dtype": spec.dtype,
            "scheme": spec.scheme,
            "method": spec.method,
            "seed": spec.seed,
            "n_points": spec.n_points,
            "n_segments": list(spec.setup.n_segments),
            "n_designs": spec.n_points * len(spec.setup.n_segments),
            "chunk_size": chunk,
            "chunks": len(chunks),
            "processes": jax.process_count(),
            "tol": spec.tol,
            "options": comparable_options(spec.setup.options),
            "max_refinements": MAX_REFINEMENTS,
            "save_every": metrics.save_every(spec.setup.dt, spec.setup.metric_dt),
            "columns": [
                {"name": c, "unit": unit(spec, c)} for c in columns(spec) if c != "status"
            ],
            "complete": False,
            "parquet": None,
            "spot_check": None,
            "notes": notes,
            "status_notes": None,  # the complete table's (`_status_notes`)
            "runs": runs,
        }
        if out is not None and main:
            write_json(stage / "sweep.json", info)
        if progress and main and notes:
            progress(SweepNotes(notes, info["n_designs"], spec.setup.n_segments))
        tally = Tally(devices, (jax.process_index(), jax.process_count()), group)
        if out is not None and main:  # from here an interrupt is recorded in sweep.json
            on_interrupt = functools.partial(
                _record_interrupted, info, runs, tally, group, stage, chunks, progress
            )
        header = to_csv([columns(spec)])
        texts = _run_chunks(spec, stage, chunks, padded, devices, progress, tally)
        # a barrier too: every part is written
        run = total_record(group.gather("run", tally.record()))
        if main:
            table = read_table(header, stage, chunks, texts)
            info.update(complete=True, best=best_design(spec, table), runs=[*runs, run])
            info["status_notes"] = _status_notes(spec, table)
            t0 = time.perf_counter()
            try:
                spot = spot_check(spec, table, spec.spot_check, progress)
                record = None if spot is None else spot.to_json(unit(spec, "err_est"))
            except InputError as err:  # the reference is too long a run: it stands
                record = {"skipped": str(err)}
            if record is not None:
                record["seconds"] = time.perf_counter() - t0
            info["spot_check"] = record
            if out is not None:
                info["parquet"] = write_merged(stage, header, chunks, table)
                write_json(stage / "sweep.json", info)
            on_interrupt = None  # complete: an interrupt from here keeps sweep.json
        if out is not None and main and stage != out:
            swap(stage, out)
        # a barrier too: process 0 gives its answer once DIR holds the merged result
        parquet = group.gather(END, info["parquet"])[0]
        if not main:  # read from the parts, now in DIR
            table = read_table(header, out, chunks, texts)
            best = best_design(spec, table)
            info.update(complete=True, best=best, runs=[*runs, run], parquet=parquet)
            info["status_notes"] = _status_notes(spec, table)
        return SweepResult(table, info["best"], info)
    # Ctrl-C, SIGTERM as the command line raises it, a progress callback whose reader
    # went away (`caterjax sweep ... 2>&1 | head -1`: until 2026-12-25 that left
    # sweep.json with no record of the run), a stop by another process (raised by
    # `Processes.check`) or an error
    except (KeyboardInterrupt, Exception) as err:
        _stop_together(group, err, progress, on_interrupt)
        raise


def _status_notes(spec: SweepSpec, table: dict) -> list[dict]:
    """sweep.json's status_notes: each note of the rows' statuses with how many designs
    give it, ok and not ok (`metrics.status_counts`), "violates a constraint" among
    them (until 2026-12-25 left out: a sweep whose designs were ok but broke its
    constraints said "7 ok, 0 not ok" and nothing of them)."""
    model = spec.setup.model(max(spec.setup.n_segments))
    extra = (VIOLATED_NOTE,) if spec.constraints else ()
    return metrics.status_counts(model, table["ok"], table["status"], extra)


def _record_interrupted(
    info, runs, tally: Tally, group: Processes, stage, chunks, progress
):
    """After an interrupt (process 0): sweep.json, still incomplete, records this run
    so far (`interrupted`: true; in a multi-process run every process's counts as of
    its last finished chunk, `interrupted_record`: once every process has stopped,
    all it has written), so that DIR shows what was done; the `SweepInterrupted`
    event says what is written. The parts are renamed into place whole, so a part
    that exists is complete."""
    run = interrupted_record(tally.record(True), group.posted("tally"))
    record = {**info, "complete": False, "best": None, "spot_check": None}
    write_json(stage / "sweep.json", {**record, "runs": [*runs, run]})
    if progress:  # last: after a broken pipe this line may raise one again
        written = [c for c in chunks if (stage / c.path).exists()]
        designs = sum(c.stop - c.start for c in chunks)
        done = sum(c.stop - c.start for c in written)
        progress(SweepInterrupted(len(written), len(chunks), done, designs, str(stage)))


def _stop_together(group: Processes, err: BaseException, progress, on_interrupt) -> None:
    """After `err` in this process (an interrupt, an error, or a stop that another
    process asked for, raised by `Processes.check`): every process stops, each after
    (or, where interrupted, within) its current chunk. This one asks the others to
    stop, waits until all have (each then leaves the service at once: `wait_stopped`;
    a second Ctrl-C here ends the wait and the process, the others then abort as a
    killed process 0 makes them), has process 0 record an interrupt
    (`on_interrupt`, None: nothing to record) and leaves the service. In one process
    only the record."""
    group.stop(err)
    if group.told is not None and progress:  # (not where it was interrupted itself)
        where = (group.index, group.count)
        progress(ProcessesStopping(group.told["process"], group.told["reason"], where))
    group.wait_stopped(END)
    if on_interrupt is not None and isinstance(err, (KeyboardInterrupt, BrokenPipeError)):
        on_interrupt()
    group.leave()


# what _check_alike names a difference between the processes by
ALIKE = {"spec": "spec", "options": "programme", "resume": "--resume"}


def _check_alike(group: Processes, spec: SweepSpec, resume: bool) -> None:
    """InputError in every process when the processes do not run the same sweep (what
    fixes the numbers, `_fixing`, and whether they resume): each would write its own
    chunks into one table, which process 0 would merge and describe as its own."""
    runs = group.gather("alike", {**_fixing(spec), "resume": resume})
    keys = dict.fromkeys(k for r in runs for k in r)
    differ = [k for k in keys if any(r.get(k) != runs[0].get(k) for r in runs)]
    if differ:
        others = [str(p) for p, r in enumerate(runs) if r != runs[0]]
        named = ", ".join(ALIKE.get(k, k) for k in differ)
        raise InputError(
            f"process {', '.join(others)} of {len(runs)} runs another {named} than"
            " process 0; allowed: the same spec, programme, --tol, --dtype, --scheme"
            " and --resume in every process"
        )


def _run_chunks(spec, out, chunks, padded, devices, progress, tally: Tally) -> list:
    """Run this process's chunks not yet written, counting them in `tally`; the CSV
    rows of each chunk (when out is None; else the parts are written to out)."""
    points = spec.points()
    header = to_csv([columns(spec)])
    process = tally.process
    mine = [c for c in chunks if c.index % process[1] == process[0]]
    done = {c.index for c in mine if out is not None and part_done(out / c.path, header, c)}
    tally.skipped = len(done)
    tally.publish()
    if progress and done:  # before the first chunk: the user sees what a resume skips
        progress(ChunksSkipped(len(done), process))
    programs, texts = {}, []
    for k, c in enumerate(mine, 1):
        if c.index in done:
            continue
        tally.group.check()  # another process stopped: this one too, before the chunk
        tc = time.perf_counter()
        first = c.n_segments not in programs
        model = spec.setup.model(c.n_segments)
        if first:
            programs[c.n_segments] = _program(spec, model, devices)

        def run(dt, rows, coarse, c=c, program=programs[c.n_segments]):
            if dt < spec.setup.dt:  # a refinement: a stop lands within the chunk too
                tally.group.check()
            level = round(math.log2(spec.setup.dt / dt))
            substeps = 2**level if level else None
            rows = c.start + rows
            varied = {n: points[n][rows] for n in spec.names}
            (values, flags), samples = program(varied, coarse, substeps)
            return (values, flags), values["err_est"], values["dt_used"], samples

        (values, flags), _, _, met = refine_to_tol(
            run,
            c.stop - c.start,
            spec.setup.dt,
            spec.tol,
            order=SCHEMES[spec.scheme].order,
            multiple=len(devices),
            first=padded,
        )
        flags = {**flags, "tol": met, "ok": flags["ok"] & met}
        text = to_csv(chunk_rows(spec, model, c, points, values, flags))
        if out is None:
            texts.append(text)
        else:
            with atomic_path(out / c.path) as tmp:
                tmp.write_text(header + text)
        n, seconds = c.stop - c.start, time.perf_counter() - tc
        tally.computed += 1
        tally.designs += n
        tally.refined += int(np.sum(values["dt_used"] < 0.75 * spec.setup.dt))
        if not first:
            tally.steady, tally.steady_s = tally.steady + n, tally.steady_s + seconds
        tally.publish()  # with its part written: what an interrupted run counts
        if progress:
            n_seg = c.n_segments if "n_segments" in model.options else None
            progress(ChunkDone(k, len(mine), n_seg, n, seconds, first, process))
    return texts
