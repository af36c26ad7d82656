"""The exception types of caterjax: `InputError`, the one it raises for bad input, and
`Terminated`, SIGTERM as an interrupt.

Errors come in two tiers (see README): plain Python checks raise `InputError` before
anything is traced or compiled; inside jit, problems are reported as flags in the result
(for example `Trajectory.ok`), never as silent NaN.
"""

from __future__ import annotations

import difflib
import math
import re

import numpy as np


class InputError(ValueError):
    """Bad user input: names the field, the value and what is allowed."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread as Ctrl-C's KeyboardInterrupt is (the command
    line raises it, `cli.main`), so that a command stopped by `kill` (or a batch
    system's time limit) cleans up as after Ctrl-C: temporary files removed, an
    interrupted sweep's run recorded. Until 2026-12-25 SIGTERM ended the process at
    once, silently, with status 143. Here, not in the command line, so that a
    multi-process sweep can stop its other processes the same way
    (`design.processes`)."""


def closest(name: str, choices) -> str:
    """A ' (did you mean X?)' hint for a misspelt name, or ''."""
    match = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.5)
    return f" (did you mean {match[0]!r}?)" if match else ""


def numbered(name: str, choices) -> str:
    """For a parameter name numbered beyond its series in `choices` ('phase_13',
    'phase_0'): the hint ' (only phase_1 .. phase_12 are parameters)'; '' for any other
    name. closest() pointed phase_13 to 'phase_3' (until 2026-12-25), not what was
    meant: a 14-phase programme's phase 13 keeps its file's duration."""
    match = re.fullmatch(r"(.*\D)(\d+)", name)
    choices = list(choices)
    if match is None or name in choices:
        return ""
    prefix = match.group(1)
    numbers = sorted(
        int(c[len(prefix) :])
        for c in choices
        if c.startswith(prefix) and c[len(prefix) :].isdigit()
    )
    if len(numbers) < 2:
        return ""
    return f" (only {prefix}{numbers[0]} .. {prefix}{numbers[-1]} are parameters)"


def suggest(name: str, choices) -> str:
    """The hint for a name not in `choices`: numbered()'s for a number beyond a
    series, else closest()'s."""
    return numbered(name, choices) or closest(name, choices)


def require_finite(field: str, value: float, text: bool = False) -> float:
    """Return `value` as a float; raise `InputError` if it is not a finite number.

    text: `value` may be the number written as text (a command-line argument); else a
    str or a bool is refused, though float() takes them (until 2026-12-25 simulate(...,
    t_end="6") ran 6 s)."""
    if not text and isinstance(value, (str, bytes, bool, np.bool_)):
        raise InputError(f"{field} = {value!r} is not allowed: it must be a number")
    try:
        # float() reads Python's "1_0" as 10: a typo of 1.0 would run ten times over
        # (until 2026-12-25; a trace file refuses it as well)
        if isinstance(value, str) and "_" in value:
            raise ValueError
        x = float(value)
    except (TypeError, ValueError):
        # what is allowed, too: "V = 'abc' is not a number" said only what was wrong
        raise InputError(
            f"{field} = {value!r} is not allowed: it must be a number (e.g. 9, 0.5, 1e-3)"
        ) from None
    if not math.isfinite(x):
        raise InputError(f"{field} = {x} is not allowed: it must be a finite number")
    return x


def require_type(field: str, value, kind: type, allowed: str) -> None:
    """InputError unless `value` is a `kind`: "spec is of type str; allowed: ..." (an
    entry point given a path where it takes the loaded object failed with an
    AttributeError deep inside)."""
    if not isinstance(value, kind):
        raise InputError(f"{field} is of type {type(value).__name__}; allowed: {allowed}")
