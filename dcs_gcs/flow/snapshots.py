"""Snapshot matrices: a flow sampled on its grid, the input of POD and sensing."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from dcs_gcs.flow.base import FlowField, Grid

#: Most snapshots (columns) of one block of :meth:`Snapshots.column_blocks`, and its most
#: bytes (float64; fewer snapshots a block on a large grid, so that what is computed from a
#: block, a few times its size, stays small).
BLOCK = 256
BLOCK_BYTES = 32 << 20


@dataclass(frozen=True)
class Snapshots:
    """A flow sampled on a grid.

    ``u``, ``v`` are shaped ``(T, ny, nx)`` (NaN at invalid cells); ``valid`` is ``(ny, nx)``.
    The *candidate locations* are the valid cells, in row-major (y, x) order: ``points``
    ``(n, 2)`` holds their ``(x, y)``, ``cells`` their flat index ``iy * nx + ix``.

    The snapshot matrix (:meth:`matrix`) is ``(2n, T)``: row ``i`` is u at location ``i``
    and row ``n + i`` is v at location ``i``, so a location owns rows ``i`` and ``n + i``.

    ``u`` and ``v`` are dask arrays when the flow was loaded lazily (:attr:`lazy`): then
    :meth:`lazy_matrix` hands out the same matrix as a dask array without reading it,
    for blockwise algorithms; :meth:`matrix` reads it all into memory. What reads only a
    part, for either kind: :meth:`column_blocks` (the matrix a block of snapshots at a time,
    one pass), :meth:`columns` and :meth:`frames` (a few snapshots), :meth:`matrix_rows`
    (a few rows over every snapshot, one pass).
    """

    x: np.ndarray
    y: np.ndarray
    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    valid: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape ``(ny, nx)``."""
        return self.y.size, self.x.size

    @cached_property
    def cells(self) -> np.ndarray:
        return np.flatnonzero(self.valid.ravel())

    @cached_property
    def points(self) -> np.ndarray:
        xx, yy = np.meshgrid(self.x, self.y)
        return np.column_stack([xx.ravel()[self.cells], yy.ravel()[self.cells]])

    @property
    def n_locations(self) -> int:
        return int(self.cells.size)

    @property
    def n_snapshots(self) -> int:
        return int(self.t.size)

    def matrix(self, copy: bool = True) -> np.ndarray:
        """The ``(2n, T)`` snapshot matrix, u rows then v rows.

        Built once and cached; ``copy=False`` returns the cached array read-only (for
        callers that only read it, such as POD and sensing), ``copy=True`` a fresh copy.
        """
        cached = self.__dict__.get("_matrix")
        if cached is None:
            T, n = self.t.size, self.n_locations
            cached = np.empty((2 * n, T))
            cached[:n] = self.u.reshape(T, -1)[:, self.cells].T
            cached[n:] = self.v.reshape(T, -1)[:, self.cells].T
            cached.flags.writeable = False
            object.__setattr__(self, "_matrix", cached)
        return cached.copy() if copy else cached

    @property
    def lazy(self) -> bool:
        """True when ``u``, ``v`` are dask arrays (nothing read yet)."""
        return is_lazy(self.u)

    def lazy_matrix(self, snapshots_per_chunk: int | None = None):
        """The ``(2n, T)`` snapshot matrix as a dask array, u rows then v rows, not read.

        Its column chunks are the time chunks of ``u`` (a lazily loaded file's: a few tens
        of MB each), or ``snapshots_per_chunk`` snapshots (numpy data is wrapped, not
        copied); each row block is whole (all ``n`` locations of u, then of v).
        """
        import dask.array as da

        T = self.t.size
        parts = []
        for comp in (self.u, self.v):
            if not hasattr(comp, "dask"):
                comp = da.from_array(comp, chunks=(snapshots_per_chunk or T, -1, -1))
            elif snapshots_per_chunk:
                comp = comp.rechunk((snapshots_per_chunk, -1, -1))
            else:
                comp = comp.rechunk({1: -1, 2: -1})
            parts.append(comp.reshape(T, -1)[:, self.cells].T)
        return da.concatenate(parts, axis=0)

    def column_blocks(self, size: int = BLOCK) -> Iterator[tuple[slice, np.ndarray]]:
        """The snapshot matrix a block of columns at a time, in time order: ``(columns,
        block)``, ``block`` ``(2n, t)`` of at most ``size`` snapshots and
        :data:`BLOCK_BYTES`, read-only.

        In memory: views of :meth:`matrix`. Lazy: one time chunk of :meth:`lazy_matrix` is
        read at a time (and cut into blocks): one pass over the data that never holds more
        than a chunk.
        """
        T = self.n_snapshots
        size = max(1, min(size, BLOCK_BYTES // (16 * max(self.n_locations, 1))))
        if not self.lazy:
            X = self.matrix(copy=False)
            for start in range(0, T, size):
                cols = slice(start, min(start + size, T))
                yield cols, X[:, cols]
            return
        X = self.lazy_matrix()
        start = 0
        for width in X.chunks[1]:
            chunk = np.asarray(X[:, start : start + width].compute(), dtype=float)
            chunk.flags.writeable = False
            for first in range(0, width, size):
                last = min(first + size, width)
                yield slice(start + first, start + last), chunk[:, first:last]
            start += width

    def frames(self, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``u, v`` ``(K, ny, nx)`` of the snapshots ``indices`` ``(K,)``, in memory (a lazy
        flow reads those only)."""
        indices = np.asarray(indices, dtype=int).ravel()
        if not self.lazy:
            return np.asarray(self.u[indices], dtype=float), np.asarray(
                self.v[indices], dtype=float
            )
        import dask

        u, v = dask.compute(self.u[indices], self.v[indices])
        return np.asarray(u, dtype=float), np.asarray(v, dtype=float)

    def columns(self, indices: np.ndarray) -> np.ndarray:
        """Matrix columns ``(2n, K)`` of the snapshots ``indices`` ``(K,)`` (a lazy flow
        reads those snapshots only)."""
        u, v = self.frames(indices)
        K = u.shape[0]
        return np.concatenate([c.reshape(K, -1)[:, self.cells].T for c in (u, v)])

    def matrix_rows(self, rows: np.ndarray) -> np.ndarray:
        """Matrix rows ``(len(rows), T)`` over every snapshot (a lazy flow: one blockwise pass
        that keeps only those rows)."""
        rows = np.asarray(rows, dtype=int).ravel()
        if not self.lazy:
            return self.matrix(copy=False)[rows]
        return np.asarray(self.lazy_matrix()[rows].compute(), dtype=float)

    def rows(self, locations: np.ndarray) -> np.ndarray:
        """Matrix rows ``(2m,)`` of candidate ``locations`` ``(m,)``: their u rows, then v rows."""
        locations = np.asarray(locations, dtype=int)
        return np.concatenate([locations, self.n_locations + locations])

    def to_grid(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Stacked rows ``(2n, ...)`` back to grids ``u, v`` of ``(..., ny, nx)``, NaN off-grid."""
        rows = np.asarray(rows)
        n = self.n_locations
        tail = rows.shape[1:]
        out = []
        for part in (rows[:n], rows[n:]):
            full = np.full((self.valid.size, *tail), np.nan)
            full[self.cells] = part
            out.append(np.moveaxis(full, 0, -1).reshape(*tail, *self.shape))
        return out[0], out[1]


def is_lazy(array: Any) -> bool:
    """Whether ``array`` is a dask array (or another lazy collection), without importing
    dask."""
    return hasattr(array, "dask") and hasattr(array, "compute")


def sample(flow: FlowField, grid: Grid | None = None) -> Snapshots:
    """Sample ``flow`` on ``grid`` (default: the flow's own grid).

    A gridded flow sampled on its own grid keeps its data and validity mask exactly; on
    another grid a point is valid where it is interpolated from valid cells only.
    """
    native = flow.grid()
    grid = grid or native
    data_u = getattr(flow, "u", None)
    if data_u is not None and grid.x is native.x and grid.y is native.y and grid.t is native.t:
        return Snapshots(grid.x, grid.y, grid.t, flow.u, flow.v, flow.valid)
    shape = (grid.t.size, grid.y.size, grid.x.size)
    u, v = flow.velocity(grid.x[None, None, :], grid.y[None, :, None], grid.t[:, None, None])
    u = np.broadcast_to(u, shape).astype(float)
    v = np.broadcast_to(v, shape).astype(float)
    valid_at = getattr(flow, "valid_at", None)
    if valid_at is None:
        valid = np.ones((grid.y.size, grid.x.size), dtype=bool)
    else:
        valid = valid_at(grid.x[None, :], grid.y[:, None])
        u = np.where(valid, u, np.nan)
        v = np.where(valid, v, np.nan)
    return Snapshots(grid.x, grid.y, grid.t, u, v, valid)
