"""Candidate masks: which candidate locations a waypoint may take."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dcs_gcs.errors import DcsError

#: A keep-out mask: ``(n,)`` booleans over the candidates (True = kept out) or rectangles
#: ``[xmin, xmax, ymin, ymax]`` in domain units (a candidate on the edge is kept out).
KeepOut = np.ndarray | Sequence[Sequence[float]] | None


def allowed_candidates(points: np.ndarray, keep_out: KeepOut = None) -> np.ndarray:
    """``(n,)`` booleans, True where a waypoint may go.

    Parameters
    ----------
    points
        ``(n, 2)`` candidate locations ``(x, y)``.
    keep_out
        ``None`` (everything allowed), an ``(n,)`` boolean array (True = kept out) or a
        list of rectangles ``[xmin, xmax, ymin, ymax]`` (as ``MissionSpec.planner.keep_out``).
    """
    points = np.asarray(points, dtype=float)
    n = points.shape[0]
    if keep_out is None:
        return np.ones(n, dtype=bool)
    arr = np.asarray(keep_out)
    if arr.dtype == bool:
        if arr.shape != (n,):
            raise DcsError(f"keep-out mask has shape {arr.shape}, expected ({n},) over candidates")
        return ~arr
    if arr.size == 0:
        return np.ones(n, dtype=bool)
    try:
        boxes = np.asarray(arr, dtype=float)
    except (TypeError, ValueError):
        raise DcsError(f"keep-out rectangles must be numbers, got {keep_out!r}") from None
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise DcsError(
            f"keep-out rectangles must be [xmin, xmax, ymin, ymax] each, got shape {boxes.shape}"
        )
    for i, (x0, x1, y0, y1) in enumerate(boxes):
        if not (np.isfinite([x0, x1, y0, y1]).all() and x0 < x1 and y0 < y1):
            raise DcsError(
                f"keep-out rectangle {i} must be [xmin, xmax, ymin, ymax] with min < max, "
                f"got {boxes[i].tolist()}"
            )
    x, y = points[:, :1], points[:, 1:]
    inside = (
        (x >= boxes[:, 0]) & (x <= boxes[:, 1]) & (y >= boxes[:, 2]) & (y <= boxes[:, 3])
    ).any(axis=1)
    return ~inside
