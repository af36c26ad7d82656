"""Design sweeps: batched, chunked, sharded over devices, streamed to disk, resumable.

    result = run_sweep(load_spec("sweeps/crawl_stroke_stiffness.toml"), "results/s")

Execution. Each n_segments value compiles one program that simulates a chunk of
designs with `caterjax.simulate_batch` (states laid out (channels, designs)) and
returns only the model's metrics (`design.metrics`), vmapped over the designs. Varied
parameters carry the design axis; all others are passed once, unbatched, so work that
depends on them only (the gait signals, when t_phase and w are fixed) is done once per
step. Designs run in chunks of one size: as few as a memory budget allows, of equal
size, rounded up to a multiple of the device count (the last chunk is padded, so each
program compiles once). Every chunk's batched inputs are placed with
NamedSharding(Mesh(local devices, ('d',)), P('d')), and XLA partitions the program over
the devices; with one device this is plain jit.

Output (out = DIR): DIR/parts/chunk_00000.csv, ... written atomically as each chunk
finishes, then DIR/results.csv (all parts, in design order), DIR/results.parquet (the
same table, when pyarrow is installed; sweep.json's "parquet" is null otherwise),
DIR/sweep.json (the spec, provenance, chunking, devices, timing, best design, and the
spot check of a few designs against a float64 reference, `design.spot_check`); the
command line adds DIR/sweep.png. `resume=True` skips chunks whose part is already
written; the parts of a chunk do not depend on when it ran, so the merged table equals
an uninterrupted run's. Floats are written with Python's repr (17 significant digits at
most, exact float64 round trip).

A previous result is never destroyed before the new one is complete: when DIR already
holds a complete sweep (results.csv, or a sweep.json marked complete), a new run
writes into DIR/.next/ and, once it is complete, renames its parts, results.csv
(results.parquet) and sweep.json into DIR (the old ones, and the old sweep.png, are
removed only then).
`resume=True` continues DIR/.next/ if it holds a run of the same spec, else DIR; with
no sweep.json in either it starts a fresh run (and reports `FreshStart`); a sweep.json
that is not a sweep record, or one of another spec, is refused (InputError). Temporary
files a killed run left (`.*.tmp`) are removed when a run starts.

Multi-process (one machine or many): call jax.distributed.initialize() before the first
JAX computation (the CLI does, with --coordinator/--num-processes/--process-id or
--distributed) and call run_sweep the same way in every process, with DIR on a
filesystem they all see. The processes agree on the chunk size (a multiple of every
process's local device count). Process p runs the chunks whose index is congruent to p
modulo the process count on its own local devices and writes their parts; when every
process has written its parts, process 0 merges results.csv (and results.parquet) and
writes sweep.json, whose run record sums the processes' records (their own in
"processes"); every process returns once the merged table is in place (its table read
from the parts). With `resume=True` each process skips those of its chunks whose part is
written, so a run in which some processes were killed continues where each stopped.
The merged table is a one-process run's, byte for byte where every process has as
many local devices as that one (the same chunks run the same programs).

The processes meet through the coordination service that jax.distributed.initialize()
starts (its barriers and key-value store), not through an XLA collective:
multihost_utils.sync_global_devices is a collective, and on CPU (gloo) it fails when
the processes reach it more than 30 s apart, as they do at the end of a sweep. JAX 0.10
has no public handle to that service's client, so `_Processes` reaches it as
jax._src.distributed.global_state.client (as jax.experimental.array_serialization
does). A process waits up to WAIT_S for the others; one that dies is noticed by the
service's heartbeat (100 s by default) and the others stop with its error.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
import platform
import re
import shutil
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ..errors import InputError
from ..io.files import atomic_path, write_json
from ..solvers.integrate import SCHEMES
from ..solvers.tolerance import MAX_REFINEMENTS, refine_to_tol
from ..version import version
from . import metrics
from .constraints import feasible
from .spec import SweepSpec
from .spot_check import spot_check
from .table import best_design, concat_tables, parse_table, to_csv, write_parquet

OVERHEAD = 1  # measured: a design adds 0.5-1x its saved samples to the peak memory


def bytes_per_design(spec: SweepSpec, model) -> int:
    """Estimated memory of one design in a chunk, bytes: its saved samples x OVERHEAD."""
    k = metrics.save_every(spec.setup.dt, spec.setup.metric_dt)
    samples = math.ceil(spec.setup.t_end / (spec.setup.dt * k) * (1 - 1e-12)) + 1
    params = spec.setup.base_params()
    state = model.initial_state(params, jnp.float32)
    signals = jax.eval_shape(lambda s: model.observe(0.0, s, params), state)
    width = sum(len(c) for c in model.columns().values())
    width += sum(math.prod(s.shape) for s in jax.tree.leaves(signals))
    return samples * width * jnp.dtype(spec.dtype).itemsize * OVERHEAD


def chunk_size(spec: SweepSpec, n_devices: int, memory_mb: float | None = None) -> int:
    """Designs per chunk, a multiple of n_devices: the design points split into as few
    chunks as the memory budget (MB) over the largest model's bytes per design allows,
    of equal size, so the last chunk's padding is under n_devices designs per chunk (a
    last chunk filled only to the budget's remainder would cost a full one: measured
    2026-12-17, 40,000 designs in chunks of 5,586, the last 898 took 3.3 s as the
    others)."""
    budget = (memory_mb or spec.memory_mb) * 2**20
    per = bytes_per_design(spec, spec.setup.model(max(spec.setup.n_segments)))
    most = max(1, int(budget // per) // n_devices) * n_devices
    count = math.ceil(spec.n_points / most)
    return math.ceil(math.ceil(spec.n_points / count) / n_devices) * n_devices


@dataclasses.dataclass(frozen=True)
class Chunk:
    """Rows start..stop-1 of the design points, run with n_segments."""

    index: int
    n_segments: int
    start: int
    stop: int

    @property
    def path(self) -> str:
        return f"parts/chunk_{self.index:05d}.csv"


def plan(spec: SweepSpec, chunk: int) -> list[Chunk]:
    """The chunks in design order: n_segments values outermost."""
    n, out = spec.n_points, []
    for n_seg in spec.setup.n_segments:
        for start in range(0, n, chunk):
            out.append(Chunk(len(out), n_seg, start, min(start + chunk, n)))
    return out


ESTIMATES = ("err_est", "dt_used")  # per-row columns of the error estimate (m or rad, s)


def metric_columns(spec: SweepSpec) -> list[str]:
    """The metric columns (of the largest n_segments: the others leave theirs empty)."""
    return list(metrics.names(spec.setup.model(max(spec.setup.n_segments))))


def columns(spec: SweepSpec) -> list[str]:
    """Table header: design, varied parameters, n_segments, metrics, err_est (the
    error estimate of the final coordinates, m or rad), dt_used (s), tol_met, ok,
    (feasible with constraints), status."""
    feasible = ["feasible"] if spec.constraints else []
    head = ["design", *spec.names, "n_segments"]
    extra = [*ESTIMATES, "tol_met"]
    return [*head, *metric_columns(spec), *extra, "ok", *feasible, "status"]


def _program(spec: SweepSpec, model, devices, dt: float):
    """(varied (C,) arrays by name) -> (metrics, flags) as numpy (C,), sharded over
    the devices, at largest step dt, with the error estimate; the fixed parameters are
    placed once, replicated."""
    setup = spec.setup

    def chunk(varied, base):
        params = setup.with_values(base, varied)
        return metrics.evaluate_batch(
            model,
            params,
            setup.t_end,
            dt,
            setup.metric_dt,
            estimate_error=True,
            dtype=jnp.dtype(spec.dtype),
            scheme=SCHEMES[spec.scheme],
        )

    mesh = Mesh(np.array(devices), ("d",))
    batch = NamedSharding(mesh, PartitionSpec("d"))
    whole = NamedSharding(mesh, PartitionSpec())
    base = jax.device_put(setup.base_params(), whole)
    fn = jax.jit(chunk, in_shardings=(batch, whole))
    return lambda varied: jax.tree.map(np.asarray, fn(jax.device_put(varied, batch), base))


def _chunk_rows(spec, model, chunk: Chunk, points, values, flags) -> list[list]:
    """The table rows of one chunk; floats as repr (exact), '' where not applicable."""
    rows = slice(0, chunk.stop - chunk.start)
    design = slice(chunk.start, chunk.stop)
    offset = spec.setup.n_segments.index(chunk.n_segments) * spec.n_points
    n = rows.stop
    cells = [range(offset + design.start, offset + design.stop)]
    cells += [map(repr, points[name][design].tolist()) for name in spec.names]
    cells.append([chunk.n_segments] * n)
    for name in [*metric_columns(spec), *ESTIMATES]:
        cells.append(_float_cells(values[name][rows]) if name in values else [""] * n)
    cells.append(flags["tol"][rows].astype(int).tolist())
    cells.append(flags["ok"][rows].astype(int).tolist())
    status = metrics.status(model, {k: v[rows] for k, v in flags.items()})
    if spec.constraints:
        here = {k: v[rows] for k, v in values.items()}
        held = np.asarray(feasible(spec.constraints, here))
        cells.append(held.astype(int).tolist())
        status = [
            s if ok else ("" if s == "ok" else s + "; ") + "violates a constraint"
            for s, ok in zip(status, held, strict=True)
        ]
    cells.append(status)
    return list(zip(*cells, strict=True))


def _float_cells(a: np.ndarray) -> list[str]:
    """A float column's cells: the shortest text that reads back exactly in the
    column's own type (float32: '0.001', not the float64 0.0010000000474974513)."""
    if a.dtype == np.float32:
        return [str(x) for x in a]
    return list(map(repr, a.tolist()))


