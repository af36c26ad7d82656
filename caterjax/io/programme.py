"""Programme files: a TOML table of phases for the planar body (programmes/README.md).

    prog = load_programme("programmes/crawl_lift_roll.toml")

Every problem is one `InputError` naming the file, the field, the value and what is
allowed, raised before anything is compiled.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..models.gait import MAX_SEGMENTS
from ..models.planar.programme import Programme, check_played, phase
from .toml import TableReader, check_file_kind, read_toml

TOP_KEYS = ("title", "n_segments", "periodic", "block")
BLOCK_KEYS = ("name", "repeat", "phase")
PHASE_KEYS = ("name", "duration", "magnets", "expanders", "contractors", "lifts")


class ProgrammeReader(TableReader):
    """The table reader, with errors that name the programme file and the field as
    "block 2: repeat" or "phase 4 (block 2): duration": blocks and phases counted from
    1, a phase in the file's order across blocks, as its parameter phase_k counts it
    (not the 0-based block[1].phase[0] of the parsed lists)."""

    what = "programme"

    def path(self, key):
        return f"{self.where}: {key}" if self.where else key


# how the numbers count, in messages: a 0-based index or a segment's number given for
# a link was refused with the range only (until 2026-12-25)
NUMBERING = {
    "segment": "segments counted from 1 at the front",
    "link": "link l joins segments l and l+1",
}


def _indices(r: ProgrammeReader, key: str, top: int, what: str) -> list[int]:
    values = r.get(key, list, [])
    allowed = f"a list of distinct {what} numbers 1..{top} ({NUMBERING[what]})"
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= top:
            r.fail(f"{r.path(key)} = {values!r} is not allowed: {allowed}")
    if len(set(values)) != len(values):
        r.fail(f"{r.path(key)} = {values!r} repeats a value; allowed: {allowed}")
    return values


def _name(r: ProgrammeReader, default: str) -> str:
    """The table's `name`: text with something in it (an empty name was taken, and
    the figure's legend, summary.json and the notes showed a phase called '')."""
    name = r.get("name", str, default)
    if not name.strip():
        r.fail(f"{r.path('name')} = {name!r} is not allowed: a non-empty text")
    return name


def parse_programme(doc: dict, source: str = "<dict>") -> Programme:
    """Validate a programme given as a nested dict (the parsed TOML)."""
    check_file_kind(ProgrammeReader.what, source, doc, "programme", TOP_KEYS)
    top = ProgrammeReader(source, "", doc, TOP_KEYS)
    title = top.get("title", str, "")
    if "n_segments" not in top.table:  # (said "n_segments = None", Python's word)
        top.fail("missing field 'n_segments': it is required, an integer >= 2")
    n = top.table["n_segments"]
    # at most MAX_SEGMENTS, here: a larger one was refused by the model, without the
    # file's name ("n_segments = 100000 is not allowed: ...", until 2026-12-25)
    if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= MAX_SEGMENTS:
        top.fail(
            f"n_segments = {n!r} is not allowed: an integer from 2 to {MAX_SEGMENTS}"
            " (required)"
        )
    periodic = top.get("periodic", bool, False)
    if "block" not in top.table:
        top.fail("missing field 'block': give at least one [[block]] of phases")
    blocks_doc = top.get("block", list)
    if not blocks_doc:
        top.fail("block = [] is not allowed: give at least one [[block]]")
    blocks, names = [], {}  # name -> the phase that has it
    for b, table in enumerate(blocks_doc):
        br = ProgrammeReader(source, f"block {b + 1}", table, BLOCK_KEYS)
        block_name = _name(br, f"block {b + 1}")
        repeat = br.get("repeat", int, 1)
        if "phase" not in br.table:
            br.fail(
                f"missing field {br.path('phase')!r}: give at least one [[block.phase]]"
                " (each with its duration)"
            )
        phases_doc = br.get("phase", list)
        if not phases_doc:
            br.fail(f"{br.path('phase')} = [] is not allowed: give at least one phase")
        phases = []
        for k, ptable in enumerate(phases_doc):
            number = sum(len(done) for done, _ in blocks) + k + 1  # phase_<number>
            where = f"phase {number} (block {b + 1})"
            pr = ProgrammeReader(source, where, ptable, PHASE_KEYS)
            name = _name(pr, f"{block_name} {k + 1}")
            if name in names:  # (the first was not named, until 2026-12-25)
                pr.fail(
                    f"{pr.path('name')} = {name!r} is used twice ({names[name]} has it"
                    " too); allowed: unique names"
                )
            names[name] = where
            duration = pr.get("duration", float)
            if not duration > 0:  # the value as written: 'duration = 0', not 0.0
                written = ptable["duration"]
                pr.fail(
                    f"{pr.path('duration')} = {written!r} is not allowed: it must be > 0 s"
                )
            phases.append(
                phase(
                    name,
                    duration,
                    n,
                    _indices(pr, "magnets", n, "segment"),
                    _indices(pr, "expanders", n - 1, "link"),
                    _indices(pr, "contractors", n - 1, "link"),
                    _indices(pr, "lifts", n - 1, "link"),
                )
            )
        try:  # before any phase is played: a repeat of 1e12 would fill the memory
            check_played(repeat, sum(len(p) * r for p, r in blocks) + len(phases) * repeat)
        except InputError as err:
            br.fail(br.path("repeat") + str(err).removeprefix("repeat"))
        blocks.append((phases, repeat))
    try:
        return Programme.from_blocks(blocks, periodic, title)
    except InputError as err:
        top.fail(str(err))


def load_programme(path) -> Programme:
    """Read and validate a programme file."""
    return parse_programme(read_toml(path, "programme"), str(path))


def read_programme_option(r: TableReader, cls, where: str) -> dict:
    """{"programme": Programme} from the table's `programme` field (a file, relative to
    the spec's or recipe's folder), {} without one; refused for models without that
    static option."""
    if "programme" not in r.table:
        return {}
    if "programme" not in cls.options:
        r.fail(
            f"{where}.programme is not allowed for {cls.name}: it has no programme"
            " (a static option of the planar model)"
        )
    name = r.get("programme", str)
    base = Path(r.recipe).parent if str(r.recipe) != "<dict>" else Path()
    try:
        return {"programme": load_programme(base / name)}
    except InputError as err:  # named as the field that points to the file
        r.fail(f"{r.path('programme')} = {name!r}: {err}")
