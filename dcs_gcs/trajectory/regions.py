"""Where the vehicle may go: the domain box minus keep-out rectangles and masked cells.

A keep-out box is ``[xmin, xmax, ymin, ymax]``. Masked cells of a gridded flow (NaN data:
land, missing values) are the pixels ``[x - dx/2, x + dx/2] x [y - dy/2, y + dy/2]`` around
each invalid grid node, merged into as few rectangles as a row-run sweep finds.

*Clearance* of a point from a box is its signed distance to it: outside, the Euclidean
distance to the box; inside, minus the depth ``min(x - xmin, xmax - x, y - ymin, ymax - y)``. The
NLP bounds the *axis clearance* ``max(xmin - x, x - xmax, ymin - y, y - ymax)`` (the distance
along the best axis, which equals the clearance except off a corner, where it is smaller)
from below by the smooth ``(logsumexp(k d) - log 4) / k``: a point the NLP deems ``c`` clear
of a box is at least ``c`` from it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from dcs_gcs.flow import masked_boxes

__all__ = [
    "SHARPNESS",
    "clearance",
    "grown",
    "masked_boxes",
    "sealed_to_edges",
    "smooth_clearance",
]

#: Sharpness of the smooth clearance, per unit of the domain's larger side.
SHARPNESS = 400.0


def sealed_to_edges(boxes: np.ndarray, bounds, tol: float = 1e-9) -> np.ndarray:
    """Boxes that reach the domain's edge extended well beyond it, so that no path runs in
    the zero-width gap between such a box and the edge (the domain constraint holds only to
    the solver's tolerance: a path along ``y = ymin`` under a box from ``ymin`` up would
    otherwise count as clear of it while the vehicle flies inside it)."""
    out = np.array(boxes, dtype=float).reshape(-1, 4)
    if not len(out):
        return out
    pad = max(bounds.width, bounds.height)
    eps = tol * pad
    out[out[:, 0] <= bounds.xmin + eps, 0] = bounds.xmin - pad
    out[out[:, 1] >= bounds.xmax - eps, 1] = bounds.xmax + pad
    out[out[:, 2] <= bounds.ymin + eps, 2] = bounds.ymin - pad
    out[out[:, 3] >= bounds.ymax - eps, 3] = bounds.ymax + pad
    return out


def clearance(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Clearance ``(...,)`` of points ``(..., 2)`` from the nearest box: the distance to it
    (negative inside, see the module doc; +inf with no boxes)."""
    points = np.asarray(points, dtype=float)
    if len(boxes) == 0:
        return np.full(points.shape[:-1], np.inf)
    x, y = points[..., 0, None], points[..., 1, None]
    b = np.asarray(boxes, dtype=float).reshape(-1, 4)
    dx = np.maximum(b[:, 0] - x, x - b[:, 1])  # > 0: beside the box
    dy = np.maximum(b[:, 2] - y, y - b[:, 3])
    outside = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0))
    return np.where((dx < 0) & (dy < 0), np.maximum(dx, dy), outside).min(axis=-1)


def grown(boxes: np.ndarray, margin: float) -> np.ndarray:
    """Boxes ``(K, 4)`` grown by ``margin`` on every side (the points closer than ``margin``
    to a box, and its corners' squares)."""
    out = np.array(boxes, dtype=float).reshape(-1, 4)
    return out + margin * np.array([-1.0, 1.0, -1.0, 1.0])


def smooth_clearance(x, y, box, sharpness: float):
    """CasADi lower bound of the clearance of ``(x, y)`` from one box (see module doc)."""
    d = ca.vertcat(box[0] - x, x - box[1], box[2] - y, y - box[3])
    return (ca.logsumexp(sharpness * d) - np.log(4.0)) / sharpness