def _fingerprint(spec: SweepSpec) -> str:
    """Hash of what fixes the numbers: the spec (less its memory budget), its dtype and
    scheme."""
    doc = json.loads(json.dumps(spec.document, default=str))
    doc.get("sweep", {}).pop("memory_mb", None)
    text = {
        "spec": doc,
        "dtype": spec.dtype,
        "scheme": spec.scheme,
        "version": version(),
        "tol": spec.tol,
    }
    text = json.dumps(text, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """table: columns by name (as read_table); best: best_design; info: sweep.json."""

    table: dict
    best: dict | None
    info: dict


STAGE = ".next"  # where a new run writes while DIR holds a previous complete result
OUTPUTS = ("parts", "results.csv", "results.parquet", "sweep.json", "sweep.png")


def _record(path: Path) -> dict | None:
    """A sweep.json, None if there is none; InputError if it is not a sweep record."""
    if not path.exists():
        return None
    try:
        info = json.loads(path.read_text())
        int(info["chunk_size"]), str(info["fingerprint"]), list(info.get("runs", []))
    except (OSError, ValueError, KeyError, TypeError, IndexError) as err:
        reason = type(err).__name__ if isinstance(err, (KeyError, IndexError)) else err
        raise InputError(
            f"--resume: {path} is not a sweep record ({reason}); allowed: the sweep.json"
            " a sweep wrote (or run without --resume)"
        ) from None
    return info


def _complete(out: Path) -> bool:
    """Whether DIR holds a previous complete result (which a new run must not destroy)."""
    if (out / "results.csv").exists():
        return True
    try:
        return bool(json.loads((out / "sweep.json").read_text()).get("complete"))
    except (OSError, ValueError, AttributeError):
        return False


@dataclasses.dataclass(frozen=True)
class FreshStart:
    """Progress event: --resume found no sweep to continue; a fresh run starts."""

    out: str

    def __str__(self) -> str:
        return f"sweep: --resume: no {self.out}/sweep.json to continue; a fresh run starts"


def _where(out: Path, fingerprint: str, resume: bool, progress):
    """(the folder this run writes, (chunk size, runs) of the run it continues or None)."""
    if resume:
        seen = None
        for place in (out / STAGE, out):
            info = _record(place / "sweep.json")
            if info is None:
                continue
            if info.get("fingerprint") == fingerprint:
                return place, (int(info["chunk_size"]), list(info.get("runs", [])))
            seen = seen or place / "sweep.json"
        if seen is not None:
            raise InputError(
                f"--resume: {seen} was written for a different spec, dtype or caterjax"
                " version; allowed: the same spec (or run without --resume)"
            )
        if progress:
            progress(FreshStart(str(out)))
    return (out / STAGE if _complete(out) else out), None


def _clear(out: Path, stage: Path, fresh: bool) -> None:
    """Before a run (process 0): remove temporary files a killed run left and, for a
    fresh run, the outputs of an unfinished one in the folder it writes."""
    if fresh and stage != out:
        shutil.rmtree(stage, ignore_errors=True)
    if fresh and stage == out:
        shutil.rmtree(out / STAGE, ignore_errors=True)
        old = [out / name for name in OUTPUTS[1:] if name != "sweep.json"]
        for path in [*out.glob("parts/chunk_*.csv"), *old]:
            path.unlink(missing_ok=True)
    for tmp in [*stage.glob(".*.tmp"), *stage.glob("parts/.*.tmp")]:
        tmp.unlink(missing_ok=True)


def _swap(stage: Path, out: Path) -> None:
    """Put a complete new result from DIR/.next in place of the previous one."""
    old = out / ".old"
    shutil.rmtree(old, ignore_errors=True)
    old.mkdir()
    for name in OUTPUTS:
        if (out / name).exists():
            os.replace(out / name, old / name)
    for name in OUTPUTS[:4]:
        if (stage / name).exists():  # results.parquet only with pyarrow
            os.replace(stage / name, out / name)
    shutil.rmtree(old)
    shutil.rmtree(stage)


WAIT_S = 7 * 24 * 3600  # how long a process waits for the others at a barrier, s
_calls = itertools.count()  # run_sweep calls in this process: one name space each


class _Processes:
    """The processes of one run_sweep call: barriers and an all-gather through the
    coordination service of jax.distributed (module doc); no-ops in one process."""

    def __init__(self):
        self.prefix = f"caterjax/sweep/{next(_calls)}"
        self.client = None
        if jax.process_count() > 1:
            from jax._src import distributed  # JAX 0.10: no public handle (module doc)

            self.client = distributed.global_state.client
            if self.client is None:
                raise InputError(
                    f"a sweep over {jax.process_count()} processes needs"
                    " jax.distributed.initialize(); allowed: call it first (the command"
                    " line does with --coordinator or --distributed)"
                )

    def barrier(self, name: str) -> None:
        """Wait until every process has reached the barrier `name`."""
        if self.client is not None:
            self.client.wait_at_barrier(f"{self.prefix}/{name}", WAIT_S * 1000)

    def gather(self, name: str, value) -> list:
        """`value` (JSON-serialisable) of every process, in process order."""
        if self.client is None:
            return [value]
        key = f"{self.prefix}/{name}"
        self.client.key_value_set(f"{key}/{jax.process_index()}", json.dumps(value))
        return [
            json.loads(self.client.blocking_key_value_get(f"{key}/{p}", WAIT_S * 1000))
            for p in range(jax.process_count())
        ]


@dataclasses.dataclass(frozen=True)
class ChunkDone:
    """Progress event: one chunk of designs computed (str() is a one-line report)."""

    index: int  # 1-based, of this process's chunks
    of: int
    n_segments: int
    designs: int
    seconds: float
    compiling: bool  # the time includes compiling the chunk's program
    process: tuple[int, int] = (0, 1)  # (index, count) of the processes

    def __str__(self) -> str:
        note = " (includes compiling)" if self.compiling else ""
        return (
            f"sweep: {_process_text(self.process)}chunk {self.index}/{self.of}"
            f" (n_segments {self.n_segments}):"
            f" {self.designs:,} designs in {self.seconds:.2f} s,"
            f" {self.designs / self.seconds:,.0f} designs/s{note}"
        )


@dataclasses.dataclass(frozen=True)
class ChunksSkipped:
    """Progress event: chunks already written by an earlier run (on resume)."""

    count: int
    process: tuple[int, int] = (0, 1)  # (index, count) of the processes

    def __str__(self) -> str:
        where = _process_text(self.process)
        return f"sweep: {where}{self.count} chunk(s) already written, not recomputed"


def _process_text(process: tuple[int, int]) -> str:
    """'process p of N: ' in a multi-process run, else an empty string."""
    return f"process {process[0]} of {process[1]}: " if process[1] > 1 else ""


def run_sweep(
    spec: SweepSpec, out=None, *, resume=False, memory_mb=None, progress=None
) -> SweepResult:
    """Run every design of `spec`; with `out`, stream it to disk (module doc).

    memory_mb overrides the spec's budget per chunk. `progress`, if given, is called
    with a `ChunkDone` per chunk (and `ChunksSkipped` on resume). A diverged design is
    flagged in its row. The figure is drawn by the caller (`report.plot_sweep`). In a
    multi-process run every process calls it alike (module doc).
    """
    devices = jax.local_devices()
    if jnp.dtype(jnp.result_type(float)).itemsize < jnp.dtype(spec.dtype).itemsize:
        raise InputError(
            f"sweep.dtype = {spec.dtype!r} needs float64 enabled:"
            " jax.config.update('jax_enable_x64', True) before any JAX work (the"
            " command line does); allowed without it: sweep.dtype = 'float32'"
        )
    fingerprint = _fingerprint(spec)
    out = None if out is None else Path(out)
    if out is None and jax.process_count() > 1:
        raise InputError("a multi-process sweep needs an output folder (out)")
    group = _Processes()
    counts = group.gather("devices", len(devices))  # local devices of every process
    chunk = chunk_size(spec, math.lcm(*counts), memory_mb)
    stage, previous = (None, None)
    if out is not None:
        stage, previous = _where(out, fingerprint, resume, progress)
    chunk, runs = previous or (chunk, [])
    group.barrier("decided")  # every process has read DIR as it was
    main = jax.process_index() == 0
    if out is not None and main:
        stage.mkdir(parents=True, exist_ok=True)
        _clear(out, stage, previous is None)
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
        "max_refinements": MAX_REFINEMENTS,
        "save_every": metrics.save_every(spec.setup.dt, spec.setup.metric_dt),
        "columns": [
            {"name": c, "unit": unit(spec, c)} for c in columns(spec) if c != "status"
        ],
        "complete": False,
        "parquet": None,
        "spot_check": None,
        "runs": runs,
    }
    if out is not None and main:
        write_json(stage / "sweep.json", info)
    run, texts = _run_chunks(spec, stage, chunks, padded, devices, progress)
    run = _total(group.gather("run", run))  # a barrier too: every part is written
    header = to_csv([columns(spec)])
    if main:
        table = _read(header, stage, chunks, texts)
        info.update(complete=True, best=best_design(spec, table), runs=[*runs, run])
        t0 = time.perf_counter()
        try:
            spot = spot_check(spec, table, spec.spot_check)
            record = None if spot is None else spot.to_json(unit(spec, "err_est"))
        except InputError as err:  # the reference is too long a run: the sweep stands
            record = {"skipped": str(err)}
        if record is not None:
            record["seconds"] = time.perf_counter() - t0
        info["spot_check"] = record
        if out is not None:
            info["parquet"] = _write_merged(stage, header, chunks, table)
            write_json(stage / "sweep.json", info)
            if stage != out:
                _swap(stage, out)
    # a barrier too: process 0 gives its answer once DIR holds the merged result
    parquet = group.gather("merged", info["parquet"])[0]
    if not main:  # read from the parts, now in DIR
        table = _read(header, out, chunks, texts)
        best = best_design(spec, table)
        info.update(complete=True, best=best, runs=[*runs, run], parquet=parquet)
    return SweepResult(table, info["best"], info)


