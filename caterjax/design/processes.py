"""The processes of a multi-process sweep: barriers, an all-gather, posted records,
a stop of them all and the summed run record.

Multi-process (one machine or many): call jax.distributed.initialize() before the first
JAX computation (the CLI does, with --coordinator/--num-processes/--process-id or
--distributed) and call run_sweep the same way in every process, with DIR on a
filesystem they all see. The processes agree on the chunk size (a multiple of every
process's local device count, or all the designs in one chunk). Process p runs the
chunks whose index is congruent to p modulo the process count on its own local devices
and writes their parts; when every
process has written its parts, process 0 merges results.csv (and results.parquet) and
writes sweep.json, whose run record sums the processes' records (their own in
"processes"; after an interrupt, process 0's and the others' as of their last chunk,
which each posts as it writes a part: `Processes.post`, `interrupted_record`); every
process returns once the merged table is in place (its table read
from the parts). With `resume=True` each process skips those of its chunks whose part is
written, so a run in which some processes were killed continues where each stopped.
The merged table is a one-process run's, byte for byte where every process has as
many local devices as that one (the same chunks run the same programs).

The processes meet through the coordination service that jax.distributed.initialize()
starts (its key-value store), not through an XLA collective:
multihost_utils.sync_global_devices is a collective, and on CPU (gloo) it fails when
the processes reach it more than 30 s apart, as they do at the end of a sweep. JAX 0.10
has no public handle to that service's client, so `Processes` reaches it as
jax._src.distributed.global_state.client (as jax.experimental.array_serialization
does). A process waits up to WAIT_S for the others, polling the store (`POLL_S`),
never in one blocking call (a wait_at_barrier or blocking_key_value_get), in which
Python could not handle a signal until it returned.

Stopping. Every process stays connected to the service until it leaves it
(jax.distributed.shutdown, a barrier of all); one still connected when the service
goes (process 0's exit) aborts (SIGABRT: "Terminating process because the JAX
distributed service detected fatal errors"). So a process that is interrupted (Ctrl-C,
SIGTERM, a broken pipe) or fails asks the others to stop (`Processes.stop`: one key,
`STOP`, the first process's reason); each finds it (`Processes.check`: between chunks,
between a chunk's refinements, in every wait) and stops too; every process waits
until all have (`Processes.wait_stopped`), and all leave the service together
(`Processes.leave`); run_sweep does this, and the command line for what happens
around it (`stop_connected`). A process that dies (killed, out of memory, a node lost)
cannot ask: the service notices it by its heartbeat (100 s by default) and the others
abort, at once when process 0 dies.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import time

import jax
from jax.errors import JaxRuntimeError

from ..errors import InputError, Terminated

WAIT_S = 7 * 24 * 3600  # how long a process waits for the others, s
# a wait's first and longest pause between two tries, s: it doubles from the first, so
# a short wait ends within ~10 ms of the others' arrival, and a long one (processes
# that finished their chunks first) costs each process 8 requests/s to the service
POLL_S = (0.01, 0.25)
# the keys of a stop, one for the whole connection (not one run_sweep call's: after a
# stop every process leaves the service): the first process to ask and its reason,
# and a key per process that has stopped
STOP, STOPPED = "caterjax/stop", "caterjax/stopped"
_calls = itertools.count()  # run_sweep calls in this process: one name space each

# how a process stopped, as the others are told (`stop_reason`)
INTERRUPTED, TERMINATED = "was interrupted", "was terminated (SIGTERM)"
BROKEN_PIPE, FAILED = "lost the reader of its output (broken pipe)", "failed"


def stop_reason(err: BaseException) -> str:
    """How `err` stops a process, as the others are told (`Processes.stop`): Ctrl-C,
    SIGTERM (`Terminated`), a broken pipe (the reader of its output gone) or any
    other error."""
    if isinstance(err, Terminated):
        return TERMINATED
    if isinstance(err, KeyboardInterrupt):
        return INTERRUPTED
    return BROKEN_PIPE if isinstance(err, BrokenPipeError) else FAILED


def stop_error(process: int, count: int, reason: str) -> BaseException:
    """What a stop by process `process` of `count` (`stop_reason`) raises in the
    others: SIGTERM as SIGTERM (`Terminated`), an interrupt or a broken pipe as Ctrl-C
    (KeyboardInterrupt), so that each process exits as the one that was stopped; an
    error as one naming that process."""
    text = f"process {process} of {count} {reason}"
    if reason == FAILED:
        return InputError(f"{text} (its output says why)")
    return Terminated(text) if reason == TERMINATED else KeyboardInterrupt(text)


@dataclasses.dataclass(frozen=True)
class ProcessesStopping:
    """Progress event (several processes): this process stops, as another one asked
    (`Processes.stop`): `by` is that one, `reason` how it stopped (`stop_reason`)."""

    by: int
    reason: str
    process: tuple[int, int]  # (index, count) of the processes: this one's

    def __str__(self) -> str:
        where = process_text(self.process)
        return f"sweep: {where}stopping, as process {self.by} {self.reason}"


def _state():
    """jax.distributed's state (JAX 0.10: no public handle, module doc)."""
    from jax._src import distributed

    return distributed.global_state


