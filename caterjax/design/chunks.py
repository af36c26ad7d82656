"""How a sweep's designs are split into chunks: the memory one design needs, the chunk
size (as few equal chunks as the memory budget allows, each a multiple of the device
count, or one chunk of all the designs) and the plan of chunks in design order."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from . import metrics
from .spec import SweepSpec

OVERHEAD = 1  # measured: a design adds 0.5-1x its saved samples to the peak memory


def bytes_per_design(spec: SweepSpec, model) -> int:
    """Estimated memory of one design in a chunk, bytes: its saved samples x OVERHEAD,
    and with a tolerance its saved coordinates, kept for the refinements' estimates."""
    k = metrics.save_every(spec.setup.dt, spec.setup.metric_dt)
    samples = math.ceil(spec.setup.t_end / (spec.setup.dt * k) * (1 - 1e-12)) + 1
    params = spec.setup.base_params()
    state = model.initial_state(params, jnp.float32)
    signals = jax.eval_shape(lambda s: model.observe(0.0, s, params), state)
    width = sum(len(c) for c in model.columns().values())
    width += sum(math.prod(s.shape) for s in jax.tree.leaves(signals))
    kept = len(model.columns()["q"]) if spec.tol is not None else 0
    return samples * (width * OVERHEAD + kept) * jnp.dtype(spec.dtype).itemsize


def chunk_size(spec: SweepSpec, n_devices: int, memory_mb: float | None = None) -> int:
    """Designs per chunk: the design points split into as few chunks as the memory
    budget (MB) over the largest model's bytes per design allows, of equal size, a
    multiple of n_devices, so the last chunk's padding is under n_devices designs per
    chunk (a last chunk filled only to the budget's remainder would cost a full one:
    measured 2026-12-17, 40,000 designs in chunks of 5,586, the last 898 took 3.3 s as
    the others). Points that fit in one chunk are one chunk of all of them (padded to
    the multiple when run: until 2026-12-25 a one-design sweep on 2 devices reported
    "chunks of 2", and 225 designs "chunks of 228" on 4)."""
    budget = (memory_mb or spec.memory_mb) * 2**20
    per = bytes_per_design(spec, spec.setup.model(max(spec.setup.n_segments)))
    most = max(1, int(budget // per) // n_devices) * n_devices
    count = math.ceil(spec.n_points / most)
    if count == 1:
        return spec.n_points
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
