"""TOML files: reading them, and typed access to their tables with errors that name
the file, the field, the value and what is allowed (for recipes and specs)."""

from __future__ import annotations

import dataclasses
import math
import re
import sys
import tomllib
from pathlib import Path

from ..errors import InputError, closest
from ..optim.engine import OPTIMIZERS, Settings

MAX_STARTS = 1000  # optimiser starts at most (they run vmapped, all in memory at once)

# the fields that name one model run, in a recipe's [[experiment]] and a spec's [sweep]
# what a field of each Python type is in a TOML file, for messages
TOML_KINDS = {
    str: 'text (in "quotes")',
    bool: "true or false",
    dict: "a table",
    list: "an array ([...])",
}
RUN_KEYS = ("model", "preset", "activation", "n_segments", "programme", "t_end", "dt")


def read_toml(path, what: str) -> dict:
    """Parse a TOML file (a recipe or a spec); InputError if missing or malformed."""
    # a folder, or '' (the current folder), was 'cannot be read: [Errno 21] Is a
    # directory: '.'' (until 2026-12-25)
    if str(path) == "":
        raise InputError(f"{what} '' is not allowed: give a TOML file's path")
    if Path(path).is_dir():
        raise InputError(f"{what} {path} is a folder; allowed: a TOML file")
    try:
        # TOML is UTF-8 whatever the locale; a byte-order mark (a Windows editor's)
        # is not part of the text
        text = Path(path).read_text(encoding="utf-8-sig")
        return tomllib.loads(text)
    except FileNotFoundError:
        raise InputError(f"{what} {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{what} {path} cannot be read: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{what} {path} is not valid TOML: {err}") from None
    except ValueError:
        # tomllib converts an integer with int(), which refuses more digits than
        # sys.get_int_max_str_digits() (4300): a ValueError, not a TOMLDecodeError,
        # and it was a traceback (until 2026-12-25)
        limit = sys.get_int_max_str_digits()
        long = re.compile(rf"\d{{{limit + 1},}}")
        line = next(
            (
                i
                for i, x in enumerate(text.splitlines(), 1)
                if long.search(x.replace("_", ""))
            ),
            None,
        )
        at = f" on line {line}" if line else ""
        raise InputError(
            f"{what} {path} is not allowed: an integer of more than {limit} digits{at};"
            " allowed: numbers a float holds, e.g. 1e300"
        ) from None


# the top-level tables that make each kind of input file, what it is called in
# messages and the command that reads it, most specific first (an optimisation spec
# has a [sweep] table too)
FILE_KINDS = {
    "recipe": (
        ("fit", "free", "experiment", "measurement"),
        "a fit recipe",
        "caterjax fit RECIPE --out DIR",
    ),
    "programme": (("block",), "a programme", "caterjax simulate planar --programme FILE"),
    "optimize": (
        ("optimize", "design"),
        "an optimisation spec",
        "caterjax optimize SPEC --out DIR",
    ),
    "sweep": (("vary", "sweep"), "a sweep spec", "caterjax sweep SPEC --out DIR"),
}


def check_file_kind(what: str, source, doc, kind: str, allowed: tuple) -> None:
    """InputError when `doc`, read as a file of `kind` (a FILE_KINDS key; `what`, its
    word in messages: "recipe", "programme", "spec"), has a top-level table of another
    kind that `allowed` lacks: the message says which kind of file it is and which
    command runs it. Until 2026-12-25 only a sweep and an optimisation spec given to
    each other's command said so; a recipe given to `optimize` said "unknown field
    'fit' (did you mean 'title'?)", a sweep spec given to `fit` or `compare` "unknown
    field 'sweep'", a recipe given as a programme "unknown field 'fit'"."""
    if not isinstance(doc, dict):  # the reader says what it must be
        return
    for other, (tables, called, command) in FILE_KINDS.items():
        given = [t for t in tables if other != kind and t in doc and t not in allowed]
        if given:
            raise InputError(
                f"{what} {source}: unknown field {given[0]!r}: it is a table of"
                f" {called} (run it with `{command}`); allowed in"
                f" {FILE_KINDS[kind][1]}: {', '.join(allowed)}"
            )


def python_value(value):
    """A numpy or JAX number as the Python number, an array or a tuple as a list of
    them: a spec or recipe given from Python as a dict (parse_spec), with num =
    np.int64(3) or values = np.linspace(...), reads as its TOML would; until
    2026-12-25 those were refused as "not an integer" or "not an array"."""
    if isinstance(value, tuple):
        return [python_value(v) for v in value]
    if not isinstance(value, (str, bytes, dict, list)) and hasattr(value, "tolist"):
        return value.tolist()  # numpy scalars and arrays, JAX arrays (nested lists)
    return value


