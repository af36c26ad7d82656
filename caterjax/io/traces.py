"""Measured traces: the CSV schema and its validating loader (data/README.md).

A trace file is comma-separated text:

    # free-text comment lines (provenance), only before the header
    t [s],phi [rad],sigma_phi [rad]
    0.0,0.001,0.02
    0.1,0.004,0.02

Every header cell is `name [unit]`. The first column is `t [s]`; the others are any of
the trajectory columns of a registered model (`Model.column_units`: crawl
`x1..xn [m]`, `v1..vn [m/s]`, `T_E1.., T_C1.. [degC]`; lift `phi [rad]`,
`omega [rad/s]`, `T_L [degC]`), each at most once, plus optional standard deviations
`sigma_<name>` in the unit of <name>. SI units, angles in rad, temperatures in degC.
One trace holds the columns of one model.
Cells are plain decimal numbers; NaN and inf are refused. Nothing is evaluated.
An empty value cell is a missing value (NaN in `MeasuredTrace.values`; a fit skips it and
counts it); the time cell of a row is never empty, and a `sigma_<name>` cell is empty
exactly where its <name> cell is. Sample times may be irregular (jittered) but must be
strictly increasing.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import re
from pathlib import Path

import numpy as np

from ..errors import InputError, closest
from ..models import registry

SIGMA_PREFIX = "sigma_"
_CELL = re.compile(r"^\s*([^\[\]\s]+)\s*\[\s*([^\[\]]*?)\s*\]\s*$")
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def _patterns() -> list[tuple[str, str, re.Pattern, str]]:
    """(model, pattern, regex, unit) of every registered model's trajectory columns;
    '<i>' in a pattern is a 1-based index."""
    out = []
    for name in registry.names():
        for pattern, unit in registry.get(name).column_units().items():
            regex = re.escape(pattern).replace(re.escape("<i>"), "[1-9][0-9]*")
            out.append((name, pattern, re.compile(f"^{regex}$"), unit))
    return out


def trace_units() -> dict[str, str]:
    """Required unit of each column pattern: 't' and every registered model's columns."""
    units = {"t": "s"}
    for _, pattern, _, unit in _patterns():
        units.setdefault(pattern, unit)
    return units


def _models_of(name: str) -> set[str]:
    """Models having a value column `name` (sigma_ prefix removed)."""
    base = name.removeprefix(SIGMA_PREFIX)
    return {model for model, _, regex, _ in _patterns() if regex.match(base)}


def trace_unit(name: str) -> str | None:
    """Required unit of a column name (`sigma_<name>` included), None if unknown."""
    base = name.removeprefix(SIGMA_PREFIX)
    if base == "t":
        return "s" if name == "t" else None
    for _, _, regex, unit in _patterns():
        if regex.match(base):
            return unit
    return None


def _allowed_text() -> str:
    return ", ".join(["t", *dict.fromkeys(p for _, p, _, _ in _patterns())])


def _examples() -> list[str]:
    """Valid column names for 'did you mean' hints."""
    values = []
    for _, pattern, _, _ in _patterns():
        if "<i>" in pattern:
            values += [pattern.replace("<i>", str(i)) for i in range(1, 10)]
        else:
            values.append(pattern)
    return ["t", *values, *(SIGMA_PREFIX + v for v in values)]


def column_hint(name: str) -> str:
    """A ' (did you mean X?)' hint for a name that is no trace column: segments and
    links count from 1, so 'x0' points to 'x1'."""
    zero = re.fullmatch(r"(.*\D)0+", name)
    if zero and trace_unit(zero.group(1) + "1") is not None:
        return f" (indices start at 1: did you mean {zero.group(1) + '1'!r}?)"
    if trace_unit(name + "1") is not None:  # 'theta' was pointed to 'theta9'
        return f" (one per segment, indices from 1: did you mean {name + '1'!r}?)"
    return closest(name, _examples())


