"""Measured traces: the CSV schema and its validating loader (data/README.md).

A trace file is comma-separated text:

    # free-text comment lines (provenance), only before the header
    t [s],phi [rad],sigma_phi [rad]
    0.0,0.001,0.02
    0.1,0.004,0.02

Every header cell is `name [unit]`. The first column is `t [s]`; the others are any of
the trajectory columns of MODEL_SPEC section 6 (crawl `x1..xn [m]`, `v1..vn [m/s]`,
`T_E1.., T_C1.. [degC]`; lift `phi [rad]`, `omega [rad/s]`, `T_L [degC]`), each at most
once, plus optional standard deviations `sigma_<name>` in the unit of <name>. SI units,
angles in rad, temperatures in degC. One trace holds crawl or lift columns, not both.
Cells are plain decimal numbers; NaN and inf are refused. Nothing is evaluated.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import re
from pathlib import Path

import numpy as np

from ..errors import InputError, closest

# Required unit of each column pattern; <i> is a 1-based index (segment or link).
TRACE_UNITS: dict[str, str] = {
    "t": "s",
    "x<i>": "m",
    "v<i>": "m/s",
    "T_E<i>": "degC",
    "T_C<i>": "degC",
    "phi": "rad",
    "omega": "rad/s",
    "T_L": "degC",
}
SIGMA_PREFIX = "sigma_"
_CRAWL, _LIFT = ("x", "v", "T_E", "T_C"), ("phi", "omega", "T_L")
_INDEXED = re.compile(r"^(x|v|T_E|T_C)([1-9][0-9]*)$")
_CELL = re.compile(r"^\s*([^\[\]\s]+)\s*\[\s*([^\[\]]*?)\s*\]\s*$")
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def _family(name: str) -> str | None:
    """Column pattern family ('x', 'phi', ...) of a value column name, or None."""
    match = _INDEXED.match(name)
    if match:
        return match.group(1)
    return name if name in _LIFT or name == "t" else None


def _kind(name: str) -> str:
    """'lift' or 'crawl' for a valid value or sigma column name other than t."""
    return "lift" if _family(name.removeprefix(SIGMA_PREFIX)) in _LIFT else "crawl"


def trace_unit(name: str) -> str | None:
    """Required unit of a column name (`sigma_<name>` included), None if unknown."""
    base = name.removeprefix(SIGMA_PREFIX)
    family = _family(base)
    if family is None or (base == "t" and name != "t"):
        return None
    return TRACE_UNITS[family + "<i>" if family in _CRAWL else family]


def _examples() -> list[str]:
    """Valid column names for 'did you mean' hints."""
    values = ["phi", "omega", "T_L"] + [
        f"{p}{i}" for p in ("x", "v", "T_E", "T_C") for i in range(1, 10)
    ]
    return ["t", *values, *(SIGMA_PREFIX + v for v in values)]


@dataclasses.dataclass(frozen=True)
class MeasuredTrace:
    """A validated measured (or synthetic) trace.

    path:     the file it was read from.
    t:        (N,) sample times in s, strictly increasing, >= 0, N >= 2.
    values:   column name -> (N,) values in the column's unit (TRACE_UNITS), file order.
    sigma:    column name -> (N,) standard deviations > 0, same unit; only for the
              columns that have a `sigma_<name>` column.
    comments: the `#` lines before the header, without the `#` and one leading space.
    """

    path: str
    t: np.ndarray
    values: dict[str, np.ndarray]
    sigma: dict[str, np.ndarray]
    comments: list[str]

    @property
    def kind(self) -> str:
        """'crawl' or 'lift', from the value columns."""
        return _kind(next(iter(self.values)))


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
                f"{closest(name, _examples())}; allowed: t, x<i>, v<i>, T_E<i>, T_C<i>,"
                f" phi, omega, T_L and sigma_<name> (i = 1, 2, ...)"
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
    kinds = {_kind(n) for n in names[1:]}
    if len(kinds) > 1:
        raise InputError(
            f"{path}: the header mixes crawl columns (x, v, T_E, T_C) and lift columns"
            f" (phi, omega, T_L): {', '.join(names[1:])}; one trace is of one model"
        )
    return names


def _number(path: str, cell: str, at: str, name: str) -> float:
    """One data cell as a finite float; `at` is "row i (line L)"."""
    text = cell.strip()
    where = f"{path}: {at}, column {name!r}"
    if text.lower().lstrip("+-") in ("nan", "inf", "infinity"):
        raise InputError(
            f"{where}: {text!r} is not allowed: no NaN or inf, values must be finite"
        )
    if not _NUMBER.match(text):
        shown = "an empty cell" if not text else repr(text)
        raise InputError(f"{where}: {shown} is not a number")
    value = float(text)
    if not math.isfinite(value):
        raise InputError(f"{where}: {text!r} overflows to inf: values must be finite")
    return value


def load_trace(path, columns=None) -> MeasuredTrace:
    """Read and validate a trace CSV; raise `InputError` naming the first problem.

    path:    the CSV file (schema in the module docstring).
    columns: names (value or sigma columns) that must be present, or None.
    """
    path = str(path)
    file = Path(path)
    if not file.exists():
        raise InputError(f"{path}: trace file does not exist")
    if not file.is_file():
        raise InputError(f"{path}: is not a file; allowed: a trace CSV file")
    try:
        text = file.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as err:
        raise InputError(f"{path}: is not UTF-8 text ({err.reason})") from None
    if not text.strip():
        raise InputError(
            f"{path}: trace file is empty; allowed: '#' comments, a header row"
            " 't [s],...' and at least 2 data rows"
        )
    lines = text.splitlines()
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
        if trace_unit(name) is None:
            raise InputError(
                f"{path}: required column {name!r} is not a trace column name"
                f"{closest(name, _examples())}"
            )
        if name not in names:
            raise InputError(
                f"{path}: required column {name!r} is missing; the file has:"
                f" {', '.join(names)}"
            )
    rows: list[list[float]] = []
    where: list[str] = []  # "row i (line L)" of each data row, for messages
    for line, cells in enumerate(csv.reader(lines[k + 1 :]), start=k + 2):
        if not cells or (len(cells) == 1 and not cells[0].strip()):
            continue  # blank line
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
    if len(rows) < 2:
        raise InputError(
            f"{path}: has {len(rows)} data row{'' if len(rows) == 1 else 's'}; at least"
            " 2 are needed"
        )
    data = np.array(rows, dtype=float)
    data.setflags(write=False)  # the trace is frozen; its columns are read-only views
    t = data[:, 0]
    times = t.tolist()
    for i, ti in enumerate(times):
        if ti < 0:
            raise InputError(
                f"{path}: {where[i]}: time t = {ti!r} s is negative; allowed: t >= 0"
            )
        if i > 0 and not ti > t[i - 1]:
            raise InputError(
                f"{path}: {where[i]}: time t = {ti!r} s is not greater than"
                f" t = {times[i - 1]!r} s in the row before; time must be strictly"
                " increasing"
            )
    sigma = {}
    for j, name in enumerate(names):
        if name.startswith(SIGMA_PREFIX):
            bad = np.flatnonzero(data[:, j] <= 0)
            if bad.size:
                i = int(bad[0])
                raise InputError(
                    f"{path}: {where[i]}, column {name!r}: {float(data[i, j])!r} is not"
                    " allowed: a standard deviation must be > 0"
                )
            sigma[name.removeprefix(SIGMA_PREFIX)] = data[:, j]
    values = {
        n: data[:, j] for j, n in enumerate(names) if j and not n.startswith(SIGMA_PREFIX)
    }
    return MeasuredTrace(path=path, t=t, values=values, sigma=sigma, comments=comments)
