"""Where the vehicle may go: the domain box minus keep-out rectangles and masked cells.

A keep-out box is ``[xmin, xmax, ymin, ymax]``. Masked cells of a gridded flow (NaN data:
land, missing values) are the pixels ``[x - dx/2, x + dx/2] x [y - dy/2, y + dy/2]`` around
each invalid grid node, merged into as few rectangles as a row-run sweep finds.

*Clearance* of a point from a box is ``max(xmin - x, x - xmax, ymin - y, y - ymax)``: positive
outside the box (the distance to it along the best axis), negative inside. The NLP uses the
smooth lower bound ``(logsumexp(k d) - log 4) / k`` of it, which never exceeds the true
clearance, so a point the NLP deems clear is clear.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from dcs_gcs.flow import masked_boxes

__all__ = ["SHARPNESS", "clearance", "masked_boxes", "sealed_to_edges", "smooth_clearance"]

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
    """Clearance ``(...,)`` of points ``(..., 2)`` from the nearest box (+inf with no boxes)."""
    points = np.asarray(points, dtype=float)
    if len(boxes) == 0:
        return np.full(points.shape[:-1], np.inf)
    x, y = points[..., 0, None], points[..., 1, None]
    b = np.asarray(boxes, dtype=float)
    d = np.maximum.reduce([b[:, 0] - x, x - b[:, 1], b[:, 2] - y, y - b[:, 3]])
    return d.min(axis=-1)


def smooth_clearance(x, y, box, sharpness: float):
    """CasADi lower bound of the clearance of ``(x, y)`` from one box (see module doc)."""
    d = ca.vertcat(box[0] - x, x - box[1], box[2] - y, y - box[3])
    return (ca.logsumexp(sharpness * d) - np.log(4.0)) / sharpness