@dataclasses.dataclass(frozen=True)
class MeasuredTrace:
    """A validated measured (or synthetic) trace.

    path:     the file it was read from.
    t:        (N,) sample times in s, strictly increasing, >= 0, N >= 2.
    values:   column name -> (N,) values in the column's unit (`trace_units`), file order;
              NaN where the cell was empty (a missing value).
    sigma:    column name -> (N,) standard deviations > 0, same unit; only for the
              columns that have a `sigma_<name>` column (NaN where the value is missing).
    comments: the `#` lines before the header, without the `#` and one leading space.
    """

    path: str
    t: np.ndarray
    values: dict[str, np.ndarray]
    sigma: dict[str, np.ndarray]
    comments: list[str]

    @property
    def models(self) -> tuple[str, ...]:
        """The registered models whose trajectory has every value column."""
        common = set.intersection(*(_models_of(n) for n in self.values))
        return tuple(m for m in registry.names() if m in common)

    @property
    def kind(self) -> str:
        """The model the columns belong to (the first, if several have them all)."""
        return self.models[0]

    def missing(self, name: str) -> int:
        """How many values of column `name` are missing (empty cells)."""
        return int(np.count_nonzero(np.isnan(self.values[name])))


def _header(path: str, cells: list[str], line: int) -> list[str]:
    """Validate the header row; return the column names."""
    names: list[str] = []
    for j, cell in enumerate(cells, start=1):
        match = _CELL.match(cell)
        if not match or not match.group(2):
            shown = cell.strip()
            if not shown:
                raise InputError(
                    f"{path}: header column {j} is empty: write every header cell as"
                    " 'name [unit]' (is there a trailing comma?)"
                )
            if j == 1 and _NUMBER.match(shown):
                raise InputError(
                    f"{path}: line {line} starts with the number {shown!r} but the"
                    " header row is missing: the first line after the '#' comments"
                    " must be the header, e.g. 't [s],phi [rad]'"
                )
            other = next((c for c in (";", "\t") if c in shown and "[" in shown), None)
            if other is not None:
                raise InputError(
                    f"{path}: header column {j} {shown!r} holds {other!r}; allowed:"
                    " commas between the cells (the file is read as comma-separated)"
                )
            paren = re.fullmatch(r"([^\s()\[\]]+)\s*\(\s*([^()]*?)\s*\)", shown)
            if paren:  # a spreadsheet's 't (s)': the unit is read between brackets only
                name, unit = paren.groups()
                allowed = trace_unit(name) or unit
                wrong = (
                    f", and {unit!r} is not its unit (SI units, angles in rad,"
                    " temperatures in degC)"
                    if unit != allowed
                    else ""
                )
                raise InputError(
                    f"{path}: header column {j} {shown!r} gives its unit in"
                    f" parentheses{wrong}; allowed: '{name} [{allowed}]', the unit in"
                    " square brackets"
                )
            raise InputError(
                f"{path}: header column {j} {shown!r} has no unit: write every header"
                " cell as 'name [unit]', e.g. 't [s]' or 'phi [rad]'"
            )
        names.append(match.group(1))
    if names[0] != "t":
        raise InputError(
            f"{path}: the first column is {names[0]!r}; allowed: the first column must"
            " be the time, 't [s]'"
        )
    seen: dict[str, int] = {}
    for j, (cell, name) in enumerate(zip(cells, names, strict=True), start=1):
        unit = _CELL.match(cell).group(2)
        allowed = trace_unit(name)
        if allowed is None:
            raise InputError(
                f"{path}: header column {j} has unknown column name {name!r}"
                f"{column_hint(name)}; allowed: {_allowed_text()} and"
                " sigma_<name> (i = 1, 2, ...)"
            )
        if unit != allowed:
            raise InputError(
                f"{path}: header column {j} {name!r} has unit {unit!r}; allowed:"
                f" {allowed} (SI units, angles in rad, temperatures in degC)"
            )
        if name in seen:
            raise InputError(
                f"{path}: duplicate column {name!r}: header columns {seen[name]} and {j}"
            )
        seen[name] = j
    if len(names) < 2:
        raise InputError(f"{path}: the header has only the time column 't'; add values")
    for name in names:
        if name.startswith(SIGMA_PREFIX) and name[len(SIGMA_PREFIX) :] not in seen:
            raise InputError(
                f"{path}: sigma column {name!r} has no value column"
                f" {name[len(SIGMA_PREFIX) :]!r}; a sigma_<name> column needs <name>"
            )
    if not set.intersection(*(_models_of(n) for n in names[1:])):
        groups: dict[str, list[str]] = {}
        for n in names[1:]:
            groups.setdefault(" or ".join(sorted(_models_of(n))), []).append(n)
        parts = " and ".join(f"{m} columns ({', '.join(c)})" for m, c in groups.items())
        raise InputError(f"{path}: the header mixes {parts}; one trace is of one model")
    return names