def _read(header: str, out, chunks, texts) -> dict:
    """The merged table, read part by part (a million-design table never exists as
    one text or row list)."""
    return concat_tables(parse_table(header + body) for body in _bodies(out, chunks, texts))


def _write_merged(stage: Path, header: str, chunks, table: dict) -> str | None:
    """Write results.csv and, with pyarrow, results.parquet into `stage`; the name of
    the Parquet file, or None (and a previous one removed)."""
    with atomic_path(stage / "results.csv") as tmp, tmp.open("w") as f:
        f.write(header)
        for body in _bodies(stage, chunks, None):
            f.write(body)
    if write_parquet(stage / "results.parquet", table):
        return "results.parquet"
    (stage / "results.parquet").unlink(missing_ok=True)
    return None


def _total(records: list[dict]) -> dict:
    """The run record of all processes (one process: its own): counts summed, the
    slowest process's seconds, every device, each process's record in "processes"."""
    if len(records) == 1:
        return records[0]
    seconds = max(r["seconds"] for r in records)
    computed = sum(r["designs_computed"] for r in records)
    steady = [r["designs_per_s_without_compiling"] for r in records]
    steady = [rate for rate in steady if rate is not None]
    total = {"started": records[0]["started"], "seconds": seconds}
    for name in ("chunks_computed", "chunks_skipped", "designs_computed"):
        total[name] = sum(r[name] for r in records)
    total["designs_per_s"] = computed / seconds if computed else None
    total["designs_per_s_without_compiling"] = sum(steady) if steady else None
    total["designs_refined"] = sum(r["designs_refined"] for r in records)
    total["devices"] = [d for r in records for d in r["devices"]]
    return {**total, "processes": records}


