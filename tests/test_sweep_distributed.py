"""A sweep over two processes on this machine (jax.distributed, --coordinator) writes
the same results.csv as one process, byte for byte, and resumes per process; an
interrupt (Ctrl-C, SIGTERM) or an error in either process stops both cleanly; the
process flags are checked before any JAX work; results.parquet equals results.csv."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from jax.errors import JaxRuntimeError
from recipes import SMALL_SWEEP  # 4 chunks: process 0 runs 0 and 2, 1 runs 1 and 3

from caterjax.cli.main import main
from caterjax.design import processes
from caterjax.design.table import read_table
from caterjax.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


CLI = ("-m", "caterjax.cli")


def _start_two(
    spec: Path, out: Path, *extra: str, second=(), programs=(CLI, CLI), between=None
):
    """Start `caterjax sweep` as processes 0 and 1 of 2 (`second` given to process 1
    only, process i as `python PROGRAMS[i]...`, e.g. a script's `-c CODE`), stderr
    piped; `between(process 0, its port)`, if given, is called before process 1
    starts."""
    port = _free_port()
    cmd = ["sweep", str(spec), "--out", str(out)]
    cmd += ["--coordinator", f"127.0.0.1:{port}", "--num-processes", "2"]
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    # CATERJAX_CACHE_DIR: conftest's tmp dir. One CPU device per process (the command
    # line would make one per core), so the 4 designs are 4 chunks of 1
    flags = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=1"
    env = dict(os.environ, PYTHONPATH=path, XLA_FLAGS=flags)
    python = [[sys.executable, *program] for program in programs]
    procs = []
    for i in range(2):
        if i and between is not None:
            between(procs[0], port)
        procs.append(
            subprocess.Popen(
                [*python[i], *cmd, *extra, *(second if i else ()), "--process-id", str(i)],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
        )
    return procs


def _finish(procs, status) -> list[str]:
    """The stderr of each process once it has exited with `status`, or status[i]
    (None: any, stopped after 60 s); a process still running after 300 s fails."""
    status = status if isinstance(status, tuple) else (status, status)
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


def _two_processes(spec: Path, out: Path, *extra: str, status=0, **how) -> list[str]:
    """Run `caterjax sweep` as processes 0 and 1 of 2 (`_start_two`); their stderr
    (each has exited with `status`, `_finish`)."""
    return _finish(_start_two(spec, out, *extra, **how), status)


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
    # process 1, waiting at the end for process 0, is stopped too (until 2026-12-25 it
    # aborted as process 0's service went)
    _two_processes(spec, two, programs=(("-c", INTERRUPTED_FIRST), CLI), status=130)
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


# 16 lift designs in 16 chunks of 1, each a 300,000-step run (about 0.2 s here): long
# enough for a signal to land while both processes still have chunks to run
SLOW_SWEEP = """
[sweep]
model = "lift"
t_end = 30.0
dt = 1e-4
memory_mb = 0.002
spot_check = 0
[vary.M_max]
lower = 1.8
upper = 2.4
num = 16
"""


def _wait_for_parts(out: Path, count: int, procs) -> None:
    """Wait until `count` parts are written in out/parts (both processes running)."""
    for _ in range(1200):
        if len(list((out / "parts").glob("chunk_*.csv"))) >= count:
            return
        assert all(proc.poll() is None for proc in procs)
        time.sleep(0.05)
    raise AssertionError(f"no {count} parts in 60 s")


@pytest.fixture(scope="module")
def slow_one(tmp_path_factory):
    """SLOW_SWEEP's spec and the results.csv of its one-process run."""
    folder = tmp_path_factory.mktemp("slow")
    spec = folder / "spec.toml"
    spec.write_text(SLOW_SWEEP)
    assert main(["sweep", str(spec), "--out", str(folder / "one")]) == 0
    return spec, (folder / "one" / "results.csv").read_bytes()


@pytest.mark.parametrize("target", [0, 1])
def test_an_interrupt_of_either_process_stops_both_and_a_resume_completes(
    tmp_path, slow_one, target
):
    """Found 2026-12-25: Ctrl-C (SIGINT) to process 0 ended process 1 with an abort
    (status 134, "Terminating process because the JAX distributed service detected
    fatal errors"): process 0 serves the coordination service, gone at its exit. Now
    the interrupted process asks the others to stop, each stops after its current
    chunk, and all leave the service together: both exit 130 with the one-process
    sweep's line. --resume then completes the table of the one-process run (checked
    after process 0's interrupt)."""
    spec, one = slow_one
    two = tmp_path / "two"
    procs = _start_two(spec, two)
    try:
        _wait_for_parts(two, 2, procs)
        procs[target].send_signal(signal.SIGINT)
    finally:
        errors = _finish(procs, 130)
    for err in errors:
        assert err.strip().splitlines()[-1] == "caterjax: interrupted; resume with --resume"
        assert "Traceback" not in err and "Terminating process" not in err, err
    stopping = f"sweep: process {1 - target} of 2: stopping, as process {target} was"
    assert f"{stopping} interrupted\n" in errors[1 - target]
    info = json.loads((two / "sweep.json").read_text())
    assert not info["complete"] and info["runs"][-1]["interrupted"] is True
    written = len(list((two / "parts").glob("chunk_*.csv")))
    assert 2 <= written < 16  # stopped early: the resume has chunks to compute
    assert info["runs"][-1]["chunks_computed"] == written  # every process counted
    if target == 1:  # (the resume is the same after either: checked once)
        return
    _two_processes(spec, two, "--resume")
    assert (two / "results.csv").read_bytes() == one
    computed = [
        p["chunks_computed"]
        for p in json.loads((two / "sweep.json").read_text())["runs"][-1]["processes"]
    ]
    assert sum(computed) == 16 - written


def test_sigterm_to_process_0_stops_both(tmp_path, slow_one):
    """Found 2026-12-25: SIGTERM (kill, a batch system's time limit) to a process of a
    multi-process sweep did nothing, the sweep ran on to its end (status 0): JAX's
    preemption service had put its own SIGTERM handler in place of the command
    line's. Now it stops every process as in one process: status 143, one line."""
    spec, _ = slow_one
    two = tmp_path / "two"
    procs = _start_two(spec, two)
    try:
        _wait_for_parts(two, 2, procs)
        procs[0].send_signal(signal.SIGTERM)
    finally:
        errors = _finish(procs, 143)
    expected = "caterjax: terminated (SIGTERM); resume with --resume"
    for err in errors:
        assert err.strip().splitlines()[-1] == expected, err
        assert "Traceback" not in err and "Terminating process" not in err, err
    stopping = "sweep: process 1 of 2: stopping, as process 0 was terminated (SIGTERM)"
    assert stopping in errors[1]
    assert len(list((two / "parts").glob("chunk_*.csv"))) < 16


def _interrupt_as_it_waits(proc, port) -> None:
    """SIGINT to `proc` once it serves the coordinator at `port` (it is in
    jax.distributed.initialize(), waiting for the other process to connect)."""
    for _ in range(1200):
        assert proc.poll() is None
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)