class Processes:
    """The processes of one run_sweep call (`prefix`: its name space; None: the next
    call's): barriers, an all-gather and a stop through the key-value store of
    jax.distributed's coordination service (module doc); no-ops in one process. The
    process index and count are jax.distributed's, read without starting a backend."""

    def __init__(self, prefix: str | None = None):
        self.prefix = prefix or f"caterjax/sweep/{next(_calls)}"
        state = _state()
        self.client, self.index, self.count = None, 0, 1
        self.told = None  # the stop `check` raised: {"process": p, "reason": r}
        if state.client is not None and state.num_processes > 1:
            self.client = state.client
            self.index, self.count = state.process_id, state.num_processes
        elif state.client is None and jax.process_count() > 1:
            raise InputError(
                f"a sweep over {jax.process_count()} processes needs"
                " jax.distributed.initialize(); allowed: call it first (the command"
                " line does with --coordinator or --distributed)"
            )

    def _values(self, directory: str) -> dict:
        """{process: value} of the processes that have set their key in `directory`."""
        entries = self.client.key_value_dir_get(directory)
        return {int(k.rsplit("/", 1)[1]): json.loads(v) for k, v in entries}

    def _wait(self, ready, check: bool = True):
        """ready()'s first answer that is not None, asked between pauses (`POLL_S`),
        never in one blocking call: an interrupt lands in a pause (Python handles a
        signal only between its own steps), and a stop by another process raises here
        (`check`; with check=False not). TimeoutError after WAIT_S."""
        deadline, pause = time.monotonic() + WAIT_S, POLL_S[0]
        while (answer := ready()) is None:
            if check and self.stop_asked():
                # the others may have come in since ready() asked, and one of them then
                # stopped on what they gathered (processes that run other sweeps each
                # refuse it): the answer stands, and the stop lands at the next check.
                # (Until 2026-12-25 a process slow between the two calls said "process
                # 0 failed" instead of the refusal every process gives.)
                if (answer := ready()) is not None:
                    return answer
                self.check()
            if time.monotonic() > deadline:
                raise TimeoutError(f"sweep: the other processes did not come in {WAIT_S} s")
            time.sleep(pause)
            pause = min(2 * pause, POLL_S[1])
        return answer

    def barrier(self, name: str) -> None:
        """Wait until every process has reached the barrier `name`."""
        self.gather(name, None)

    def gather(self, name: str, value) -> list:
        """`value` (JSON-serialisable) of every process, in process order."""
        if self.client is None:
            return [value]
        key = f"{self.prefix}/{name}"
        self.client.key_value_set(f"{key}/{self.index}", json.dumps(value))

        def ready():
            values = self._values(key)
            return (
                [values[p] for p in range(self.count)]
                if len(values) == self.count
                else None
            )

        return self._wait(ready)

    def post(self, name: str, value) -> None:
        """Publish this process's latest `value` (JSON-serialisable) under `name`,
        replacing the one before, for `posted` (no waiting: no barrier)."""
        if self.client is not None:
            key = f"{self.prefix}/{name}/{self.index}"
            self.client.key_value_set(key, json.dumps(value), allow_overwrite=True)

    def posted(self, name: str) -> list:
        """The latest value every process has posted under `name`, in process order,
        None for a process that has posted none or where the service cannot be read
        (without waiting: what an interrupted process 0 can still learn)."""
        if self.client is None:
            return [None]
        values = []
        for p in range(self.count):
            try:
                values.append(
                    json.loads(self.client.key_value_try_get(f"{self.prefix}/{name}/{p}"))
                )
            except Exception:  # noqa: BLE001 - not posted (NOT_FOUND) or service gone
                values.append(None)
        return values

    def stop_asked(self) -> dict | None:
        """The stop a process has asked for ({"process": p, "reason": r}), or None (one
        request to the service)."""
        if self.client is None:
            return None
        try:
            return json.loads(self.client.key_value_try_get(STOP))
        except JaxRuntimeError as err:
            if str(err).startswith("NOT_FOUND"):
                return None
            raise

    def check(self) -> None:
        """Raise what a stop by another process raises here (`stop_error`), if one
        has asked; else nothing (one request to the service)."""
        first = self.stop_asked()
        if first is not None:
            self.told = first
            raise stop_error(first["process"], self.count, first["reason"])

    def stop(self, err: BaseException) -> None:
        """Ask every process to stop (`check` raises in each), `err` being what stops
        this one (`stop_reason`; the first process to ask is the one the others are
        told of), and say that this one has (`wait_stopped`)."""
        if self.client is None:
            return
        asked = {"process": self.index, "reason": stop_reason(err)}
        try:
            self.client.key_value_set(STOP, json.dumps(asked))
        except JaxRuntimeError as error:  # another process asked first
            if not str(error).startswith("ALREADY_EXISTS"):
                raise
        # the backend's start is a meeting too: each process's waits (2 min, then an
        # error) for every other's devices, so one that stops before its own (an
        # error in the command line's checks) starts it, for the others to go on and
        # find the stop
        with contextlib.suppress(Exception):
            jax.local_devices()
        self.client.key_value_set(f"{STOPPED}/{self.index}", "true", allow_overwrite=True)

    def has_stopped(self) -> bool:
        """Whether this process has stopped (`stop`) since it connected."""
        if self.client is None:
            return False
        try:
            self.client.key_value_try_get(f"{STOPPED}/{self.index}")
        except JaxRuntimeError as err:
            if str(err).startswith("NOT_FOUND"):
                return False
            raise
        return True

    def wait_stopped(self, end: str | None = None) -> None:
        """After `stop`: wait until every process has stopped too, or has reached the
        gather `end` (the last of the run, where it does no more work and leaves
        the service). Then every process can leave the service at once: its shutdown
        is a barrier of all, which fails (an abort) after jax.distributed's
        shutdown_timeout (300 s by default) of waiting for one still in a chunk."""
        if self.client is None:
            return
        ends = f"{self.prefix}/{end}" if end else None

        def ready():
            done = {*self._values(STOPPED), *(self._values(ends) if ends else ())}
            return True if len(done) == self.count else None

        self._wait(ready, check=False)

    def leave(self) -> None:
        """Leave the coordination service (jax.distributed.shutdown), as every process
        does after a stop (`wait_stopped`): until all have, each is still connected,
        and one whose service is gone (process 0's exit) aborts."""
        if self.client is not None:
            jax.distributed.shutdown()
            self.client = None


