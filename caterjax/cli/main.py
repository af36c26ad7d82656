"""caterjax: simulate a caterpillar-inspired SMA soft robot (models crawl, lift,
planar), fit its parameters to measurements, sweep and optimise its design; `caterjax
COMMAND --help` for each command.

The command line is the only place that sets global JAX configuration.

    caterjax simulate MODEL [--preset P] [--activation instant|thermal]
                     [--set NAME=VALUE ...] [--t-end S] [--dt S] [--plot] --out DIR
    caterjax params [MODEL]
    caterjax fit RECIPE.toml --out DIR
    caterjax compare RECIPE_A.toml RECIPE_B.toml [--out DIR]
    caterjax predict RESULT.json --out DIR [--experiment NAME] [--set NAME=VALUE ...]
                     [--t-end S] [--samples N] [--seed S]
    caterjax sweep SPEC.toml --out DIR [--resume] [--memory-mb MB]
                   [--tol TOL] [--distributed | --coordinator HOST:PORT
                   --num-processes N --process-id I]
    caterjax optimize SPEC.toml --out DIR
    caterjax check-grad [--model all|MODEL] [--activation all|instant|thermal]

Bad input prints one line naming the field, the value and what is allowed, and exits
with status 2 before anything is compiled or written; so does a file that cannot be read
or written (the error of the operating system, in one line). Ctrl-C prints one line and
exits with status 130, SIGTERM (kill, a batch system's time limit) likewise with status
143. The model equations and every
parameter: docs/model.md ("Smart material actuation of multi-locomotion robot" is the
source paper).
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

from ..errors import InputError, Terminated
from ..version import version
from . import check_grad, compare, fit, optimize, params, predict, simulate, sweep
from .common import CREATED, Parser, remove_created
from .signals import signals_raise

COMMANDS = (simulate, params, fit, compare, predict, sweep, optimize, check_grad)


class Described:
    """The subcommands' `add_parser`, each command's --help opening with its one-line
    help (until 2026-12-25 only `caterjax --help` said what a command does: `caterjax
    compare --help` began with its usage and two bare RECIPE arguments)."""

    def __init__(self, sub):
        self.sub = sub

    def add_parser(self, name, **kwargs):
        kwargs.setdefault("description", kwargs.get("help"))
        return self.sub.add_parser(name, **kwargs)


def build_parser() -> Parser:
    parser = Parser(prog="caterjax", description=__doc__.split("\n\n")[0])
    parser.add_argument("--version", action="version", version=f"caterjax {version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for command in COMMANDS:
        command.add_parser(Described(sub))
    return parser


HOST_DEVICES_FLAG = "--xla_force_host_platform_device_count"


def one_device_per_core() -> None:
    """One XLA CPU device per core this process may use, unless XLA_FLAGS already sets
    the count. Only before JAX starts its backend (the count is read then)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if HOST_DEVICES_FLAG not in flags:
        has_affinity = hasattr(os, "sched_getaffinity")
        cores = len(os.sched_getaffinity(0)) if has_affinity else os.cpu_count() or 1
        os.environ["XLA_FLAGS"] = f"{flags} {HOST_DEVICES_FLAG}={cores}".strip()


def configure_jax() -> None:
    """float64; one CPU device per core (unless XLA_FLAGS already sets the count), so
    a posterior's chains run in parallel (`inference.nuts.chains_parallel`;
    computations use the first device unless they ask for more); and an on-disk
    compilation cache (CATERJAX_CACHE_DIR; default ~/.cache/caterjax/xla; empty turns
    it off), so a rerun skips most compiling. Runs before JAX starts its backend (the
    device count is read then)."""
    one_device_per_core()
    import jax

    # The command line computes in float64: files are for people, accuracy first.
    jax.config.update("jax_enable_x64", True)
    cache = os.environ.get("CATERJAX_CACHE_DIR", str(Path.home() / ".cache/caterjax/xla"))
    if cache:
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def _os_error(err: OSError) -> str:
    """An OSError in one line: what, on which file."""
    where = f"{err.filename}: " if err.filename else ""
    return f"{where}{err.strerror or err}".replace("\n", " ")


def main(argv=None) -> int:
    CREATED.clear()
    command = None
    try:
        args = build_parser().parse_args(argv)
        command = args.command
        configure_jax()
        with signals_raise():
            status = args.func(args)
    except InputError as err:
        message = f"caterjax: error: {err}"
        status = 2
    except BrokenPipeError:
        # the reader of the output went away (`caterjax params | head`; files are
        # written to regular files, never to pipes): stop quietly, with the status a
        # shell gives a command killed by SIGPIPE, and send Python's own flush at exit
        # to the null device, where it cannot raise again
        remove_created()
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + 13
    except OSError as err:  # a last resort: reading and writing files is checked first
        message = f"caterjax: error: {_os_error(err)}"
        status = 2
    except MemoryError:
        message = (
            "caterjax: error: out of memory; allowed: a smaller run (fewer segments,"
            " steps, designs or trace rows)"
        )
        status = 2
    except KeyboardInterrupt as err:
        resume = "; resume with --resume" if command == "sweep" else ""
        what = "terminated (SIGTERM)" if isinstance(err, Terminated) else "interrupted"
        message = f"caterjax: {what}{resume}"
        status = 128 + signal.SIGTERM if isinstance(err, Terminated) else 130
    else:
        CREATED.clear()
        return status
    remove_created()
    print(message.replace("\n", " "), file=sys.stderr)
    return status


def cli() -> None:
    """The `caterjax` program: `main` on sys.argv, exiting with its status. After Ctrl-C
    or SIGTERM the process ends at once (os._exit, once the output is flushed): an
    interrupt can land while XLA compiles on its own threads, and the interpreter's
    normal shutdown beside them crashed with a segmentation fault (status 139) instead
    of 130."""
    status = main()
    if status in (130, 128 + signal.SIGTERM):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    sys.exit(status)


if __name__ == "__main__":
    cli()
