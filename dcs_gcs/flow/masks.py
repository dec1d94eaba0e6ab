"""The masked (invalid) cells of a gridded flow as rectangles in domain units.

A cell is the pixel ``[x - dx/2, x + dx/2] x [y - dy/2, y + dy/2]`` around an invalid grid
node (NaN data: land, missing values); runs of them along rows are merged into as few
rectangles as a row-run sweep finds. The planner keeps paths out of them
(:mod:`dcs_gcs.trajectory.regions`) and the geofence turns them into land polygons
(:mod:`dcs_gcs.mission.fence`): one definition for both.
"""

from __future__ import annotations

import numpy as np

from dcs_gcs.flow.base import FlowField


def masked_boxes(flow: FlowField) -> np.ndarray:
    """Rectangles ``(K, 4)`` covering the invalid cells of a gridded flow (none otherwise)."""
    valid = getattr(flow, "valid", None)
    if valid is None or valid.all():
        return np.zeros((0, 4))
    x, y = np.asarray(flow.x, dtype=float), np.asarray(flow.y, dtype=float)
    ex = np.concatenate([[x[0]], (x[1:] + x[:-1]) / 2, [x[-1]]])
    ey = np.concatenate([[y[0]], (y[1:] + y[:-1]) / 2, [y[-1]]])
    boxes: list[list[float]] = []
    open_runs: dict[tuple[int, int], int] = {}  # (ix0, ix1) -> index into boxes
    for iy in range(valid.shape[0]):
        runs, ix = [], 0
        row = ~valid[iy]
        while ix < row.size:
            if row[ix]:
                start = ix
                while ix < row.size and row[ix]:
                    ix += 1
                runs.append((start, ix))
            else:
                ix += 1
        still_open = {}
        for run in runs:
            if run in open_runs:
                k = open_runs[run]
                boxes[k][3] = ey[iy + 1]
            else:
                k = len(boxes)
                boxes.append([ex[run[0]], ex[run[1]], ey[iy], ey[iy + 1]])
            still_open[run] = k
        open_runs = still_open
    return np.asarray(boxes, dtype=float).reshape(-1, 4)
