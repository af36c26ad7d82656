"""The processes of a multi-process sweep: barriers, an all-gather, posted records
and the summed run record.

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
starts (its barriers and key-value store), not through an XLA collective:
multihost_utils.sync_global_devices is a collective, and on CPU (gloo) it fails when
the processes reach it more than 30 s apart, as they do at the end of a sweep. JAX 0.10
has no public handle to that service's client, so `Processes` reaches it as
jax._src.distributed.global_state.client (as jax.experimental.array_serialization
does). A process waits up to WAIT_S for the others; one that dies is noticed by the
service's heartbeat (100 s by default) and the others stop with its error.
"""

from __future__ import annotations

import itertools
import json

import jax

from ..errors import InputError

WAIT_S = 7 * 24 * 3600  # how long a process waits for the others at a barrier, s
_calls = itertools.count()  # run_sweep calls in this process: one name space each


class Processes:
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

    def post(self, name: str, value) -> None:
        """Publish this process's latest `value` (JSON-serialisable) under `name`,
        replacing the one before, for `posted` (no waiting: no barrier)."""
        if self.client is not None:
            key = f"{self.prefix}/{name}/{jax.process_index()}"
            self.client.key_value_set(key, json.dumps(value), allow_overwrite=True)

    def posted(self, name: str) -> list:
        """The latest value every process has posted under `name`, in process order,
        None for a process that has posted none or where the service cannot be read
        (without waiting: what an interrupted process 0 can still learn)."""
        if self.client is None:
            return [None]
        values = []
        for p in range(jax.process_count()):
            try:
                values.append(
                    json.loads(self.client.key_value_try_get(f"{self.prefix}/{name}/{p}"))
                )
            except Exception:  # noqa: BLE001 - not posted (NOT_FOUND) or service gone
                values.append(None)
        return values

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
