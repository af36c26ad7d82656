"""caterjax.io.files: the JSON layout, non-finite values and atomic writes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from caterjax.io.files import atomic_path, dumps, write_json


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


def test_a_failed_write_leaves_the_old_file(tmp_path):
    path = tmp_path / "out.json"
    write_json(path, {"old": 1})
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert json.loads(path.read_text()) == {"old": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]
