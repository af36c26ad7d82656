"""Ctrl-C and SIGTERM while a command runs: SIGTERM raises `errors.Terminated` as
Ctrl-C raises KeyboardInterrupt, and an interrupt that Python dropped is raised again at
the next progress report.

Python drops an exception raised inside a garbage-collection callback (JAX registers
one), reporting it as "Exception ignored in ..." with a traceback on stderr, and carries
on. A Ctrl-C whose handler ran there went unheeded: 4 of 21 sent to a one-process sweep
while it compiled (2026-12-25) left the run going on as if nothing had been pressed,
under a traceback. Now such a drop prints nothing and is remembered, and the CLI's
progress callbacks (between a sweep's chunks, a fit's iterations and starts, a sampler's
steps) call `raise_pending`, which stops the command there; so does the entry point once
its imports are done (`cli.entry`). Measured 2026-12-25, 20 Ctrl-C sent 0.3-3 s into
`caterjax fit fit/prototype_lift.toml`: on the tree before, 5 were dropped so (the fit
ran to its end), 9 ended in a traceback and 6 in one line; now all 20 end in one line,
status 130, within 1.3 s. An interrupt that was not
dropped is no concern of this module: it ends the command as before.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

from ..errors import Terminated

# interrupts Python dropped while the command ran (signals reach the main thread only)
_DROPPED: list[BaseException] = []


def _terminate(signum, frame):
    raise Terminated


def raise_pending() -> None:
    """Raise again the first interrupt that Python dropped during the command, if any,
    once (what reports progress while the command stops must not raise it again)."""
    if _DROPPED:
        first = _DROPPED[0]
        _DROPPED.clear()
        raise first


def _remembering(previous):
    """sys.unraisablehook that keeps a dropped interrupt for `raise_pending`, saying
    nothing, and leaves everything else to `previous`."""

    def hook(unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            _DROPPED.append(unraisable.exc_value.with_traceback(None))
        else:
            previous(unraisable)

    return hook


@contextlib.contextmanager
def remembering_drops():
    """While inside, dropped interrupts are kept for `raise_pending` (and not reported);
    the previous unraisable hook is restored after, the kept ones forgotten."""
    _DROPPED.clear()
    hook = sys.unraisablehook
    sys.unraisablehook = _remembering(hook)
    try:
        yield
    finally:
        sys.unraisablehook = hook
        _DROPPED.clear()


@contextlib.contextmanager
def signals_raise():
    """While the command runs, SIGTERM raises `Terminated` and dropped interrupts are
    remembered (main thread only: elsewhere Python cannot set a handler); the previous
    handler and unraisable hook are restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        with remembering_drops():
            yield
    finally:
        signal.signal(signal.SIGTERM, previous)