def _bodies(out, chunks, texts):
    """The rows (CSV text without header) of each chunk in design order, one at a time."""
    if out is None:
        yield from texts
        return
    for c in chunks:
        yield (out / c.path).read_text().partition("\n")[2]


def _done(path: Path, header: str, chunk: Chunk) -> bool:
    """Whether a chunk's part is already written in full (on resume)."""
    if not path.exists():
        return False
    text = path.read_text()
    return text.startswith(header) and text.count("\n") == 1 + chunk.stop - chunk.start


def _run_chunks(spec, out, chunks, padded, devices, progress) -> tuple[dict, list]:
    """Run this process's chunks not yet written; (run record, CSV rows per chunk)."""
    points = spec.points()
    header = to_csv([columns(spec)])
    process = (jax.process_index(), jax.process_count())
    mine = [c for c in chunks if c.index % process[1] == process[0]]
    programs, texts = {}, []
    started, t0 = time.strftime("%Y-%m-%dT%H:%M:%S%z"), time.perf_counter()
    computed = skipped = steady = refined = 0
    steady_s = 0.0
    for k, c in enumerate(mine, 1):
        if out is not None and _done(out / c.path, header, c):
            skipped += 1
            continue
        tc = time.perf_counter()
        first = c.n_segments not in programs
        model = spec.setup.model(c.n_segments)

        def run(dt, rows, c=c, model=model):
            key = (c.n_segments, dt)
            if key not in programs:
                programs[key] = _program(spec, model, devices, dt)
            rows = c.start + rows
            values, flags = programs[key]({n: points[n][rows] for n in spec.names})
            return (values, flags), values["err_est"], values["dt_used"]

        programs.setdefault(c.n_segments, True)
        (values, flags), _, _, met = refine_to_tol(
            run,
            c.stop - c.start,
            spec.setup.dt,
            spec.tol,
            order=SCHEMES[spec.scheme].order,
            multiple=len(devices),
            first=padded,
        )
        refined += int(np.sum(values["dt_used"] < 0.75 * spec.setup.dt))
        flags = {**flags, "tol": met, "ok": flags["ok"] & met}
        text = to_csv(_chunk_rows(spec, model, c, points, values, flags))
        if out is None:
            texts.append(text)
        else:
            with atomic_path(out / c.path) as tmp:
                tmp.write_text(header + text)
        n, seconds = c.stop - c.start, time.perf_counter() - tc
        computed += n
        if not first:
            steady, steady_s = steady + n, steady_s + seconds
        if progress:
            progress(ChunkDone(k, len(mine), c.n_segments, n, seconds, first, process))
    if progress and skipped:
        progress(ChunksSkipped(skipped, process))
    seconds = time.perf_counter() - t0
    run = {
        "started": started,
        "seconds": seconds,
        "chunks_computed": len(mine) - skipped,
        "chunks_skipped": skipped,
        "designs_computed": computed,
        "designs_per_s": computed / seconds if computed else None,
        "designs_per_s_without_compiling": steady / steady_s if steady else None,
        "designs_refined": refined,
        "devices": [str(d) for d in devices],
        "process": list(process),
    }
    return run, texts


def unit(spec: SweepSpec, name: str) -> str:
    """Unit of a results column: a varied parameter's, a metric's, or '' (design,
    n_segments, ok)."""
    if name in spec.names:
        return spec.setup.params_type.info(name)["unit"]
    if name in ("design", "n_segments", "ok", "feasible", "tol_met"):
        return ""
    if name == "dt_used":
        return "s"
    if name == "err_est":
        model = spec.setup.model(max(spec.setup.n_segments))
        units = {re.sub(r"\d+$", "<i>", c): None for c in model.columns()["q"]}
        found = {model.column_units().get(c, "") for c in units}
        return "/".join(sorted(found))
    return metrics.unit(spec.setup.model(max(spec.setup.n_segments)), name)
