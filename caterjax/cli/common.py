"""What every command shares: the one-line error parser, --set parsing, progress."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

from ..errors import InputError, require_finite
from ..models import registry
from .signals import raise_pending


def preload(module: str) -> None:
    """Import `module` in a background thread while the command computes (the figure
    modules import matplotlib: ~1.4 s, while compiling and running release the
    interpreter). A later import of it waits for this one; a failure here is left to
    that import to report."""

    def load():
        with contextlib.suppress(Exception):
            importlib.import_module(module)

    threading.Thread(target=load, daemon=True).start()


def plain(kind):
    """An option's type: `kind` (float or int) of its text, but Python's digit
    separators refused: float("1_0") and int("1_0") are 10, so a typo of 1.0 ran ten
    times as long (--t-end 1_0; until 2026-12-25). A refusal says what is allowed
    (argparse's own said "invalid float value: 'abc'")."""
    allowed = "an integer, e.g. 200" if kind is int else "a number, e.g. 6, 0.5 or 1e-3"

    def parse(text: str):
        try:
            if "_" in text:
                raise ValueError(text)
            return kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not allowed: {allowed}"
            ) from None

    return parse


class Parser(argparse.ArgumentParser):
    """argparse with errors as InputError: one line, status 2, no usage dump."""

    def error(self, message):
        raise InputError(message)


def parse_assignments(items, model_type) -> tuple[dict, dict]:
    """`NAME=VALUE` strings -> (parameter values, static options such as n_segments).

    VALUE is a number; for a per-segment parameter (the mass m of the crawl and the
    planar body) also a comma list, one value per segment.
    """
    values, options, given = {}, {}, {}
    names = model_type.params_type.names()
    for item in items or []:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError(f"--set {item!r} is not allowed: write NAME=VALUE")
        if name in given:  # the last would silently win over a value typed before
            raise InputError(
                f"--set {name} is given twice ({given[name]!r} and {text.strip()!r});"
                " allowed: each name once"
            )
        given[name] = text.strip()
        if name == "programme" and name in model_type.options:
            raise InputError(
                "--set programme is not allowed: it is a file; give it with --programme"
                " FILE"
            )
        if name in model_type.options:
            number = _set_number(name, text, text, "a finite number")
            options[name] = int(number) if number.is_integer() else number
            continue
        if name not in names:
            raise registry.unknown_parameter(name, model_type, "--set")
        per_segment = model_type.params_type.info(name)["per_segment"]
        allowed = "a finite number" + (
            ", or a comma list of them, one per segment" if per_segment else ""
        )
        parts = [_set_number(name, text, p, allowed) for p in text.split(",")]
        if len(parts) > 1 and not per_segment:
            raise InputError(
                f"--set {name}={text} is not allowed: {name} takes one number (only"
                " per-segment parameters take a comma list)"
            )
        values[name] = parts[0] if len(parts) == 1 else np.asarray(parts)
    return values, options


def _set_number(name: str, text: str, part: str, allowed: str) -> float:
    """One number, `part`, of --set NAME=TEXT; InputError naming the --set, the value
    and what is allowed when it is no number (until 2026-12-25 "k_E_hot = 'abc' is not
    a number", and "m = '' is not a number" for m=0.2,: neither --set nor what was
    allowed). A non-finite one is require_finite's "NAME = inf is not allowed"."""
    try:
        if "_" in part:  # float() reads Python's "1_0" as 10 (require_finite's rule)
            raise ValueError
        float(part)
    except ValueError:
        what = "it is not a number" if part == text else f"{part.strip()!r} is not a number"
        raise InputError(
            f"--set {name} = {text.strip()!r} is not allowed: {what}; allowed: {allowed}"
        ) from None
    return require_finite(name, part, text=True)


# folders prepare_out created in this command: removed again (if still empty) when the
# command fails, so a failed run leaves nothing behind
CREATED: list[Path] = []


def prepare_out(text, field: str = "--out") -> Path:
    """The output folder, created and proven writable before anything is computed
    (a probe file is made and removed); InputError naming it otherwise."""
    if not str(text).strip():
        raise InputError(
            f"{field} = {text!r} is not allowed: a folder's path (an empty one would"
            " write into the current folder)"
        )
    out = Path(text)
    if out.exists() and not out.is_dir():
        raise InputError(
            f"{field} = {text!r} is not allowed: it is an existing file; allowed: a"
            " folder (new or existing)"
        )
    missing = [p for p in (out, *out.parents) if not p.exists()]
    try:
        out.mkdir(parents=True, exist_ok=True)
        CREATED.extend(reversed(missing))
        fd, probe = tempfile.mkstemp(dir=out, prefix=".caterjax-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise InputError(
            f"{field} = {text!r} is not allowed: cannot create or write the folder"
            f" ({reason}); allowed: a folder you can write"
        ) from None
    return out


def remove_created() -> None:
    """Remove the folders prepare_out created, newest first, where still empty."""
    for path in reversed(CREATED):
        with contextlib.suppress(OSError):
            path.rmdir()
    CREATED.clear()


def report_progress(event) -> None:
    """Progress callback of the library's long runs: one line on stderr; an interrupt
    Python dropped stops the command here (`signals.raise_pending`)."""
    raise_pending()
    print(event, file=sys.stderr)


def show_notes(notes) -> None:
    """Print each note (what a user should know that is no error: a model's run notes,
    `Model.run_notes`, a result's notes) as one `note: ...` line on stdout."""
    for note in notes:
        print(f"note: {note}")
