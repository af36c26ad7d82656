"""Trace CSV schema and loader, the synthetic traces and the paper's data files."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import re
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import example, given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import caterjax as cj  # noqa: E402
from caterjax.errors import InputError  # noqa: E402
from caterjax.io.traces import MeasuredTrace, load_trace, trace_unit, trace_units  # noqa: E402

DATA = Path(__file__).resolve().parent.parent / "data"
TRACES = DATA / "traces"
LIFT_CSV = TRACES / "synthetic_lift_thermal.csv"
CRAWL_CSV = TRACES / "synthetic_crawl_instant.csv"


def _generator():
    spec = importlib.util.spec_from_file_location(
        "make_synthetic", DATA / "make_synthetic.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _write(tmp_path, text, name="trace.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- accepted


def test_synthetic_lift_trace_loads():
    trace = load_trace(LIFT_CSV, columns=["phi", "sigma_phi"])
    assert isinstance(trace, MeasuredTrace) and trace.kind == "lift"
    assert trace.t.shape == (61,) and trace.t[0] == 0.0 and trace.t[-1] == 6.0
    np.testing.assert_allclose(np.diff(trace.t), 0.1, atol=1e-12)
    assert list(trace.values) == ["phi"] and list(trace.sigma) == ["phi"]
    assert np.all(trace.sigma["phi"] == 0.02)
    assert trace.comments[0].startswith("SYNTHETIC")
    assert "not measured" in trace.comments[0]
    assert trace.path == str(LIFT_CSV)


def test_synthetic_crawl_trace_loads():
    trace = load_trace(CRAWL_CSV, columns=["x1", "x2"])
    assert trace.kind == "crawl"
    assert trace.t.shape == (121,) and trace.t[-1] == 6.0
    np.testing.assert_allclose(np.diff(trace.t), 0.05, atol=1e-12)
    assert list(trace.values) == ["x1", "x2"]
    assert set(trace.sigma) == {"x1", "x2"}
    assert all(np.all(s == 1e-3) for s in trace.sigma.values())


def test_sidecars_describe_their_csv():
    for csv_path in (LIFT_CSV, CRAWL_CSV):
        side = json.loads(csv_path.with_suffix(".json").read_text())
        assert side["synthetic"] is True and side["generator"] == "data/make_synthetic.py"
        for key in ("model", "activation", "true_params", "noise_sigma", "seed", "t_end"):
            assert key in side
        assert side["dt"] > 0 and "caterjax_version" in side
        trace = load_trace(csv_path)
        assert side["n_samples"] == trace.t.size
        assert side["columns"] == ["t", *trace.values, *("sigma_" + c for c in trace.sigma)]
    lift = json.loads(LIFT_CSV.with_suffix(".json").read_text())
    assert lift["true_params"] == {"R_s": 1.62, "M_max": 1.9}
    assert lift["noise_sigma"] == {"phi": 0.02} and lift["seed"] == 0
    crawl = json.loads(CRAWL_CSV.with_suffix(".json").read_text())
    assert crawl["true_params"] == {"k_E_hot": 8.0, "k_C_hot": 12.0, "delta_E": 0.08}
    assert crawl["noise_sigma"] == {"x1": 1e-3, "x2": 1e-3} and crawl["seed"] == 1


def test_hand_written_trace(tmp_path):
    path = _write(
        tmp_path,
        "# measured 2024-05-01, bench 2\n"
        "#no space after the hash\n"
        "\n"
        "t [s], phi [rad] ,omega [rad/s],T_L [degC],sigma_phi [rad]\n"
        "0.5,0.0,0.0,20.0,0.01\n"
        "1.0, 1.5e-1 ,-2E-2,25.5,.02\n"
        "2,+3.,1,30,0.03\n"
        "\n",
    )
    trace = load_trace(path, columns=["phi", "T_L"])
    np.testing.assert_array_equal(trace.t, [0.5, 1.0, 2.0])
    np.testing.assert_array_equal(trace.values["phi"], [0.0, 0.15, 3.0])
    np.testing.assert_array_equal(trace.values["omega"], [0.0, -0.02, 1.0])
    assert list(trace.values) == ["phi", "omega", "T_L"]
    np.testing.assert_array_equal(trace.sigma["phi"], [0.01, 0.02, 0.03])
    assert list(trace.sigma) == ["phi"]
    assert trace.comments == ["measured 2024-05-01, bench 2", "no space after the hash"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        trace.t = None
    with pytest.raises(ValueError, match="read-only"):
        trace.values["phi"][0] = 1.0


def test_empty_cells_are_missing_values_and_jittered_times_are_fine(tmp_path):
    path = _write(
        tmp_path,
        "t [s],phi [rad],omega [rad/s],sigma_phi [rad]\n"
        "0.0,0.0,,0.01\n"
        "0.013,,0.5,\n"
        "0.0305,0.2,0.6,0.01\n"
        "0.04,0.3,,0.01\n",
    )
    trace = load_trace(path)
    np.testing.assert_array_equal(trace.t, [0.0, 0.013, 0.0305, 0.04])
    assert np.isnan(trace.values["phi"][1]) and np.isnan(trace.sigma["phi"][1])
    assert trace.missing("phi") == 1 and trace.missing("omega") == 2


def test_a_spreadsheets_empty_rows_are_blank_lines(tmp_path):
    """A spreadsheet saves its empty rows as bare commas (",,", CRLF line ends): they
    hold no sample and are skipped like blank lines (they were refused as an empty time
    cell); a row with a value but no time still is."""
    text = (
        "t [s],phi [rad],sigma_phi [rad]\r\n0,0.0,0.01\r\n,,\r\n0.1,0.2,0.01\r\n"
        " , ,\r\n,\r\n,,\r\n"
    )
    trace = load_trace(_write(tmp_path, text))
    np.testing.assert_array_equal(trace.t, [0.0, 0.1])
    np.testing.assert_array_equal(trace.values["phi"], [0.0, 0.2])
    bad = _write(tmp_path, text.replace(" , ,", ",0.3,0.01"))
    with pytest.raises(InputError, match=r"row 3 \(line 5\), column 't'"):
        load_trace(bad)


def test_crawl_columns_and_temperatures(tmp_path):
    path = _write(
        tmp_path,
        "t [s],x1 [m],x3 [m],v1 [m/s],T_E1 [degC],T_C2 [degC]\n"
        "0,0,0,0,20,20\n1,1,1,1,21,21\n",
    )
    trace = load_trace(path)
    assert list(trace.values) == ["x1", "x3", "v1", "T_E1", "T_C2"] and not trace.sigma


# cells a plain CSV holds: digits, signs, points and exponents in any order (mostly
# invalid), valid numbers of every magnitude, and empty (missing) value cells
_CELL_TEXT = st.one_of(
    st.text(alphabet="0123456789eE.+-", min_size=1, max_size=8),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.floats(allow_nan=False, allow_infinity=False).map(lambda x: f"{x:.25e}"),
    st.just(""),
    st.just("1e-400"),
    st.just("1e999"),
)


def _load_or_error(path):
    """[t, then each value and sigma column] or the InputError's message without the
    path."""
    try:
        trace = load_trace(path)
    except InputError as err:
        return str(err).replace(str(path), "PATH")
    return [trace.t, *trace.values.values(), *trace.sigma.values()]


@given(
    st.lists(st.tuples(_CELL_TEXT, _CELL_TEXT, _CELL_TEXT), min_size=1, max_size=6),
    st.booleans(),
)
@example([("0", "1e-400", "1"), ("1", "", "")], True)
@example([("0", "1.5", "0.5"), ("0.25", "2", "1e-400")], False)
def test_plain_rows_read_as_cell_by_cell(tmp_path, rows, increasing):
    """A file of plain numbers between commas is read by numpy's parser in one call,
    any other cell by cell (`io.traces`): both read the same values bitwise, and refuse
    the same files with the same message. A space before each cell (stripped) sends
    the same rows the cell-by-cell way."""
    if increasing:  # most files have valid times: the other cells get checked
        rows = [(repr(0.5 * i), x, s) for i, (_, x, s) in enumerate(rows)]
    header = "t [s],x1 [m],sigma_x1 [m]\n"
    plain = header + "".join(f"{t},{x},{s}\n" for t, x, s in rows)
    spaced = header + "".join(f" {t}, {x}, {s}\n" for t, x, s in rows)
    a = _load_or_error(_write(tmp_path, plain, "plain.csv"))
    b = _load_or_error(_write(tmp_path, spaced, "spaced.csv"))
    if isinstance(a, str) or isinstance(b, str):
        # the messages quote the stripped cell: the same text either way
        assert a == b
    else:
        for u, v in zip(a, b, strict=True):
            assert u.tobytes() == v.tobytes()


def test_a_long_plain_trace_reads_as_cell_by_cell(tmp_path):
    """2,000 rows of repr'd and 17-digit numbers with missing cells: the same bits
    whichever way the rows are read."""
    rng = np.random.default_rng(3)
    n = 2000
    x = rng.normal(0, 1, n) * 10.0 ** rng.integers(-300, 300, n)
    sigma = rng.uniform(0.5, 2, n)
    rows = [
        f"{0.001 * i!r},{float(x[i])!r},{sigma[i]:.17g}" + (",1.5" if i % 7 else ",")
        for i in range(n)
    ]
    header = "t [s],x1 [m],sigma_x1 [m],x2 [m]\n"
    a = _load_or_error(_write(tmp_path, header + "\n".join(rows) + "\n", "a.csv"))
    spaced = "\n".join(" " + r.replace(",", ", ") for r in rows)
    b = _load_or_error(_write(tmp_path, header + spaced, "b.csv"))
    assert not isinstance(a, str)
    for u, v in zip(a, b, strict=True):
        assert u.tobytes() == v.tobytes()
    t, x1, x2, sigma_x1 = a
    assert x1[1] == x[1] and sigma_x1[1] == sigma[1] and x2[1] == 1.5
    assert np.flatnonzero(np.isnan(x2)).tolist() == list(range(0, n, 7))


def test_trace_units():
    assert trace_units()["t"] == "s" and trace_units()["phi"] == "rad"
    cases = {
        "t": "s",
        "x12": "m",
        "v1": "m/s",
        "phi": "rad",
        "omega": "rad/s",
        "T_E1": "degC",
        "T_C3": "degC",
        "T_L": "degC",
        "sigma_x2": "m",
        "sigma_omega": "rad/s",
        "theta2": "rad",  # the planar model's columns
        "vz1": "m/s",
        "T_L1": "degC",
    }
    for name, unit in cases.items():
        assert trace_unit(name) == unit
    for bad in ("x0", "x", "sigma_t", "sigma_sigma_x1", "T_E", "Phi", "x01", "theta"):
        assert trace_unit(bad) is None


# ---------------------------------------------------------------------------- refused

GOOD_HEADER = "t [s],phi [rad],sigma_phi [rad]\n"
ERRORS = {
    "empty": ("", ["empty"]),
    "blank": ("\n  \n", ["empty"]),
    "comments only": ("# just a comment\n# another\n", ["no header"]),
    "no header": ("0.0,0.1\n0.1,0.2\n", ["header row is missing"]),
    "no units": ("t,phi\n0,0\n1,1\n", ["column 1", "'t'", "no unit", "name [unit]"]),
    "empty unit": ("t [s],phi []\n0,0\n1,1\n", ["column 2", "'phi []'", "no unit"]),
    "empty header cell": ("t [s],phi [rad],\n0,0,\n1,1,\n", ["column 3", "empty"]),
    "wrong unit": ("t [s],phi [deg]\n0,0\n1,1\n", ["'phi'", "'deg'", "allowed: rad"]),
    "wrong time unit": ("t [ms],phi [rad]\n0,0\n1,1\n", ["'t'", "'ms'", "allowed: s"]),
    "wrong T unit": ("t [s],T_L [K]\n0,20\n1,21\n", ["'T_L'", "'K'", "allowed: degC"]),
    "wrong sigma unit": (
        "t [s],x1 [m],sigma_x1 [mm]\n0,0,1\n1,1,1\n",
        ["'sigma_x1'", "'mm'", "allowed: m"],
    ),
    "unknown column": (
        "t [s],phii [rad]\n0,0\n1,1\n",
        ["column 2", "unknown column", "'phii'", "did you mean 'phi'"],
    ),
    "unknown index": (
        "t [s],x0 [m]\n0,0\n1,1\n",
        ["unknown column", "'x0'", "indices start at 1: did you mean 'x1'"],
    ),
    "semicolons": (
        "t [s];phi [rad]\n0;0\n1;1\n",
        ["column 1", "holds ';'", "commas between the cells"],
    ),
    "tabs": ("t [s]\tphi [rad]\n0\t0\n1\t1\n", ["holds '\\t'", "commas"]),
    "sigma underflows": (
        GOOD_HEADER + "0,0,0.1\n1,0,1e-400\n",
        ["row 2", "'sigma_phi'", "'1e-400' underflows to 0", "> 0"],
    ),
    "sigma of t": ("t [s],phi [rad],sigma_t [s]\n0,0,1\n1,1,1\n", ["unknown", "'sigma_t'"]),
    "duplicate": (
        "t [s],phi [rad],phi [rad]\n0,0,0\n1,1,1\n",
        ["duplicate column 'phi'", "columns 2 and 3"],
    ),
    "duplicate t": ("t [s],phi [rad],t [s]\n0,0,0\n1,1,1\n", ["duplicate column 't'"]),
    "first not t": ("phi [rad],t [s]\n0,0\n1,1\n", ["first column", "'phi'", "t [s]"]),
    "only t": ("t [s]\n0\n1\n", ["only the time column"]),
    "sigma without value": (
        "t [s],x1 [m],sigma_x2 [m]\n0,0,1\n1,1,1\n",
        ["sigma column 'sigma_x2'", "no value column 'x2'"],
    ),
    "mixed models": ("t [s],x1 [m],phi [rad]\n0,0,0\n1,1,1\n", ["mixes crawl", "lift"]),
    "non-numeric": (
        GOOD_HEADER + "0,0,0.1\n1,abc,0.1\n",
        ["row 2 (line 3)", "column 'phi'", "'abc' is not a number"],
    ),
    "empty sigma cell": (
        GOOD_HEADER + "0,0,0.1\n1,,0.1\n",
        ["row 2", "'sigma_phi'", "empty exactly where"],
    ),
    "empty time cell": (GOOD_HEADER + "0,0,0.1\n,1,0.1\n", ["row 2", "'t'", "empty cell"]),
    "python literal": (GOOD_HEADER + "0,0,0.1\n1,1_0,0.1\n", ["'1_0' is not a number"]),
    "expression": (GOOD_HEADER + "0,0,0.1\n1,2*3,0.1\n", ["'2*3' is not a number"]),
    "nan": (
        GOOD_HEADER + "0,0,0.1\n1,nan,0.1\n",
        ["row 2", "'phi'", "NaN", "finite", "a missing value is an empty cell"],
    ),
    # found 2026-12-25 (a lab's files): 't (s)' was told "has no unit", 'theta' was
    # pointed to 'theta9'
    "units in parentheses": (
        "t (s),phi (rad)\n0,0\n1,1\n",
        ["column 1", "'t (s)' gives its unit in parentheses; allowed: 't [s]'"],
    ),
    "degrees in parentheses": (
        "t [s],phi (deg)\n0,0\n1,1\n",
        ["column 2", "'deg' is not its unit", "allowed: 'phi [rad]'"],
    ),
    "no index": (
        "t [s],theta [rad]\n0,0\n1,1\n",
        ["unknown column name 'theta'", "did you mean 'theta1'?"],
    ),
    "inf": (GOOD_HEADER + "0,-inf,0.1\n1,0,0.1\n", ["row 1", "'phi'", "inf", "finite"]),
    "overflow": (GOOD_HEADER + "0,1e999,0.1\n1,0,0.1\n", ["row 1", "inf", "finite"]),
    "nan time": (GOOD_HEADER + "0,0,0.1\nNaN,0,0.1\n", ["row 2", "column 't'", "NaN"]),
    "time decreasing": (
        GOOD_HEADER + "0,0,0.1\n1,0,0.1\n0.5,0,0.1\n",
        ["row 3 (line 4)", "strictly increasing", "0.5"],
    ),
    "time repeated": (
        GOOD_HEADER + "0,0,0.1\n1,0,0.1\n1,0,0.1\n",
        ["row 3", "strictly increasing"],
    ),
    "negative time": (
        GOOD_HEADER + "-0.1,0,0.1\n1,0,0.1\n",
        ["row 1", "negative", "t >= 0"],
    ),
    "zero sigma": (
        GOOD_HEADER + "0,0,0.1\n1,0,0\n",
        ["row 2", "'sigma_phi'", "standard deviation must be > 0"],
    ),
    "negative sigma": (
        GOOD_HEADER + "0,0,-0.1\n1,0,0.1\n",
        ["row 1", "'sigma_phi'", "-0.1", "> 0"],
    ),
    "ragged short": (
        GOOD_HEADER + "0,0,0.1\n1,0\n",
        ["row 2 (line 3)", "2 cells", "header has 3 columns"],
    ),
    "ragged long": (
        GOOD_HEADER + "0,0,0.1,7\n1,0,0.1\n",
        ["row 1", "4 cells", "3 columns"],
    ),
    "one row": (GOOD_HEADER + "0,0,0.1\n", ["1 data row", "at least 2"]),
    "no rows": (GOOD_HEADER, ["0 data rows", "at least 2"]),
    # quoted whole until 2026-12-25: a message of 5,000 characters
    "long number": (
        GOOD_HEADER + "0,0,0.1\n1," + "9" * 5000 + ",0.1\n",
        ["row 2 (line 3)", "'999999999999999999999999999999'... (5000 characters)"],
    ),
    "long text": (
        GOOD_HEADER + "0,0,0.1\n1," + "x" * 5000 + ",0.1\n",
        ["'xxxxxxxxxxxxxxxxxxxxxxxxxxxxxx'... (5000 characters) is not a number"],
    ),
    "comment after header": (
        GOOD_HEADER + "0,0,0.1\n# late comment\n1,0,0.1\n",
        ["row 2 (line 3)", "comment", "before the header"],
    ),
}


@pytest.mark.parametrize("case", list(ERRORS))
def test_bad_trace_is_refused(tmp_path, case):
    text, keywords = ERRORS[case]
    path = _write(tmp_path, text)
    with pytest.raises(InputError) as err:
        load_trace(path)
    message = str(err.value)
    assert str(path) in message and len(message) < len(str(path)) + 400, message
    for word in keywords:
        assert word in message, (word, message)


def test_a_comment_may_hold_any_unicode_line_separator(tmp_path):
    """Only CSV's line ends (\\n, \\r\\n, \\r) end a line: U+2028, NEL and form
    feeds in a free-text comment stay in it (str.splitlines would split there)."""
    comment = "operator: A\u2028B\x85C\x0cD notes"
    path = tmp_path / "trace.csv"
    path.write_text(f"# {comment}\r\n{GOOD_HEADER}0,0,0.1\r\n1,0.5,0.1\r\n")
    trace = load_trace(path)
    assert trace.comments == [comment]
    assert list(trace.values["phi"]) == [0.0, 0.5]


def test_missing_file(tmp_path):
    path = tmp_path / "nope.csv"
    with pytest.raises(InputError, match="does not exist") as err:
        load_trace(path)
    assert str(path) in str(err.value)


def test_directory_is_not_a_trace(tmp_path):
    with pytest.raises(InputError, match="not a file"):
        load_trace(tmp_path)


def test_not_utf8(tmp_path):
    path = tmp_path / "binary.csv"
    path.write_bytes(b"t [s],phi [rad]\n0,\xff\xfe\n")
    with pytest.raises(InputError, match="UTF-8"):
        load_trace(path)


def test_a_file_in_another_encoding_is_named_with_where_and_how(tmp_path):
    """Found 2026-12-25 (a lab's files): a Latin-1 comment was "is not UTF-8 text
    (invalid continuation byte)", no line; Excel's "Unicode Text" (UTF-16) "invalid
    start byte"."""
    latin1 = "# op\u00e9rateur\nt [s],phi [rad]\n0,0\n1,1\n".encode("latin-1")
    path = _write(tmp_path, "")
    path.write_bytes(b"# bench\n" + latin1)
    with pytest.raises(InputError) as err:
        load_trace(path)
    assert str(err.value) == (
        f"{path}: byte 0xe9 on line 2 is not UTF-8 (invalid continuation byte; a"
        " Latin-1 or Windows-1252 file?); allowed: UTF-8 text"
    )
    path.write_text(GOOD_HEADER + "0,0,0.1\n1,1,0.1\n", encoding="utf-16")
    with pytest.raises(InputError, match=r"is UTF-16 text .*allowed: UTF-8 text"):
        load_trace(path)


def test_required_column_missing():
    with pytest.raises(InputError) as err:
        load_trace(LIFT_CSV, columns=["phi", "omega"])
    message = str(err.value)
    assert "required column 'omega' is missing" in message
    assert str(LIFT_CSV) in message and "t, phi, sigma_phi" in message


def test_required_column_must_be_a_trace_name():
    with pytest.raises(InputError, match=r"'omga' is not a trace column.*did you mean"):
        load_trace(LIFT_CSV, columns=["omga"])


# ------------------------------------------------------------------ synthetic traces


def _split(path):
    lines = Path(path).read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    data = np.array([[float(c) for c in line.split(",")] for line in lines[k + 1 :]])
    return lines[: k + 1], data


def test_regenerating_synthetic_traces_reproduces_committed_files(tmp_path):
    written = _generator().make_all(tmp_path)
    assert sorted(p.name for p in written) == sorted(
        p.name for p in TRACES.iterdir() if p.suffix in (".csv", ".json")
    )
    for csv_path in (LIFT_CSV, CRAWL_CSV):
        new = tmp_path / csv_path.name
        if new.read_bytes() != csv_path.read_bytes():  # else: bit-for-bit equal
            head_new, data_new = _split(new)
            head_old, data_old = _split(csv_path)
            assert head_new == head_old
            np.testing.assert_allclose(data_new, data_old, rtol=0, atol=1e-12)
        side_new = json.loads(new.with_suffix(".json").read_text())
        side_old = json.loads(csv_path.with_suffix(".json").read_text())
        side_new.pop("caterjax_version")
        side_old.pop("caterjax_version")
        assert side_new == side_old


def test_synthetic_lift_truth_reaches_90_deg_near_prototype_time():
    side = json.loads(LIFT_CSV.with_suffix(".json").read_text())
    params = cj.lift_params(**side["true_params"])
    traj = cj.simulate(cj.LiftModel(side["activation"]), params, side["t_end"])
    t90, found = cj.time_to_angle(traj)
    assert bool(found) and abs(float(t90) - 4.64) < 0.05
    # the noisy trace scatters about the truth with about the stated sigma
    trace = load_trace(LIFT_CSV)
    truth = np.interp(trace.t, np.asarray(traj.t), np.asarray(traj.q[:, 0]))
    residual = trace.values["phi"] - truth
    assert 0.5 * 0.02 < np.std(residual) < 1.5 * 0.02


# ---------------------------------------------------------------- paper data files


def test_paper_results_match_model_spec_section_5():
    doc = json.loads((DATA / "paper_results.json").read_text())
    values = {r["id"]: r["value"] for r in doc["results"]}
    assert values == {
        "crawl_x1_6s": 0.33,
        "crawl_x2_6s": 0.19,
        "crawl_v1_1s": 0.05,
        "crawl_v2_1s": 0.018,
        "lift_t90_simulation": 0.93,
        "lift_t90_prototype": 4.64,
    }
    for r in doc["results"]:
        assert {"quantity", "unit", "where", "kind"} <= set(r)
        assert r["kind"] in ("paper model", "prototype measurement")
        assert {"section", "figure"} <= set(r["where"])
    kinds = {r["id"]: r["kind"] for r in doc["results"]}
    assert kinds["lift_t90_prototype"] == "prototype measurement"
    assert all(kinds[i] == "paper model" for i in kinds if i.startswith("crawl"))
    assert "inconsistent" in doc["caveat"]


def test_paper_tables_map_to_caterjax_defaults():
    doc = json.loads((DATA / "paper_tables.json").read_text())
    rows = doc["table_1"]["rows"] + doc["table_2"]["rows"]
    assert len(doc["table_1"]["rows"]) == 17 and len(doc["table_2"]["rows"]) == 10
    assert len({r["id"] for r in rows}) == len(rows)
    proto, _ = cj.preset("crawl", "prototype")
    defaults = {**cj.LiftParams().as_dict(), **cj.CrawlParams().as_dict()}
    for r in rows:
        assert {"name", "caterjax_name", "value", "unit", "source"} <= set(r)
        assert r["source"] in ("Table 1", "Table 2")
        names = r["caterjax_name"]
        names = [] if names is None else [names] if isinstance(names, str) else names
        for name in names:
            assert name in defaults, name
            expected = proto.delta_E if name == "delta_E" else defaults[name]
            assert math.isclose(r["value"], float(expected), rel_tol=1e-12), (name, r)
    table2 = {r["name"]: r for r in doc["table_2"]["rows"]}
    assert table2["k1"]["caterjax_name"] == "k_C_cold"
    assert table2["k2"]["caterjax_name"] == "k_E_cold"
    assert table2["mu_1"]["caterjax_name"] == "mu_off"
    assert table2["mu_2"]["caterjax_name"] == "mu_on"
    assert table2["b_rolling"]["unit"] == "N m s/rad"
    assert table2["b_rolling"]["paper_unit"] == "Ns/m"


def test_columns_given_as_one_name_is_refused_not_read_letter_by_letter():
    """Found 2026-12-24 (an API pass): load_trace(path, columns="x1") took the letters
    as names ("required column 'x' is not a trace column name (did you mean 'x9'?)")."""
    with pytest.raises(
        cj.InputError, match=r"^columns = 'x1' is not allowed: a list of column names"
    ):
        cj.load_trace(CRAWL_CSV, columns="x1")
    assert list(cj.load_trace(CRAWL_CSV, columns=["x1"]).values) == ["x1", "x2"]


@pytest.mark.parametrize(
    ("path", "columns", "message"),
    [
        (CRAWL_CSV, 5, "columns = 5 is not allowed: a list of column names, or None"),
        (None, None, "path = None is not allowed: a trace file's path"),
        ("", None, "path = '' is not allowed: a trace file's path"),
    ],
)
def test_a_path_or_columns_of_the_wrong_type_is_one_message(path, columns, message):
    """Found 2026-12-25 (an API pass): columns = 5 was a TypeError ("'int' object is
    not iterable"), a path of None "None: trace file does not exist", and "" ": is
    not a file"."""
    with pytest.raises(cj.InputError, match="^" + re.escape(message)):
        cj.load_trace(path, columns=columns)


def test_a_path_given_as_bytes_is_read():
    """A path of bytes (os.fsencode's) was str()-ed to "b'...'", which "does not
    exist" (until 2026-12-25)."""
    trace = cj.load_trace(str(CRAWL_CSV).encode())
    assert trace.path == str(CRAWL_CSV) and list(trace.values) == ["x1", "x2"]
