"""Compile a jitted function on a background thread, ahead of its first call.

A fit whose runs save only the samples its measurements read (`Problem.save_intervals`)
needs a second program for the figures' trajectories, saving every step
(`Problem.every_step`). XLA's compilation releases the interpreter, so it can compile
while the fit's own program is traced, compiled and run, instead of after it.

`CompiledAhead(fn, example)` starts `fn.lower(example).compile()` on a thread at
once; calling it waits for that and runs the compiled program. A call whose
argument does not match the example's shape and dtype, or a compilation that failed,
goes to `fn` itself (which then compiles, or raises, as a plain jitted call would).
"""

from __future__ import annotations

import threading

import jax.numpy as jnp
import numpy as np


class CompiledAhead:
    """A jitted `fn` of one array argument, compiled in the background for arguments
    shaped like `example` (an array)."""

    def __init__(self, fn, example):
        self.fn = fn
        self.shape = np.shape(example)
        self.dtype = jnp.result_type(example)  # canonical: float32 without x64
        self.compiled = None
        self.fallbacks = 0  # calls that went to fn (a mismatch or a failed compile)
        self.done = threading.Event()

        def compile_now():
            try:
                self.compiled = fn.lower(example).compile()
            except Exception:  # noqa: BLE001 - a call then reports it, through fn
                pass
            finally:
                self.done.set()

        # not a daemon: the interpreter waits for it at exit. Killed mid-compilation (a
        # daemon thread at exit, after Ctrl-C), XLA aborted the process with "FATAL:
        # exception not rethrown" after the clean one-line message.
        threading.Thread(target=compile_now).start()

    def __call__(self, x):
        self.done.wait()
        matches = np.shape(x) == self.shape and jnp.result_type(x) == self.dtype
        if self.compiled is None or not matches:
            self.fallbacks += 1
            return self.fn(x)
        return self.compiled(x)
