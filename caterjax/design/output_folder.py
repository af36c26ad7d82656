"""A sweep's output folder DIR: where a run writes, its parts, the merged table, and
the swap that puts a new result in place of a previous one.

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
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path

from ..errors import InputError
from ..io.files import atomic_path
from .chunks import Chunk
from .table import concat_tables, parse_table, write_parquet

STAGE = ".next"  # where a new run writes while DIR holds a previous complete result
OUTPUTS = ("parts", "results.csv", "results.parquet", "sweep.json", "sweep.png")


def read_record(path: Path) -> dict | None:
    """A sweep.json, None if there is none; InputError if it is not a sweep record."""
    if not path.exists():
        return None
    try:
        info = json.loads(path.read_text())
        chunk, runs = info["chunk_size"], info.get("runs", [])
        str(info["fingerprint"])
        # a resume plans its chunks by this size (0: no plan) and appends to the runs
        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
            raise ValueError(f"chunk_size = {chunk!r}, not an integer >= 1")
        if not isinstance(runs, list):
            raise ValueError(f"runs = {runs!r}, not a list")
    except (OSError, ValueError, KeyError, TypeError, IndexError) as err:
        reason = type(err).__name__ if isinstance(err, (KeyError, IndexError)) else err
        raise InputError(
            f"--resume: {path} is not a sweep record ({reason}); allowed: the sweep.json"
            " a sweep wrote (or run without --resume)"
        ) from None
    return info


def holds_complete(out: Path) -> bool:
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


# [sweep] fields that change no row of results.csv: the chunks (memory_mb), which
# column ranks the designs (metric, maximize: every metric is a column), the spot check
# after the table (spot_check); and the top-level title. A resume may change them.
NOT_IN_ROWS = ("memory_mb", "metric", "maximize", "spot_check")


def comparable_spec(document: dict) -> dict:
    """A spec's document as sweep.json records it, less what changes no row of the
    table (NOT_IN_ROWS, the title): a resume compares the rest."""
    doc = json.loads(json.dumps(document, default=str))
    doc.pop("title", None)
    for key in NOT_IN_ROWS:
        doc.get("sweep", {}).pop(key, None)
    return doc


def comparable_options(options: dict) -> dict:
    """A setup's static options (`Setup.options`: a planar programme) as sweep.json
    records them, by their content: a programme file edited between a run and its
    resume changes the numbers though the spec, which names the file, does not."""
    return json.loads(
        json.dumps(
            {
                k: dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v
                for k, v in options.items()
            },
            default=str,
        )
    )


def _differences(info: dict, fixing: dict) -> str:
    """What differs between a recorded run (sweep.json) and this one's `fixing`."""
    recorded = {
        "spec": comparable_spec(info.get("spec", {})),
        "dtype": info.get("dtype"),
        "scheme": info.get("scheme"),
        "version": info.get("caterjax_version"),
        "tol": info.get("tol"),
        "options": info.get("options"),
    }
    parts = []
    for key, now in fixing.items():
        if recorded[key] != now:
            name = "caterjax version" if key == "version" else key
            was, now = ("none" if v is None else v for v in (recorded[key], now))
            if key in ("spec", "options"):
                # which fields: until 2026-12-25 only "another spec", the user left
                # to diff the spec against sweep.json by hand
                what = "another spec" if key == "spec" else "another programme"
                parts.append(f"{what} ({changed_fields(recorded[key], now)})")
            else:
                parts.append(f"{name} {was} (now {now})")
    return ", ".join(parts) or "another fingerprint"


def changed_fields(was, now, at: str = "", shown: int = 3) -> str:
    """'vary.V.num = 7, now 8; constraint.t_90.upper = none, now 7.0': the fields (dotted
    paths) whose values differ between two documents (nested dicts and lists, as
    sweep.json records a spec), the first `shown` of them and how many more."""
    found = []

    def walk(a, b, path):
        if isinstance(a, dict) and b is None or a is None and isinstance(b, dict):
            a, b = a or {}, b or {}  # a table added or removed: name its fields
        if isinstance(a, dict) and isinstance(b, dict):
            for k in dict.fromkeys([*a, *b]):
                walk(a.get(k), b.get(k), f"{path}.{k}" if path else str(k))
        elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                walk(x, y, f"{path}[{i}]")
        elif a != b:
            text = ("none" if v is None else json.dumps(v) for v in (a, b))
            found.append("{} = {}, now {}".format(path or "the document", *text))

    walk(was, now, at)
    more = f"; and {len(found) - shown} more" if len(found) > shown else ""
    return "; ".join(found[:shown]) + more


def resumed_run(out: Path, fingerprint: str, fixing: dict) -> tuple[Path, dict] | None:
    """(the folder, its sweep.json) of the run a --resume continues, None when DIR
    holds no sweep.json to continue; InputError when the one there is not a sweep
    record or is another run's (fixing: what fixes this run's numbers, so that the
    refusal says which differ). Reads DIR, writes nothing: a caller can ask this before
    it reports anything."""
    seen = None
    for place in (out / STAGE, out):
        info = read_record(place / "sweep.json")
        if info is None:
            continue
        if info.get("fingerprint") == fingerprint:
            return place, info
        seen = seen or (place / "sweep.json", info)
    if seen is not None:
        raise InputError(
            f"--resume: {seen[0]} was written with {_differences(seen[1], fixing)};"
            " allowed: the spec, dtype, scheme and tol it started with (or run"
            " without --resume)"
        )
    return None


def run_folder(out: Path, fingerprint: str, resume: bool, progress, fixing: dict):
    """(the folder this run writes, (chunk size, runs) of the run it continues or None).
    fixing: what fixes this run's numbers (a refused resume says which differ)."""
    if resume:
        found = resumed_run(out, fingerprint, fixing)
        if found is not None:
            place, info = found
            return place, (int(info["chunk_size"]), list(info.get("runs", [])))
        if progress:
            progress(FreshStart(str(out)))
    return (out / STAGE if holds_complete(out) else out), None


def clear(out: Path, stage: Path, fresh: bool) -> None:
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


def swap(stage: Path, out: Path) -> None:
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


def read_table(header: str, out, chunks, texts) -> dict:
    """The merged table, read part by part (a million-design table never exists as
    one text or row list)."""
    return concat_tables(parse_table(header + body) for body in bodies(out, chunks, texts))


def write_merged(stage: Path, header: str, chunks, table: dict) -> str | None:
    """Write results.csv and, with pyarrow, results.parquet into `stage`; the name of
    the Parquet file, or None (and a previous one removed)."""
    with atomic_path(stage / "results.csv") as tmp, tmp.open("w") as f:
        f.write(header)
        for body in bodies(stage, chunks, None):
            f.write(body)
    if write_parquet(stage / "results.parquet", table):
        return "results.parquet"
    (stage / "results.parquet").unlink(missing_ok=True)
    return None


def bodies(out, chunks, texts):
    """The rows (CSV text without header) of each chunk in design order, one at a time."""
    if out is None:
        yield from texts
        return
    for c in chunks:
        yield (out / c.path).read_text().partition("\n")[2]


def part_done(path: Path, header: str, chunk: Chunk) -> bool:
    """Whether a chunk's part is already written in full (on resume)."""
    if not path.exists():
        return False
    text = path.read_text()
    return text.startswith(header) and text.count("\n") == 1 + chunk.stop - chunk.start
