"""The interpolant of gridded flow data: a C2 tensor-product cubic spline in ``(t, y, x)``.

One interpolant serves every consumer of a :class:`~dcs_gcs.flow.GriddedFlow`: the
trajectory NLP (values and exact first and second derivatives), the planner's dense
feasibility check, the energy ``F``, the ordering search and the SITL vehicle. What the plan
reports is therefore what the vehicle meets.

- **Spline**: per axis the not-a-knot cubic interpolating spline (degree ``min(3, n - 1)``,
  the knots of :func:`scipy.interpolate.make_interp_spline`), fitted axis after axis; it
  passes through every data value and reproduces fields that are cubic along each axis.
- **Land and missing cells** (invalid cells) are not read as zero: before fitting, their
  values are the harmonic extension of the valid cells of the same snapshot (the solution
  of the discrete Laplace equation on the invalid cells with the valid ones as boundary
  values), so the spline near a coast is made of water values only. (The path itself is
  kept out of invalid cells by the planner's masked boxes.)
- **Evaluation**: the de Boor basis of each axis and its derivatives at the query points,
  contracted with the ``(k + 1)^3`` coefficients around each point (numpy, vectorised in
  chunks of ``CHUNK`` points). Points outside the data are clamped to it; the derivative
  along a clamped axis is zero.

scipy's ``RegularGridInterpolator`` (trilinear, the previous interpolant) has kinks at every
cell face, which stalled IPOPT and made the NLP's flow differ from the checked one; its
``cubic`` method solves a spline system at every call. scipy's ``NdBSpline`` evaluates the
same spline but returns one derivative order per call; the NLP needs values, gradients and
Hessians at a few hundred points per IPOPT evaluation, hence the contraction here.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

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
    """One axis of the spline: its knot spans and, per span, the nonzero basis functions as
    polynomials of the local coordinate ``u = (x - start) / width`` in ``[0, 1]``."""

    k: int
    starts: np.ndarray  # (spans,)
    widths: np.ndarray  # (spans,)
    poly: np.ndarray  # (spans, k + 1 powers, k + 1 functions)

    @classmethod
    def of(cls, knots: np.ndarray, k: int) -> _Axis:
        spans = np.arange(k, knots.size - k - 1)
        starts, widths = knots[spans], knots[spans + 1] - knots[spans]
        u = np.linspace(0.0, 1.0, k + 1)
        x = (starts[:, None] + widths[:, None] * u).ravel()
        values = _basis_values(knots, k, np.repeat(spans, k + 1), x)
        vander = np.vander(u, k + 1, increasing=True)  # (points, powers)
        poly = np.linalg.solve(vander, values.reshape(spans.size, k + 1, k + 1))
        return cls(k, starts, widths, poly)

    def __call__(self, x: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
        """First coefficient index ``(P,)`` of the nonzero functions at ``x`` and their
        derivatives of order ``0 .. order``: ``(P, order + 1, k + 1)``."""
        j = np.clip(np.searchsorted(self.starts, x, side="right") - 1, 0, self.starts.size - 1)
        w = self.widths[j][:, None]
        u = ((x - self.starts[j]) / w[:, 0])[:, None]
        powers = np.zeros((x.size, order + 1, self.k + 1))
        powers[:, 0] = u ** np.arange(self.k + 1)
        for d in range(1, order + 1):  # d/dx of u^e is e u^(e - 1) / w
            powers[:, d, 1:] = powers[:, d - 1, :-1] * np.arange(1, self.k + 1) / w
        return j, powers @ self.poly[j]


@dataclass(frozen=True)
class GridSpline:
    """Tensor-product spline with ``F`` outputs on axes ``(t, y, x)``.

    ``knots`` per axis ``(t, y, x)``, ``degrees`` per axis, ``coef`` ``(ct, cy, cx, F)``,
    ``lo`` and ``hi`` the data's span per axis (queries are clamped to it).
    """

    knots: tuple[np.ndarray, np.ndarray, np.ndarray]
    degrees: tuple[int, int, int]
    coef: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def fit(cls, axes: tuple[np.ndarray, np.ndarray, np.ndarray], values: np.ndarray) -> GridSpline:
        """The interpolating spline through ``values`` ``(nt, ny, nx, F)`` on increasing
        ``axes = (t, y, x)``: per axis the not-a-knot knots of scipy's
        ``make_interp_spline`` and one sparse LU of the collocation matrix for every
        column (the same coefficients, several times faster on large grids)."""
        c = np.asarray(values, dtype=float)
        knots, degrees = [], []
        for axis, grid in enumerate(axes):
            k = min(3, grid.size - 1)
            t = make_interp_spline(grid, np.zeros(grid.size), k=k).t
            lu = splu(BSpline.design_matrix(grid, t, k).tocsc())
            moved = np.moveaxis(c, axis, 0)
            solved = lu.solve(np.asfortranarray(moved.reshape(grid.size, -1)))
            c = np.moveaxis(solved.reshape(moved.shape), 0, axis)
            knots.append(np.asarray(t))
            degrees.append(k)
        lo = np.array([a[0] for a in axes], dtype=float)
        hi = np.array([a[-1] for a in axes], dtype=float)
        return cls(tuple(knots), tuple(degrees), np.ascontiguousarray(c), lo, hi)

    @classmethod
    def linear(
        cls, axes: tuple[np.ndarray, np.ndarray, np.ndarray], values: np.ndarray
    ) -> GridSpline:
        """The trilinear interpolant of ``values`` ``(nt, ny, nx, F)``: the spline of
        degree 1 in every axis, whose coefficients are the values themselves."""
        knots = tuple(np.concatenate([a[:1], a, a[-1:]]).astype(float) for a in axes)
        lo = np.array([a[0] for a in axes], dtype=float)
        hi = np.array([a[-1] for a in axes], dtype=float)
        coef = np.ascontiguousarray(np.asarray(values, dtype=float))
        return cls(knots, (1, 1, 1), coef, lo, hi)

    def __call__(self, points: np.ndarray, order: int = 0) -> list[np.ndarray]:
        """Values and derivatives at ``points`` ``(P, 3)`` in ``(t, y, x)`` order.

        Returns ``[values (P, F)]``, with ``order >= 1`` also the gradient ``(P, F, 3)``
        and with ``order == 2`` the Hessian ``(P, F, 3, 3)``, derivatives in ``(t, y, x)``
        order. Along an axis where a point was clamped the derivatives are zero.
        """
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        parts = [self._chunk(points[i : i + CHUNK], order) for i in range(0, len(points), CHUNK)]
        if not parts:
            parts = [self._chunk(points, order)]
        return [np.concatenate(p, axis=0) for p in zip(*parts, strict=True)]

    @cached_property
    def _axes(self) -> tuple[_Axis, _Axis, _Axis]:
        return tuple(_Axis.of(t, k) for t, k in zip(self.knots, self.degrees, strict=True))

    @cached_property
    def _coef(self) -> np.ndarray:
        """The coefficients outputs first: ``(F, ct, cy, cx)``."""
        return np.ascontiguousarray(np.moveaxis(self.coef, -1, 0))

    def _chunk(self, points: np.ndarray, order: int) -> list[np.ndarray]:
        q = np.clip(points, self.lo, self.hi)
        inside = (points >= self.lo) & (points <= self.hi)  # (P, 3): derivative along axis
        idx, bases = [], []
        for axis, ax in enumerate(self._axes):
            first, b = ax(q[:, axis], order)
            idx.append(first[:, None] + np.arange(ax.k + 1))
            bases.append(b)  # (P, order + 1, k + 1)
        it, iy, ix = idx
        P, (_, cy, cx, F) = len(q), self.coef.shape
        a, b, c = (ax.k + 1 for ax in self._axes)
        flat = (it[:, :, None, None] * cy + iy[:, None, :, None]) * cx + ix[:, None, None, :]
        block = np.take(self.coef.reshape(-1, F), flat.reshape(P, -1), axis=0)  # (P, abc, F)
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