class TableReader:
    """Typed access to one TOML table, with errors that name the recipe and field."""

    what = "recipe"  # the kind of file, in messages: "recipe" or "spec"

    def __init__(self, recipe, where: str, table, allowed):
        self.recipe, self.where = recipe, where
        if not isinstance(table, dict):
            self.fail(f"{where} must be a table, not {type(table).__name__}")
        for key in table:
            if key not in allowed:
                self.fail(
                    f"unknown field {self.path(key)!r}{closest(key, allowed)}; allowed:"
                    f" {', '.join(allowed)}"
                )
        self.table = table

    def path(self, key):
        return f"{self.where}.{key}" if self.where else key

    def fail(self, message):
        raise InputError(f"{self.what} {self.recipe}: {message}")

    def get(self, key, kind, default=...):
        if key not in self.table:
            if default is ...:
                self.fail(f"missing field {self.path(key)!r}")
            return default
        value = python_value(self.table[key])
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                self.fail(
                    f"{self.path(key)} = {value!r} is not allowed: it must be a number"
                )
            if not math.isfinite(value):
                # an optional bound left out is often the infinite one that was meant
                # (until 2026-12-25 the message did not say so)
                hint = "" if default is ... else "; leave the field out for its default"
                self.fail(
                    f"{self.path(key)} = {value!r} is not allowed: it must be finite{hint}"
                )
            return float(value)
        if kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                # its own range, if narrower, is checked where it is read
                self.fail(f"{self.path(key)} = {value!r} is not allowed: an integer")
            if value < 1:
                self.fail(f"{self.path(key)} = {value!r} is not allowed: an integer >= 1")
            return value
        if not isinstance(value, kind):
            # in TOML's words: a "quoted string", a [table], an [array], true/false
            named = TOML_KINDS.get(kind, kind.__name__)
            self.fail(f"{self.path(key)} = {value!r} is not allowed: it must be {named}")
        return value

    def seed(self) -> int:
        """The `seed` field: an integer >= 0, default 0."""
        seed = self.table.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            self.fail(f"{self.path('seed')} = {seed!r} is not allowed: an integer >= 0")
        return seed

    def settings(self, optimizers=OPTIMIZERS, **defaults) -> Settings:
        """Optimiser settings from this table's OPTIMIZER_KEYS (Settings' defaults,
        overridden by `defaults`); `optimizers`: the allowed choices."""
        base = dataclasses.replace(Settings(), **defaults)
        optimizer = self.get("optimizer", str, base.optimizer)
        if optimizer == "lm" and "lm" not in optimizers:
            self.fail(
                f"{self.path('optimizer')} = 'lm' is not allowed: Levenberg-Marquardt"
                " needs a least-squares residual and this objective is a scalar metric;"
                f" choose one of {', '.join(optimizers)}"
            )
        if optimizer not in optimizers:
            self.fail(
                f"{self.path('optimizer')} = {optimizer!r} is not allowed: choose one of"
                f" {', '.join(optimizers)}"
            )
        learning_rate = self.get("learning_rate", float, base.learning_rate)
        if not learning_rate > 0:
            self.fail(
                f"{self.path('learning_rate')} = {learning_rate!r} is not allowed: it must"
                " be > 0"
            )
        if "learning_rate" in self.table and optimizer != "adam":
            # a value the run ignores is refused (until 2026-12-24 taken silently)
            self.fail(
                f"{self.path('learning_rate')} = {learning_rate!r} is not allowed:"
                f" {self.path('optimizer')} = {optimizer!r} ignores it; allowed: only"
                " with optimizer = 'adam'"
            )
        starts = self.get("starts", int, base.starts)
        if starts > MAX_STARTS:
            self.fail(
                f"{self.path('starts')} = {starts!r} is not allowed: at most {MAX_STARTS}"
                " (every start runs at once, in memory)"
            )
        tolerances = {}
        for key in ("gtol", "ftol"):
            tolerances[key] = self.get(key, float, getattr(base, key))
            if tolerances[key] < 0:
                self.fail(
                    f"{self.path(key)} = {tolerances[key]!r} is not allowed: it must be"
                    " >= 0"
                )
        return dataclasses.replace(
            base,
            optimizer=optimizer,
            learning_rate=learning_rate,
            starts=starts,
            seed=self.seed(),
            max_iter=self.get("max_iter", int, base.max_iter),
            **tolerances,
        )
