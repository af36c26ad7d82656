"""A sweep over two processes on this machine (jax.distributed, --coordinator) writes
the same results.csv as one process, byte for byte, and resumes per process; the
process flags are checked before any JAX work; results.parquet equals results.csv."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from recipes import SMALL_SWEEP  # 4 chunks: process 0 runs 0 and 2, 1 runs 1 and 3

from caterjax.cli.main import main
from caterjax.design.table import read_table

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _two_processes(
    spec: Path, out: Path, *extra: str, second=(), status=0, first=("-m", "caterjax.cli")
) -> list[str]:
    """Run `caterjax sweep` as processes 0 and 1 of 2, `second` given to process 1
    only, process 0 as `python FIRST...` (a script's `-c CODE`); their stderr (each
    has exited with `status`, or status[i]; None: any, stopped after 60 s)."""
    cmd = ["sweep", str(spec), "--out", str(out)]
    cmd += ["--coordinator", f"127.0.0.1:{_free_port()}", "--num-processes", "2"]
    status = status if isinstance(status, tuple) else (status, status)
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    # CATERJAX_CACHE_DIR: conftest's tmp dir. One CPU device per process (the command
    # line would make one per core), so the 4 designs are 4 chunks of 1
    flags = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=1"
    env = dict(os.environ, PYTHONPATH=path, XLA_FLAGS=flags)
    python = [[sys.executable, *first], [sys.executable, "-m", "caterjax.cli"]]
    procs = [
        subprocess.Popen(
            [*python[i], *cmd, *extra, *(second if i else ()), "--process-id", str(i)],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    errors = []
    try:
        for proc, expected in zip(procs, status, strict=True):
            if expected is None:  # any status, and stopped if it is still running
                try:
                    _, err = proc.communicate(timeout=60)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    _, err = proc.communicate()
            else:
                _, err = proc.communicate(timeout=300)  # a hang fails, not blocks
                assert proc.returncode == expected, err
            errors.append(err)
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return errors


def _records(out: Path) -> list[tuple]:
    """(process, chunks computed, chunks skipped) of each process in the last run."""
    run = json.loads((out / "sweep.json").read_text())["runs"][-1]
    return [
        (p["process"], p["chunks_computed"], p["chunks_skipped"]) for p in run["processes"]
    ]


def test_two_processes_write_the_one_process_table_and_resume_per_process(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL_SWEEP)
    one, two = tmp_path / "one", tmp_path / "two"
    assert main(["sweep", str(spec), "--out", str(one)]) == 0
    errors = _two_processes(spec, two)
    assert (two / "results.csv").read_bytes() == (one / "results.csv").read_bytes()
    info = json.loads((two / "sweep.json").read_text())
    assert info["complete"] and info["processes"] == 2 and info["chunks"] == 4
    assert _records(two) == [([0, 2], 2, 0), ([1, 2], 2, 0)]
    assert "sweep: process 1 of 2: chunk 2/2" in errors[1]
    # a run in which each process lost a part: each recomputes only its own
    for name in ("parts/chunk_00001.csv", "parts/chunk_00002.csv", "results.csv"):
        (two / name).unlink()
    _two_processes(spec, two, "--resume")
    assert (two / "results.csv").read_bytes() == (one / "results.csv").read_bytes()
    assert _records(two) == [([0, 2], 1, 1), ([1, 2], 1, 1)]


# process 0 of 2, interrupted (Ctrl-C) as it starts its second chunk, once process 1
# has finished both of its own and posted its record (`Processes.post`: the key of the
# first run_sweep call's "tally" of process 1)
INTERRUPTED_FIRST = """
import json, time
from jax._src import distributed
from caterjax.cli.main import cli
from caterjax.design import sweep
real, calls = sweep._program, []

def counting(*args):
    fn = real(*args)
    def wrapped(*a):
        calls.append(1)
        if len(calls) == 2:
            client, key = distributed.global_state.client, "caterjax/sweep/0/tally/1"
            for _ in range(1200):
                try:
                    if json.loads(client.key_value_try_get(key))["chunks_computed"] == 2:
                        break
                except Exception:
                    pass
                time.sleep(0.1)
            raise KeyboardInterrupt
        return fn(*a)
    return wrapped

sweep._program = counting
cli()  # (as `caterjax`: after an interrupt it exits at once, os._exit)
"""


def test_an_interrupted_run_records_every_process_s_counts(tmp_path):
    """Found 2026-12-25: the record of an interrupted multi-process run (`runs`,
    `interrupted`: true) held process 0's counts only, though the other processes'
    parts were written; it now sums every process's record as of its last chunk."""
    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL_SWEEP)
    two = tmp_path / "two"
    # process 1 then waits at the end for process 0, whose service is gone: its status
    # is no part of this test
    _two_processes(spec, two, first=("-c", INTERRUPTED_FIRST), status=(130, None))
    info = json.loads((two / "sweep.json").read_text())
    assert not info["complete"] and len(info["runs"]) == 1
    run = info["runs"][0]
    assert sorted(p.name for p in (two / "parts").glob("chunk_*.csv")) == [
        f"chunk_{i:05d}.csv" for i in (0, 1, 3)
    ]
    assert run["interrupted"] is True and "missing_processes" not in run
    assert (run["chunks_computed"], run["chunks_skipped"], run["designs_computed"]) == (
        3,
        0,
        3,
    )
    assert _records(two) == [([0, 2], 1, 0), ([1, 2], 2, 0)]
    assert len(run["devices"]) == 2