def stop_connected(err: BaseException) -> None:
    """After `err` (an interrupt or an error) outside run_sweep, in a process still
    connected to the coordination service (the command line, from
    jax.distributed.initialize() on): ask every process to stop, wait until all have,
    leave the service (module doc, "Stopping"). Nothing in one process, once the
    service is left (run_sweep stops its processes itself) or where this process has
    stopped before (a second Ctrl-C in its wait: it then ends at once)."""
    state = _state()
    if state.client is None or state.num_processes < 2:
        return
    group = Processes("caterjax/connected")
    if group.has_stopped():
        return
    group.stop(err)
    group.wait_stopped()
    group.leave()


def interrupted_record(own: dict, posted: list) -> dict:
    """The record of a run interrupted in process 0: with one process its own (`own`);
    with several the total (`total_record`) of `own` and the others' latest posted
    records (`Processes.posted`, each as of its last finished chunk), those that could
    not be read listed in "missing_processes" (their counts are not in the total)."""
    if len(posted) == 1:
        return own
    records = [own, *(r for r in posted[1:] if r is not None)]
    missing = [p for p, r in enumerate(posted) if p and r is None]
    total = {**total_record(records), "interrupted": True}
    return {**total, "missing_processes": missing} if missing else total


def total_record(records: list[dict]) -> dict:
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


def process_text(process: tuple[int, int]) -> str:
    """'process p of N: ' in a multi-process run, else an empty string."""
    return f"process {process[0]} of {process[1]}: " if process[1] > 1 else ""
