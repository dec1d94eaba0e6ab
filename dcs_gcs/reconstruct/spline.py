"""Tensor-product cubic B-splines of gridded fields, evaluated identically by numpy and CasADi.

The temporal models interpolate the POD mean, the modes and the residual variance through the
grid values with C2 cubic B-splines (not-a-knot end conditions); the same knots and
coefficients give a numpy evaluation and a CasADi ``Function.bspline`` (for the trajectory
NLP), which agree to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

#: Bytes of the ``(points, ncy, F)`` intermediate an evaluation holds at once (more points
#: are evaluated in chunks: a fine grid with many outputs would otherwise need gigabytes).
EVALUATION_BYTES = 32 << 20


@dataclass(frozen=True)
class Spline2D:
    """Tensor-product B-spline with ``F`` outputs: knots ``tx``, ``ty``; coefficients
    ``(ncx, ncy, F)``; degrees ``kx``, ``ky``."""

    tx: np.ndarray
    ty: np.ndarray
    coef: np.ndarray
    kx: int
    ky: int

    @classmethod
    def interpolate(cls, x: np.ndarray, y: np.ndarray, values: np.ndarray) -> Spline2D:
        """Interpolating spline through ``values`` ``(nx, ny, F)`` on the grid ``x``, ``y``."""
        kx, ky = min(3, x.size - 1), min(3, y.size - 1)
        sx = make_interp_spline(x, values, k=kx, axis=0)
        sy = make_interp_spline(y, sx.c, k=ky, axis=1)  # BSpline keeps its axis first
        return cls(sx.t, sy.t, np.ascontiguousarray(np.swapaxes(sy.c, 0, 1)), kx, ky)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Values ``(N, F)`` at points ``x``, ``y`` (N,) inside the knot span."""
        return self._evaluate(
            BSpline.design_matrix(x, self.tx, self.kx),
            BSpline.design_matrix(y, self.ty, self.ky),
        )

    def _evaluate(self, bx, by) -> np.ndarray:
        """Values ``(N, F)`` from the sparse design matrices ``bx`` ``(N, ncx)`` and ``by``
        ``(N, ncy)``, :data:`EVALUATION_BYTES` of intermediate at a time."""
        ncx, ncy, nf = self.coef.shape
        flat = self.coef.reshape(ncx, ncy * nf)
        bx, by = bx.tocsr(), by.tocsr()
        rows = max(1, EVALUATION_BYTES // (8 * ncy * nf))
        out = np.empty((bx.shape[0], nf))
        for i in range(0, bx.shape[0], rows):
            tmp = (bx[i : i + rows] @ flat).reshape(-1, ncy, nf)
            out[i : i + rows] = np.einsum("nyf,ny->nf", tmp, by[i : i + rows].toarray())
        return out

    def derivatives(self, x: np.ndarray, y: np.ndarray, orders) -> list[np.ndarray]:
        """Values ``(N, F)`` of the derivatives ``(dx, dy)`` in ``orders`` at ``x``, ``y``
        (the design matrices of each derivative order computed once)."""
        cache = self.__dict__.setdefault("_derivatives", {})
        for order in orders:
            if order not in cache:
                cache[order] = self.derivative(*order)
        splines = [cache[order] for order in orders]
        pairs = list(zip(orders, splines, strict=True))
        bx = {dx: BSpline.design_matrix(x, s.tx, s.kx) for (dx, _), s in pairs}
        by = {dy: BSpline.design_matrix(y, s.ty, s.ky) for (_, dy), s in pairs}
        return [s._evaluate(bx[dx], by[dy]) for (dx, dy), s in pairs]

    def derivative(self, dx: int = 0, dy: int = 0) -> Spline2D:
        """The spline of ``d^(dx + dy) / dx^dx dy^dy`` (degrees lowered accordingly; a
        derivative beyond the degree is the zero spline of degree 0)."""
        tx, ty, c, kx, ky = self.tx, self.ty, self.coef, self.kx, self.ky
        for _ in range(dx):
            tx, c, kx = _differentiate(tx, c, kx, axis=0)
        for _ in range(dy):
            ty, c, ky = _differentiate(ty, c, ky, axis=1)
        return Spline2D(tx, ty, np.ascontiguousarray(c), kx, ky)

    def casadi_function(self, name: str, fields: slice):
        """CasADi ``Function`` mapping a point ``[x; y]`` to the outputs ``fields``."""
        import casadi as ca

        coef = self.coef[:, :, fields]
        flat = np.transpose(coef, (1, 0, 2)).ravel()  # output fastest, then x, then y
        return ca.Function.bspline(
            name,
            [self.tx.tolist(), self.ty.tolist()],
            flat.tolist(),
            [self.kx, self.ky],
            coef.shape[2],
            {},
        )


def _differentiate(t: np.ndarray, c: np.ndarray, k: int, axis: int):
    """Knots, coefficients and degree of the derivative of a B-spline along ``axis``."""
    if k == 0:
        shape = list(c.shape)
        return t, np.zeros(shape), 0
    n = c.shape[axis]
    lo = np.take(c, np.arange(n - 1), axis=axis)
    hi = np.take(c, np.arange(1, n), axis=axis)
    span = (t[k + 1 : n + k] - t[1:n]).astype(float)
    shape = [1] * c.ndim
    shape[axis] = n - 1
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(span > 0, k / np.where(span > 0, span, 1.0), 0.0).reshape(shape)
    return t[1:-1], (hi - lo) * scale, k - 1