def _cell_text(text: str) -> str:
    """A cell as a message quotes it: a long one cut, with its length (a 5000-digit
    number was quoted whole, a 5000-character line; until 2026-12-25)."""
    return repr(text) if len(text) <= 40 else f"{text[:30]!r}... ({len(text)} characters)"


def _number(path: str, cell: str, at: str, name: str) -> float:
    """One data cell as a finite float (NaN for an empty value cell, a missing value);
    `at` is "row i (line L)"."""
    text = cell.strip()
    where = f"{path}: {at}, column {name!r}"
    if not text and name != "t":
        return math.nan
    if text.lower().lstrip("+-") in ("nan", "inf", "infinity"):
        # a MATLAB or pandas export writes NaN where a frame was dropped
        missing = (
            "; a missing value is an empty cell"
            if text.lower().lstrip("+-") == "nan" and name != "t"
            else ""
        )
        raise InputError(
            f"{where}: {_cell_text(text)} is not allowed: no NaN or inf, values must be"
            f" finite{missing}"
        )
    if not _NUMBER.match(text):
        shown = "an empty cell" if not text else _cell_text(text)
        raise InputError(f"{where}: {shown} is not a number")
    value = float(text)
    if not math.isfinite(value):
        raise InputError(
            f"{where}: {_cell_text(text)} overflows to inf: values must be finite"
        )
    if (
        value == 0
        and name.startswith(SIGMA_PREFIX)
        and re.search(r"[1-9]", text.split("e")[0].split("E")[0])
    ):
        raise InputError(
            f"{where}: {_cell_text(text)} underflows to 0, and a standard deviation must"
            " be > 0; allowed: a positive number a float holds (above about 1e-308)"
        )
    return value


# what `_plain_rows` reads: digits, signs, points, exponents, commas and line ends
_NOT_PLAIN = re.compile(r"[^0-9eE.+\-,\n]")
_EMPTY_CELL = re.compile(r"(?<=,)(?=,|\n|\Z)")


def _plain_rows(lines: list[str], names: list[str]) -> np.ndarray | None:
    """The data rows (N, columns) read by numpy's C parser, when every line after the
    header is a row of plain decimal numbers between commas (value cells may be empty)
    and none is blank, a comment or has spaces; else None, and `load_trace` reads the
    rows cell by cell, naming the first problem. numpy parses a cell as float() does
    (correctly rounded, the same grammar for these characters: `_NUMBER`), so both
    paths read the same values; a row of another length, a number that overflows or a
    sigma of 0 (its cell may have underflowed) gives None too, for the cell-by-cell
    path's message. load_trace of a 1e6-row trace of 5 columns: 23.7 s cell by cell,
    4.4 s so (medians of 3, back to back, 2-core machine under load, 2026-12-25)."""
    block = "\n".join(lines).rstrip("\n")
    if (
        not block
        or _NOT_PLAIN.search(block)
        or "\n\n" in block
        or block.startswith(",")
        or "\n," in block
    ):
        return None
    if ",," in block or ",\n" in block or block.endswith(","):
        block = _EMPTY_CELL.sub("nan", block)  # a missing value
    try:
        data = np.loadtxt(
            io.StringIO(block), delimiter=",", comments=None, ndmin=2, dtype=float
        )
    except ValueError:
        return None
    sigma = [j for j, n in enumerate(names) if n.startswith(SIGMA_PREFIX)]
    if data.shape[1] != len(names) or np.isinf(data).any() or (data[:, sigma] == 0).any():
        return None
    return data


