"""Strict JSON: what the readers refuse, what the writers never emit (property-based)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dcs_gcs import jsonfile
from dcs_gcs.errors import DcsError, SpecError

#: Any JSON-like value, NaN and infinities included.
VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=4)
    ),
    max_leaves=10,
)


@given(st.text(max_size=200))
def test_any_text_is_a_value_or_a_named_error(text):
    try:
        value = jsonfile.loads(text, "f.json", SpecError)
    except SpecError as exc:
        assert str(exc).startswith("f.json: not valid JSON (") and "\n" not in str(exc)
        return
    assert jsonfile.depth(value) <= jsonfile.MAX_DEPTH


@given(VALUES)
def test_what_is_written_is_strict_json_with_null_for_non_finite(value):
    text = jsonfile.dumps(value)

    def refuse(name):
        raise AssertionError(f"{name} written")

    back = json.loads(text, parse_constant=refuse)
    flat = [back]
    while flat:
        node = flat.pop()
        if isinstance(node, dict):
            flat += node.values()
        elif isinstance(node, list):
            flat += node
        elif isinstance(node, float):
            assert math.isfinite(node)


def test_numpy_values_and_non_finite_numbers_are_plain():
    data = {"a": np.float64(np.nan), "b": np.arange(3), "c": (np.int64(2), float("inf")), 1: 2.0}
    assert jsonfile.plain(data) == {"a": None, "b": [0, 1, 2], "c": [2, None], "1": 2.0}


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ('{"a": 1, "a": 2}', "the key 'a' appears twice in one object"),
        ("[" * 5000 + "]" * 5000, f"nested deeper than {jsonfile.MAX_DEPTH} levels"),
        ("[" * 40 + "]" * 40, f"nested deeper than {jsonfile.MAX_DEPTH} levels"),
        ("1" * 5000, "not valid JSON (Exceeds the limit"),
        ('{"a": }', "Expecting value: line 1 column 7"),
    ],
)
def test_refused(text, fragment):
    with pytest.raises(DcsError) as info:
        jsonfile.loads(text, "f.json")
    assert str(info.value).startswith("f.json: ") and fragment in str(info.value)


def test_non_finite_numbers_parse_for_the_reader_that_knows_the_key():
    value = jsonfile.loads('{"a": NaN, "b": -Infinity, "c": 1e999}', "f.json")
    assert math.isnan(value["a"]) and value["b"] == -math.inf and value["c"] == math.inf


def test_read_names_the_file(tmp_path):
    path = tmp_path / "x.json"
    with pytest.raises(DcsError, match=r"x\.json: no such file"):
        jsonfile.read(path)
    path.write_bytes(b'{"a": "\xff"}')
    with pytest.raises(DcsError, match=r"x.json: not UTF-8 text \(byte 7\)"):
        jsonfile.read(path)
    path.write_text("[1]" + " " * 100)
    with pytest.raises(DcsError, match="larger than 0 MiB"):
        jsonfile.read(path, max_bytes=10)
    assert jsonfile.read(path) == [1]
