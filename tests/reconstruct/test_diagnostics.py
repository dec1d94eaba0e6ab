"""Warnings as data: the conditions that make them, and their figures."""

import json

import numpy as np

from dcs_gcs.reconstruct.diagnostics import (
    ModelWarning,
    cycles_warning,
    error_warnings,
    floor_warning,
    outside_warning,
)


def test_cycles():
    record = (0.0, 15.0)
    w = cycles_warning(np.array([2 * np.pi / 10, 2 * np.pi / 5]), record)
    assert w.code == "few-cycles" and w.data["period"] == 10.0
    assert w.data["cycles"] == 1.5
    assert cycles_warning(np.array([2 * np.pi / 5]), record) is None  # three cycles
    assert cycles_warning(np.zeros(0), record) is None


def test_floor_and_outside():
    assert floor_warning(0.02, 0.01, "reference record").code == "floor-dominates"
    assert floor_warning(0.01, 0.02, "reference record") is None
    t = np.array([1.0, 5.0, 21.0, np.nan])
    w = outside_warning(t, (0.0, 20.0))
    assert w.data == {"outside": 1, "samples": 3, "record": [0.0, 20.0]}
    assert outside_warning(np.array([0.0, 20.0]), (0.0, 20.0)) is None


def test_error_warnings_and_json():
    parts = {
        "record": {"floor": 0.1, "estimation": 0.05, "total": 0.11, "span": [0, 20]},
        "window": {"floor": 0.01, "estimation": 0.05, "total": 0.05, "span": [0, 5]},
    }
    ws = error_warnings(parts, np.array([0.0, 25.0]), (0.0, 20.0))
    assert [w.code for w in ws] == ["floor-dominates", "outside-record"]
    assert "reference record" in ws[0].message
    back = json.loads(json.dumps([w.to_dict() for w in ws]))
    assert back[1]["data"]["outside"] == 1
    assert str(ModelWarning("x", "m")) == "warning: m"