def test_processes_that_run_other_sweeps_are_refused_and_their_budgets_agree(tmp_path):
    """Every process must run the same sweep: one given another scheme would write its
    chunks beside the others', a table of two schemes that sweep.json called one
    (until 2026-12-24, silently). A memory budget is no part of it (it changes the
    chunks, not the numbers): process 0's chunk size is taken, where process 1 with
    its own once failed to find the parts it expected, status 2, leaving stray ones."""
    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL_SWEEP)
    one, two = tmp_path / "one", tmp_path / "two"
    assert main(["sweep", str(spec), "--out", str(one)]) == 0
    errors = _two_processes(spec, two, second=("--scheme", "imex_euler"), status=2)
    expected = (
        "caterjax: error: process 1 of 2 runs another scheme than process 0; allowed:"
        " the same spec, programme, --tol, --dtype, --scheme and --resume in every"
        " process"
    )
    for err in errors:
        assert err.strip().splitlines()[-1] == expected, err
        assert "Traceback" not in err
    assert not (two / "parts").exists()
    _two_processes(spec, two, second=("--memory-mb", "100"))
    assert (two / "results.csv").read_bytes() == (one / "results.csv").read_bytes()
    assert sorted(p.name for p in (two / "parts").iterdir()) == [
        f"chunk_{i:05d}.csv" for i in range(4)
    ]


BAD_FLAGS = [
    (["--coordinator", "localhost"], "--coordinator = 'localhost' is not allowed"),
    (["--coordinator", "localhost:0"], "PORT an integer 1..65535"),
    (["--coordinator", "localhost:65536"], "--coordinator = 'localhost:65536' is not"),
    (["--coordinator", ":1234"], "allowed: HOST:PORT with PORT an integer 1..65535"),
    (["--coordinator", "h:x", "--num-processes", "1"], "--coordinator = 'h:x' is not"),
    (["--num-processes", "0"], "--num-processes = '0' is not allowed; allowed: an"),
    (["--num-processes", "two"], "--num-processes = 'two' is not allowed"),
    (["--process-id", "2"], "--process-id = '2' is not allowed; allowed: an integer 0..1"),
    (["--process-id", "-1"], "--process-id = '-1' is not allowed"),
    # read as 10 and 1234 by int() until 2026-12-25
    (["--num-processes", "1_0"], "--num-processes = '1_0' is not allowed"),
    (["--coordinator", "localhost:1_234"], "--coordinator = 'localhost:1_234' is not"),
]


@pytest.mark.parametrize(("change", "expected"), BAD_FLAGS)
def test_bad_process_flags_exit_2_with_one_line(tmp_path, capsys, change, expected):
    flags = {"--coordinator": "localhost:1234", "--num-processes": "2", "--process-id": "0"}
    flags.update(zip(change[::2], change[1::2], strict=True))
    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL_SWEEP)
    args = ["sweep", str(spec), "--out", str(tmp_path / "out")]
    assert main([*args, *(x for kv in flags.items() for x in kv)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expected in err, err
    assert not (tmp_path / "out").exists()


def test_the_process_flags_go_together(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL_SWEEP)
    args = ["sweep", str(spec), "--out", str(tmp_path / "out"), "--num-processes", "2"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "caterjax: error: --num-processes without --coordinator and --process-id is not"
        " allowed; allowed: all of --coordinator, --num-processes, --process-id"
        " together, or none"
    )


@pytest.mark.parametrize("replaced", [False, True])
def test_results_parquet_equals_results_csv(tmp_path, replaced):
    pq = pytest.importorskip("pyarrow.parquet")
    spec = tmp_path / "spec.toml"
    out = tmp_path / "out"
    if replaced:  # the new result comes through DIR/.next and replaces the old one
        spec.write_text(SMALL_SWEEP)
        assert main(["sweep", str(spec), "--out", str(out)]) == 0
    spec.write_text(
        SMALL_SWEEP.replace("values = [1.8, 2.0, 2.2, 2.4]", "values = [1.8, 9.0]")
    )
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    assert json.loads((out / "sweep.json").read_text())["parquet"] == "results.parquet"
    csv, parquet = read_table(out / "results.csv"), pq.read_table(out / "results.parquet")
    assert len(csv["design"]) == 2 and not (out / ".next").exists()
    assert parquet.column_names == list(csv)
    for name, column in csv.items():
        values = parquet.column(name).to_pylist()
        if name == "status":
            assert values == column
            continue
        kind = "int64" if column.dtype.kind == "i" else "double"
        assert str(parquet.schema.field(name).type) == kind, name
        np.testing.assert_array_equal(np.array(values, dtype=column.dtype), column)
    assert not list(out.glob(".*.tmp"))


def test_without_pyarrow_there_is_no_parquet_and_sweep_json_says_so(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow: ImportError
    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL_SWEEP)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    assert json.loads((out / "sweep.json").read_text())["parquet"] is None
    assert (out / "results.csv").exists() and not (out / "results.parquet").exists()
