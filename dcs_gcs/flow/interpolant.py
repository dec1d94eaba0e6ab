"""The interpolant of gridded flow data: cubic in space and in time, C2 in space, C1 in time.

One interpolant serves every consumer of a :class:`~dcs_gcs.flow.GriddedFlow`: the
trajectory NLP (values and exact first and second derivatives), the planner's dense
feasibility check, the energy ``F``, the ordering search and the SITL vehicle. What the plan
reports is therefore what the vehicle meets.

- **Space**: each snapshot is the not-a-knot cubic interpolating spline in ``y`` and ``x``
  (degree ``min(3, n - 1)``, the knots of :func:`scipy.interpolate.make_interp_spline`,
  one sparse LU per axis for every snapshot): C2, through every data value, exact for
  fields that are cubic along each axis.
- **Time**: between snapshots ``i`` and ``i + 1`` the cubic Hermite interpolant of the two,
  with slopes from the three-point formula (exact for quadratics; one-sided at the record's
  ends): C1, through every snapshot, and local, so it needs the four snapshots around a time
  only. A lazily loaded flow (larger than memory) reads those and gets the very same
  values as the flow in memory.
- **Land and missing cells** (invalid cells) are not read as zero: before fitting, their
  values are the harmonic extension of the valid cells of the same snapshot (the solution
  of the discrete Laplace equation on the invalid cells with the valid ones as boundary
  values), so the interpolant near a coast is made of water values only. (The path itself
  is kept out of invalid cells by the planner's masked boxes.)
- **Evaluation**: the basis of each axis and its derivatives at the query points (per-span
  polynomials), contracted with the ``4 x 4 x 4`` coefficients around each point (numpy,
  vectorised in chunks of ``CHUNK`` points). Points outside the data are clamped to it; the
  derivative along a clamped axis is zero.

scipy's ``RegularGridInterpolator`` (trilinear, the previous interpolant) has kinks at every
cell face, which stalled IPOPT and made the NLP's flow differ from the checked one; its
``cubic`` method solves a spline system at every call. A spline in time as well (C2) would
couple every snapshot of a long record and could not be evaluated from the few snapshots a
lazy flow reads.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import sparse
from scipy.interpolate import BSpline, make_interp_spline
from scipy.sparse.linalg import splu

#: Query points evaluated at once (memory: a few kB per point).
CHUNK = 10_000


def fill_invalid(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``values`` ``(..., ny, nx)`` with the cells where ``valid`` ``(ny, nx)`` is False
    replaced by the harmonic extension of the valid cells (per leading index).

    Each invalid cell takes the mean of its 4-neighbours (fewer at the grid's edge), valid
    neighbours fixed: one sparse solve for all leading indices. NaN in valid cells is an
    error of the caller (they are checked by :class:`~dcs_gcs.flow.GriddedFlow`).
    """
    values = np.array(values, dtype=float)
    ny, nx = valid.shape
    holes = np.flatnonzero(~valid.ravel())
    if holes.size == 0:
        return values
    index = np.full(ny * nx, -1)
    index[holes] = np.arange(holes.size)
    flat = values.reshape(-1, ny * nx)
    rows, cols, diag = [], [], np.zeros(holes.size)
    rhs = np.zeros((holes.size, flat.shape[0]))
    iy, ix = np.divmod(holes, nx)
    for dy, dx in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        jy, jx = iy + dy, ix + dx
        inside = (jy >= 0) & (jy < ny) & (jx >= 0) & (jx < nx)
        diag += inside
        k = np.flatnonzero(inside)
        neighbour = jy[k] * nx + jx[k]
        hole = index[neighbour] >= 0
        rows.append(k[hole])
        cols.append(index[neighbour[hole]])
        rhs[k[~hole]] += flat[:, neighbour[~hole]].T
    laplace = sparse.csc_matrix(
        (
            np.concatenate([diag, -np.ones(sum(r.size for r in rows))]),
            (
                np.concatenate([np.arange(holes.size), *rows]),
                np.concatenate([np.arange(holes.size), *cols]),
            ),
        ),
        shape=(holes.size, holes.size),
    )
    flat[:, holes] = splu(laplace).solve(rhs).T
    return flat.reshape(values.shape)