def _cell_rows(path: str, lines: list[str], first_line: int, names: list[str]):
    """The data rows (N, columns) of `lines` (after the header; the first is line
    `first_line` of the file) read cell by cell, raising `InputError` at the first
    problem, and `where(i)`: "row i (line L)" of data row i, for later messages
    (blank lines are skipped, so rows and lines part)."""
    rows: list[list[float]] = []
    where: list[str] = []
    for line, cells in enumerate(csv.reader(lines), start=first_line):
        if not any(c.strip() for c in cells):
            continue  # a blank line, or a spreadsheet's empty row (",,"): no sample
        at = f"row {len(rows) + 1} (line {line})"
        if cells[0].lstrip().startswith("#"):
            raise InputError(
                f"{path}: {at} is a comment; '#' lines are allowed only before the header"
            )
        if len(cells) != len(names):
            raise InputError(
                f"{path}: {at} has {len(cells)} cells; the header has {len(names)}"
                f" columns ({', '.join(names)})"
            )
        rows.append([_number(path, c, at, n) for c, n in zip(cells, names, strict=True)])
        where.append(at)
    return np.array(rows, dtype=float).reshape(len(rows), len(names)), where.__getitem__


def _not_utf8(raw: bytes, err: UnicodeDecodeError) -> str:
    """What is wrong with a file that is no UTF-8, and where: Excel's "Unicode Text"
    is UTF-16 (with a byte-order mark), a Windows export often Latin-1/cp1252."""
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        return (
            "is UTF-16 text (a spreadsheet's 'Unicode Text'); allowed: UTF-8 text"
            " (save as 'CSV UTF-8')"
        )
    line = raw[: err.start].count(b"\n") + 1
    return (
        f"byte 0x{raw[err.start]:02x} on line {line} is not UTF-8 ({err.reason}; a"
        " Latin-1 or Windows-1252 file?); allowed: UTF-8 text"
    )


