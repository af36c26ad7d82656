"""caterjax.io.files: the JSON layout, non-finite values, atomic writes and staged
outputs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from caterjax.io.files import atomic_path, dumps, staged, write_json


def test_write_json_round_trips_and_writes_non_finite_as_null(tmp_path):
    obj = {
        "params": {"k": 1.5, "mu": np.float32(0.25)},
        "residuals": [{"label": "x1", "data": np.array([1.0, np.nan, 3.0])}],
        "grid": [[1, 2], [3]],
        "empty": {"list": [], "dict": {}},
        "flags": (True, None, np.inf),
    }
    write_json(tmp_path / "r.json", obj)
    back = json.loads((tmp_path / "r.json").read_text())
    assert back == {
        "params": {"k": 1.5, "mu": 0.25},
        "residuals": [{"label": "x1", "data": [1.0, None, 3.0]}],
        "grid": [[1, 2], [3]],
        "empty": {"list": [], "dict": {}},
        "flags": [True, None, None],
    }


def test_a_list_of_numbers_takes_one_line_whatever_its_length():
    """A fit's result.json holds five arrays per trace column; one line per sample made
    a 1,000,000-row trace's file 130 MB and a 300-row one 1,500 lines per column."""
    text = dumps({"a": {"data": list(range(1000))}, "b": [{"c": 1}, {"c": 2}]})
    lines = text.splitlines()
    assert lines[:3] == [
        "{",
        '  "a": {',
        '    "data": [' + ", ".join(map(str, range(1000))) + "]",
    ]
    assert len(lines) == 13
    assert json.loads(text)["b"] == [{"c": 1}, {"c": 2}]


def test_arrays_read_back_bit_for_bit(tmp_path):
    """result.json's residual arrays are written by json's list writer, once per
    distinct array: every float reads back as the same double (repr precision), -0.0,
    subnormals and the largest double too, non-finite ones as null; a constant array
    keeps its zero's sign."""
    rng = np.random.default_rng(0)
    x = rng.normal(0, 1, 5000) * 10.0 ** rng.integers(-320, 308, 5000)
    x[:6] = [0.0, -0.0, 5e-324, -1.7976931348623157e308, 0.1, 1 / 3]
    times = np.linspace(0, 6, 1000)
    with_nan = np.array([1.5, np.nan, -np.inf, 2.5])
    doc = {
        "residuals": [
            {"data": x, "times": times, "sigma": np.full(1000, 0.001)},
            {"data": x[::-1], "times": times.copy(), "sigma": np.full(1000, -0.0)},
        ],
        "missing": with_nan,
        "ints": np.arange(5),
        "flags": np.array([True, False]),
        "matrix": np.eye(2) * 0.3,
        "single": np.array([7.25]),
        "zeros": np.array([0.0, 0.0, -0.0]),  # equal, not the same
        "float32": np.array([0.1], dtype=np.float32),
    }
    write_json(tmp_path / "r.json", doc)
    back = json.loads((tmp_path / "r.json").read_text())
    for i, row in enumerate(doc["residuals"]):
        for key, array in row.items():
            read = np.array(back["residuals"][i][key], dtype=float)
            assert read.tobytes() == array.tobytes(), key
    assert back["missing"] == [1.5, None, None, 2.5]
    assert back["ints"] == [0, 1, 2, 3, 4] and back["flags"] == [True, False]
    assert back["matrix"] == [[0.3, 0.0], [0.0, 0.3]]
    assert back["single"] == [7.25] and back["float32"] == [float(np.float32(0.1))]
    assert np.signbit(back["zeros"]).tolist() == [False, False, True]
    # the text is json.dumps's, one line per array
    text = (tmp_path / "r.json").read_text()
    assert f'"data": {json.dumps(x.tolist())}' in text
    assert '"sigma": [' + ", ".join(["-0.0"] * 1000) + "]" in text


def test_a_failed_write_leaves_the_old_file(tmp_path):
    path = tmp_path / "out.json"
    write_json(path, {"old": 1})
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert json.loads(path.read_text()) == {"old": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_staged_removes_the_outputs_this_run_did_not_write_and_nothing_else(tmp_path):
    for name in ("result.json", "posterior.png", "notes.txt"):
        (tmp_path / name).write_text("earlier run")
    outputs = ("result.json", "fit.png", "posterior.png")
    with staged(tmp_path, outputs) as stage:
        (stage / "result.json").write_text("new")
        (stage / "fit.png").write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "fit.png", "notes.txt", "result.json"
    ]  # fmt: skip
    assert (tmp_path / "result.json").read_text() == "new"


def test_a_failed_staged_run_removes_nothing(tmp_path):
    (tmp_path / "posterior.png").write_text("earlier run")
    with pytest.raises(RuntimeError), staged(tmp_path, ("posterior.png",)) as stage:
        (stage / "result.json").write_text("new")
        raise RuntimeError("interrupted")
    assert [p.name for p in tmp_path.iterdir()] == ["posterior.png"]