def _basis_values(knots: np.ndarray, k: int, span: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Cox-de Boor: the ``k + 1`` degree-``k`` basis functions ``span - k .. span`` that are
    nonzero on the knot span ``span``, at ``x`` (on that span's closure): ``(P, k + 1)``."""
    table = np.ones((x.size, 1))
    for p in range(1, k + 1):
        out = np.zeros((x.size, p + 1))
        for r in range(p + 1):
            j = span - p + r
            if r > 0:  # N_{j, p-1} (x - t_j) / (t_{j+p} - t_j)
                out[:, r] += table[:, r - 1] * (x - knots[j]) / (knots[j + p] - knots[j])
            if r < p:  # N_{j+1, p-1} (t_{j+p+1} - x) / (t_{j+p+1} - t_{j+1})
                den = knots[j + p + 1] - knots[j + 1]
                out[:, r] += table[:, r] * (knots[j + p + 1] - x) / den
        table = out
    return table


@dataclass(frozen=True)
class _Axis:
    """One axis: its spans and, per span, the ``k + 1`` nonzero basis functions (coefficient
    indices ``first .. first + k``) as polynomials of the local coordinate
    ``u = (x - start) / width`` in ``[0, 1]``."""

    k: int
    starts: np.ndarray  # (spans,)
    widths: np.ndarray  # (spans,)
    first: np.ndarray  # (spans,) index of the first coefficient of each span
    poly: np.ndarray  # (spans, k + 1 powers, k + 1 functions)

    @classmethod
    def spline(cls, knots: np.ndarray, k: int) -> _Axis:
        """The B-spline basis of degree ``k`` on ``knots``."""
        spans = np.arange(k, knots.size - k - 1)
        starts, widths = knots[spans], knots[spans + 1] - knots[spans]
        u = np.linspace(0.0, 1.0, k + 1)
        x = (starts[:, None] + widths[:, None] * u).ravel()
        values = _basis_values(knots, k, np.repeat(spans, k + 1), x)
        vander = np.vander(u, k + 1, increasing=True)  # (points, powers)
        poly = np.linalg.solve(vander, values.reshape(spans.size, k + 1, k + 1))
        return cls(k, starts, widths, spans - k, poly)

    @classmethod
    def hermite(cls, t: np.ndarray) -> _Axis:
        """Local cubic Hermite interpolation through values at ``t`` (``n >= 3``), slopes by
        the three-point formula: on span ``i`` a combination of the values
        ``first .. first + 3`` (three of them when ``n = 3``)."""
        t = np.asarray(t, dtype=float)
        n = t.size
        width = min(4, n)
        slopes = np.zeros((n, n))  # slope_i = slopes[i] @ values
        for i in range(n):
            start = min(max(i - 1, 0), n - 3)  # centred, one-sided at the ends
            near = np.arange(start, start + 3)
            vander = np.vander(t[near] - t[i], 3, increasing=True)
            slopes[i, near] = np.linalg.inv(vander)[1]  # the derivative of the parabola
        h00, h10 = np.array([1.0, 0, -3, 2]), np.array([0.0, 1, -2, 1])
        h01, h11 = np.array([0.0, 0, 3, -2]), np.array([0.0, 0, -1, 1])
        spans = n - 1
        first = np.clip(np.arange(spans) - 1, 0, n - width)
        poly = np.zeros((spans, 4, width))
        for i in range(spans):
            h = t[i + 1] - t[i]
            cols = first[i] + np.arange(width)
            weights = np.outer(h10, h * slopes[i, cols]) + np.outer(h11, h * slopes[i + 1, cols])
            weights[:, i - first[i]] += h00
            weights[:, i + 1 - first[i]] += h01
            poly[i] = weights
        return cls(width - 1, t[:-1], np.diff(t), first, poly)

    def support(self, x: np.ndarray) -> np.ndarray:
        """Span index ``(P,)`` of each ``x`` (clamped to the axis)."""
        return np.clip(np.searchsorted(self.starts, x, side="right") - 1, 0, self.starts.size - 1)

    def __call__(self, x: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
        """First coefficient index ``(P,)`` of the nonzero functions at ``x`` and their
        derivatives of order ``0 .. order``: ``(P, order + 1, k + 1)``."""
        j = self.support(x)
        w = self.widths[j][:, None]
        u = ((x - self.starts[j]) / w[:, 0])[:, None]
        degree = self.poly.shape[1] - 1
        powers = np.zeros((x.size, order + 1, degree + 1))
        powers[:, 0] = u ** np.arange(degree + 1)
        for d in range(1, order + 1):  # d/dx of u^e is e u^(e - 1) / w
            powers[:, d, 1:] = powers[:, d - 1, :-1] * np.arange(1, degree + 1) / w
        return self.first[j], powers @ self.poly[j]


@dataclass(frozen=True)
class GridSpline:
    """The interpolant with ``F`` outputs on axes ``(t, y, x)`` (see the module docstring).

    ``axes`` the bases of ``t`` (local cubic Hermite), ``y`` and ``x`` (cubic splines);
    ``coef`` ``(nt, cy, cx, F)``: per snapshot its spatial spline coefficients (None for a
    lazy flow, whose snapshots come with each evaluation); ``lo`` and ``hi`` the data's span
    per axis (queries are clamped to it).
    """

    axes: tuple[_Axis, _Axis, _Axis]
    coef: np.ndarray | None
    lo: np.ndarray
    hi: np.ndarray
    _space: tuple = ()  # per spatial axis: (grid, knots, degree, LU of the collocation)

    @classmethod
    def basis(cls, t: np.ndarray, y: np.ndarray, x: np.ndarray) -> GridSpline:
        """The interpolant's axes for increasing ``t``, ``y``, ``x``, without data."""
        space, bases = [], []
        for grid in (y, x):
            k = min(3, grid.size - 1)
            knots = make_interp_spline(grid, np.zeros(grid.size), k=k).t
            space.append((grid, knots, k, splu(BSpline.design_matrix(grid, knots, k).tocsc())))
            bases.append(_Axis.spline(knots, k))
        lo = np.array([a[0] for a in (t, y, x)], dtype=float)
        hi = np.array([a[-1] for a in (t, y, x)], dtype=float)
        return cls((_Axis.hermite(t), *bases), None, lo, hi, tuple(space))

    @classmethod
    def fit(cls, axes: tuple[np.ndarray, np.ndarray, np.ndarray], values: np.ndarray) -> GridSpline:
        """The interpolant of ``values`` ``(nt, ny, nx, F)`` on increasing ``axes`` ``(t,
        y, x)``."""
        empty = cls.basis(*axes)
        return replace(empty, coef=empty.spatial(values))

    def spatial(self, frames: np.ndarray) -> np.ndarray:
        """Spatial spline coefficients ``(K, cy, cx, F)`` of snapshots ``(K, ny, nx, F)``:
        axis by axis, one LU solve for every column (the same for one snapshot or all)."""
        c = np.asarray(frames, dtype=float)
        for axis, (grid, _, _, lu) in zip((1, 2), self._space, strict=True):
            moved = np.moveaxis(c, axis, 0)
            solved = lu.solve(np.asfortranarray(moved.reshape(grid.size, -1)))
            c = np.moveaxis(solved.reshape(moved.shape), 0, axis)
        return np.ascontiguousarray(c)

    def snapshots_for(self, t: np.ndarray) -> np.ndarray:
        """The snapshots (indices, sorted) that the values at times ``t`` depend on."""
        ax = self.axes[0]
        first = ax.first[ax.support(np.clip(t, self.lo[0], self.hi[0]))]
        return np.unique(first[:, None] + np.arange(ax.k + 1))

    def time_groups(self, t: np.ndarray, snapshots: int) -> list[np.ndarray]:
        """Indices of ``t`` in groups, in time order, whose values each depend on at most
        ``snapshots`` snapshots (at least the ``k + 1`` of one span): what a lazy flow
        evaluates at once, so that times over a long record never need it all in memory."""
        ax = self.axes[0]
        first = ax.first[ax.support(np.clip(t, self.lo[0], self.hi[0]))]
        order = np.argsort(first, kind="stable")
        group = (first[order] - first[order[0]]) // max(snapshots - ax.k, 1) if t.size else order
        return np.split(order, np.flatnonzero(np.diff(group)) + 1)

    def __call__(
        self,
        points: np.ndarray,
        order: int = 0,
        coef: np.ndarray | None = None,
        snapshots: np.ndarray | None = None,
    ) -> list[np.ndarray]:
        """Values and derivatives at ``points`` ``(P, 3)`` in ``(t, y, x)`` order.

        Returns ``[values (P, F)]``, with ``order >= 1`` also the gradient ``(P, F, 3)``
        and with ``order == 2`` the Hessian ``(P, F, 3, 3)``, derivatives in ``(t, y, x)``
        order. Along an axis where a point was clamped the derivatives are zero. Without
        :attr:`coef`, ``coef`` holds the spatial coefficients of the snapshots
        ``snapshots`` (at least :meth:`snapshots_for` the points' times).
        """
        if coef is None:
            coef, snapshots = self.coef, None
        rows = None
        if snapshots is not None:
            rows = np.full(self.axes[0].starts.size + 1, -1)
            rows[snapshots] = np.arange(len(snapshots))
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        parts = [
            self._chunk(points[i : i + CHUNK], order, coef, rows)
            for i in range(0, len(points), CHUNK)
        ]
        if not parts:
            parts = [self._chunk(points, order, coef, rows)]
        return [np.concatenate(p, axis=0) for p in zip(*parts, strict=True)]

    def _chunk(
        self, points: np.ndarray, order: int, coef: np.ndarray, rows: np.ndarray | None
    ) -> list[np.ndarray]:
        q = np.clip(points, self.lo, self.hi)
        inside = (points >= self.lo) & (points <= self.hi)  # (P, 3): derivative along axis
        idx, bases = [], []
        for axis, ax in enumerate(self.axes):
            first, b = ax(q[:, axis], order)
            idx.append(first[:, None] + np.arange(ax.k + 1))
            bases.append(b)  # (P, order + 1, k + 1)
        it, iy, ix = idx
        if rows is not None:
            it = rows[it]
        P, (_, cy, cx, F) = len(q), coef.shape
        a, b, c = (ax.k + 1 for ax in self.axes)
        flat = (it[:, :, None, None] * cy + iy[:, None, :, None]) * cx + ix[:, None, None, :]
        block = np.take(coef.reshape(-1, F), flat.reshape(P, -1), axis=0)  # (P, abc, F)
        # Contract x, then y, then t, with every derivative order up to ``order`` per axis:
        # r[p, f, dx, dy, dt].
        bt, by, bx = (np.swapaxes(basis, 1, 2) for basis in bases)  # (P, k + 1, order + 1)
        r = block.reshape(P, a * b, c, F).swapaxes(2, 3) @ bx[:, None]  # (P, ab, F, dx)
        r = r.reshape(P, a, b, F, -1).transpose(0, 1, 3, 4, 2) @ by[:, None, None]
        r = r.transpose(0, 2, 3, 4, 1) @ bt[:, None, None]  # (P, F, dx, dy, dt)
        out = [r[:, :, 0, 0, 0]]
        unit = np.eye(3, dtype=int)
        if order >= 1:
            grad = np.stack([r[:, :, 0, 0, 1], r[:, :, 0, 1, 0], r[:, :, 1, 0, 0]], axis=-1)
            out.append(grad * inside[:, None, :])  # (t, y, x) order
        if order >= 2:
            hess = np.empty((P, F, 3, 3))
            for i in range(3):
                for j in range(3):
                    dt, dy, dx = unit[i] + unit[j]
                    hess[:, :, i, j] = r[:, :, dx, dy, dt]
            out.append(hess * (inside[:, None, :, None] & inside[:, None, None, :]))
        return out