def load_trace(path, columns=None) -> MeasuredTrace:
    """Read and validate a trace CSV; raise `InputError` naming the first problem.

    path:    the CSV file (str, pathlib.Path or bytes; schema in the module docstring).
    columns: names (value or sigma columns) that must be present, or None.
    """
    # until 2026-12-25 columns = 5 was a TypeError, a path of bytes "does not exist"
    # though it did, and None "None: trace file does not exist"
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    if not isinstance(path, (str, os.PathLike)) or str(path) == "":
        raise InputError(
            f"path = {path!r} is not allowed: a trace file's path (str or pathlib.Path)"
        )
    path = str(path)
    if isinstance(columns, str):  # its letters were taken as names ('x' of 'x1')
        raise InputError(
            f"columns = {columns!r} is not allowed: a list of column names, e.g."
            f" [{columns!r}], or None"
        )
    if columns is not None and not isinstance(columns, (list, tuple, set, frozenset)):
        raise InputError(
            f"columns = {columns!r} is not allowed: a list of column names, or None"
        )
    file = Path(path)
    if not file.exists():
        raise InputError(f"{path}: trace file does not exist")
    if not file.is_file():
        raise InputError(f"{path}: is not a file; allowed: a trace CSV file")
    try:
        raw = file.read_bytes()
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise InputError(f"{path}: {_not_utf8(raw, err)}") from None
    except OSError as err:
        raise InputError(
            f"{path}: trace file cannot be read ({err.strerror or err}); allowed: a"
            " readable trace CSV file"
        ) from None
    if "\0" in text:
        raise InputError(f"{path}: contains a NUL character; allowed: CSV text")
    if not text.strip():
        raise InputError(
            f"{path}: trace file is empty; allowed: '#' comments, a header row"
            " 't [s],...' and at least 2 data rows"
        )
    # the CSV's own line ends only: str.splitlines would also split at U+2028, NEL,
    # form feeds and the like, which free-text comments may hold
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    comments: list[str] = []
    k = 0
    while k < len(lines) and (lines[k].lstrip().startswith("#") or not lines[k].strip()):
        if lines[k].strip():
            comment = lines[k].lstrip()[1:]
            comments.append(comment[1:] if comment.startswith(" ") else comment)
        k += 1
    if k == len(lines):
        raise InputError(f"{path}: has only comment lines, no header row 't [s],...'")
    names = _header(path, next(csv.reader([lines[k]])), k + 1)
    for name in columns or ():
        if not isinstance(name, str):
            raise InputError(
                f"{path}: required column {name!r} is not allowed: a column name (text)"
            )
        if trace_unit(name) is None:
            raise InputError(
                f"{path}: required column {name!r} is not a trace column name"
                f"{column_hint(name)}"
            )
        if name not in names:
            raise InputError(
                f"{path}: required column {name!r} is missing; the file has:"
                f" {', '.join(names)}"
            )
    data = _plain_rows(lines[k + 1 :], names)
    if data is None:  # cell by cell, naming the first problem
        data, where = _cell_rows(path, lines[k + 1 :], k + 2, names)
    else:  # one row per line after the header: no blank lines among them

        def where(i: int) -> str:
            return f"row {i + 1} (line {k + 2 + i})"

    if len(data) < 2:
        raise InputError(
            f"{path}: has {len(data)} data row{'' if len(data) == 1 else 's'}; at least"
            " 2 are needed"
        )
    data.setflags(write=False)  # the trace is frozen; its columns are read-only views
    t = data[:, 0]
    # the first row whose time is negative or not above the one before
    negative = np.flatnonzero(t < 0)
    stuck = np.flatnonzero(~(t[1:] > t[:-1])) + 1
    first = min([*negative[:1], *stuck[:1]], default=None)
    if first is not None:
        i = int(first)
        if t[i] < 0:
            raise InputError(
                f"{path}: {where(i)}: time t = {float(t[i])!r} s is negative; allowed:"
                " t >= 0"
            )
        raise InputError(
            f"{path}: {where(i)}: time t = {float(t[i])!r} s is not greater than"
            f" t = {float(t[i - 1])!r} s in the row before; time must be strictly"
            " increasing"
        )
    sigma = {}
    for j, name in enumerate(names):
        if name.startswith(SIGMA_PREFIX):
            base = names.index(name.removeprefix(SIGMA_PREFIX))
            odd = np.flatnonzero(np.isnan(data[:, j]) != np.isnan(data[:, base]))
            if odd.size:
                i = int(odd[0])
                raise InputError(
                    f"{path}: {where(i)}, column {name!r}: the cell is"
                    f" {'empty' if np.isnan(data[i, j]) else 'given'} but"
                    f" {names[base]!r} is {'given' if np.isnan(data[i, j]) else 'empty'};"
                    " allowed: a sigma cell is empty exactly where its value is missing"
                )
            bad = np.flatnonzero(data[:, j] <= 0)
            if bad.size:
                i = int(bad[0])
                raise InputError(
                    f"{path}: {where(i)}, column {name!r}: {float(data[i, j])!r} is not"
                    " allowed: a standard deviation must be > 0"
                )
            sigma[name.removeprefix(SIGMA_PREFIX)] = data[:, j]
    values = {
        n: data[:, j] for j, n in enumerate(names) if j and not n.startswith(SIGMA_PREFIX)
    }
    return MeasuredTrace(path=path, t=t, values=values, sigma=sigma, comments=comments)