def test_ctrl_c_while_process_0_waits_for_the_others_to_connect_stops_both(tmp_path):
    """Ctrl-C to process 0 while jax.distributed.initialize() waits for process 1 to
    connect lands as it returns (Python handles a signal only then): now both stop,
    before any chunk; until 2026-12-25 process 0 exited there and process 1 aborted."""
    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL_SWEEP)
    two = tmp_path / "two"
    procs = _start_two(spec, two, between=_interrupt_as_it_waits)
    errors = _finish(procs, 130)
    for err in errors:
        assert err.strip().splitlines()[-1] == "caterjax: interrupted; resume with --resume"
        assert "Traceback" not in err and "Terminating process" not in err, err
    assert not list(two.glob("parts/chunk_*.csv"))


def test_an_error_in_one_process_stops_the_others_with_one_line(tmp_path):
    """A process that fails (here its --memory-mb, checked after it has connected)
    stops the others, each with one line naming it, status 2. Until 2026-12-25
    process 0 waited for it: 2 min, its JAX backend's start waiting for the failed
    one's devices, then a traceback, status 1."""
    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL_SWEEP)
    errors = _two_processes(spec, tmp_path / "two", second=("--memory-mb", "-1"), status=2)
    assert (
        errors[1].strip().splitlines()[-1].startswith("caterjax: error: --memory-mb = -1")
    ), errors[1]
    assert errors[0].strip().splitlines()[-1] == (
        "caterjax: error: process 1 of 2 failed (its output says why)"
    ), errors[0]
    assert not any("Traceback" in err or "Terminating process" in err for err in errors)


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


class _Service:
    """The key-value store of a coordination service, in this process: a stop asked
    by process 0 while this process waits in a gather whose last value comes in at
    the same moment (`arrive_with_stop`)."""

    def __init__(self):
        self.store, self.arrive_with_stop = {}, None

    def key_value_set(self, key, value, allow_overwrite=False):
        self.store[key] = value

    def key_value_dir_get(self, directory):
        return [(k, v) for k, v in self.store.items() if k.startswith(directory + "/")]

    def key_value_try_get(self, key):
        if key == processes.STOP and self.arrive_with_stop:
            # between this process's look at the gather and at the stop, the other
            # process came in, gathered, and stopped on what it gathered
            self.store.update(self.arrive_with_stop)
            self.store[key] = json.dumps({"process": 0, "reason": processes.FAILED})
            self.arrive_with_stop = None
        if key not in self.store:
            raise JaxRuntimeError("NOT_FOUND: no such key")
        return self.store[key]


def test_a_gather_completed_as_another_process_stops_gives_its_values():
    """Found 2026-12-25 (a loaded machine): processes running other sweeps each refuse
    it with one line, but process 1, descheduled between its look at the gather and
    its look for a stop, found process 0's stop first and said "process 0 of 2 failed"
    instead. Now the gather's values stand (the stop lands at the next check)."""
    group = processes.Processes("test")
    group.client, group.index, group.count = _Service(), 1, 2
    group.client.arrive_with_stop = {"test/alike/0": json.dumps("zero")}
    assert group.gather("alike", "one") == ["zero", "one"]
    assert group.told is None
    with pytest.raises(InputError, match="process 0 of 2 failed"):
        group.check()
