"""Keep-out masks over candidate locations."""

import numpy as np
import pytest

from dcs_gcs.errors import DcsError
from dcs_gcs.sensing import allowed_candidates

POINTS = np.array([[0.0, 0.0], [0.5, 0.5], [1.0, 1.0], [1.5, 0.2]])


def test_none_and_empty_allow_everything():
    assert allowed_candidates(POINTS).all()
    assert allowed_candidates(POINTS, []).all()


def test_rectangles_are_closed():
    allowed = allowed_candidates(POINTS, [[0.0, 0.5, 0.0, 0.5], [1.4, 1.6, 0.1, 0.3]])
    np.testing.assert_array_equal(allowed, [False, False, True, False])


def test_boolean_mask_marks_kept_out():
    np.testing.assert_array_equal(
        allowed_candidates(POINTS, np.array([True, False, False, True])),
        [False, True, True, False],
    )


@pytest.mark.parametrize(
    ("keep_out", "message"),
    [
        (np.array([True, False]), r"shape \(2,\), expected \(4,\)"),
        ([[0, 1, 0]], "must be \\[xmin, xmax, ymin, ymax\\] each"),
        ([[1, 0, 0, 1]], "rectangle 0 must be"),
        ([[0, 1, 0, float("nan")]], "rectangle 0 must be"),
        ([["a", 1, 0, 1]], "must be numbers"),
    ],
)
def test_bad_masks(keep_out, message):
    with pytest.raises(DcsError, match=message):
        allowed_candidates(POINTS, keep_out)
