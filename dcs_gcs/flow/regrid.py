"""Scattered data points (a curvilinear or lon/lat grid seen in a map plane) onto a
rectilinear grid, by linear interpolation on a Delaunay triangulation (scipy).

The weights are found once (:meth:`Regridder.fit`) and applied to any number of snapshots
as one sparse matrix product, eagerly or blockwise on a dask array (:meth:`apply`). A target
node is valid only inside a triangle whose edges are no longer than ``max_edge`` (so that
no value is interpolated across a gap in the data, such as a headland between two bays);
NaN at any of a triangle's corners (land, missing data) makes the nodes inside it NaN.
"""

from __future__ import annotations

import numpy as np


class Regridder:
    """Linear interpolation from points ``(N, 2)`` to the nodes of axes ``x`` (nx,), ``y`` (ny,).

    Attributes (after :meth:`fit`)
    ------------------------------
    weights_ : scipy sparse ``(ny * nx, N)``, rows of the target nodes in row-major order.
    inside_ : ``(ny, nx)`` bool, target nodes inside a short-edged triangle.
    """

    def __init__(self, x: np.ndarray, y: np.ndarray, max_edge: float):
        self.x = np.asarray(x, dtype=float)
        self.y = np.asarray(y, dtype=float)
        self.max_edge = float(max_edge)

    def fit(self, points: np.ndarray) -> Regridder:
        """Triangulate the source ``points`` (N, 2) and find each target node's weights."""
        from scipy.sparse import csr_matrix
        from scipy.spatial import Delaunay

        points = np.asarray(points, dtype=float)
        tri = Delaunay(points)
        xx, yy = np.meshgrid(self.x, self.y)
        nodes = np.column_stack([xx.ravel(), yy.ravel()])
        simplex = tri.find_simplex(nodes)
        found = simplex >= 0
        corners = tri.simplices[np.where(found, simplex, 0)]  # (M, 3)
        # barycentric coordinates from the triangulation's affine transforms
        T = tri.transform[np.where(found, simplex, 0)]  # (M, 3, 2)
        b = np.einsum("mij,mj->mi", T[:, :2], nodes - T[:, 2])
        bary = np.column_stack([b, 1.0 - b.sum(axis=1)])
        p = points[corners]  # (M, 3, 2)
        edges = np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2).max(axis=1)
        ok = found & (edges <= self.max_edge)
        rows = np.repeat(np.flatnonzero(ok), 3)
        cols = corners[ok].ravel()
        vals = np.clip(bary[ok], 0.0, 1.0).ravel()
        weights = csr_matrix((vals, (rows, cols)), shape=(nodes.shape[0], points.shape[0]))
        weights.eliminate_zeros()  # a zero weight must not carry a corner's NaN
        self.weights_ = weights
        self.inside_ = ok.reshape(self.y.size, self.x.size)
        return self

    def apply(self, values):
        """Source values ``(T, N)`` (numpy or dask) -> target grids ``(T, ny, nx)``; nodes
        outside the triangulation are NaN."""
        shape = (self.y.size, self.x.size)
        outside = ~self.inside_.ravel()
        W = self.weights_

        def block(chunk: np.ndarray) -> np.ndarray:
            out = np.asarray(W @ np.asarray(chunk, dtype=float).T).T
            out[:, outside] = np.nan
            return out.reshape(chunk.shape[0], *shape)

        if hasattr(values, "map_blocks"):  # a dask array: one block per time chunk
            values = values.rechunk({1: -1})
            return values.map_blocks(
                block,
                dtype=float,
                drop_axis=1,
                new_axis=[1, 2],
                chunks=(values.chunks[0], (shape[0],), (shape[1],)),
            )
        return block(values)
