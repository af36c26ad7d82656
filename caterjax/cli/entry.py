"""The `caterjax` program's entry point: `main.cli`, imported only when called, so that
a Ctrl-C while the command line imports (jax and the rest: its first 1-3 s) ends it as
one later does, in one line with status 130. Until 2026-12-25 it was a traceback of the
import machinery, or, where Python dropped it in jax's garbage-collection callback
(`signals`), a traceback and a command that ran on to its end."""

from __future__ import annotations

import os
import sys

from .signals import raise_pending, remembering_drops


def cli() -> None:
    try:
        with remembering_drops():
            from .main import cli as run

            raise_pending()
    except KeyboardInterrupt:
        print("caterjax: interrupted", file=sys.stderr)
        sys.stderr.flush()
        os._exit(130)  # as main.cli after an interrupt: no interpreter shutdown
    run()
