"""Proper orthogonal decomposition (POD) of a snapshot matrix, by SVD.

The snapshot matrix ``X`` is ``(2n, T)`` (u rows then v rows, see
:class:`dcs_gcs.flow.Snapshots`). POD subtracts the temporal mean and takes the SVD
``X - mean = U S V^T``: the columns of ``U`` are the modes, ``S V^T`` the coefficients.
The covariance eigendecomposition of the paper (eqs. 6-7) squares the condition number and
loses modes past the sixth, so it is not offered.

``X`` may be a dask array (a record too large for memory, opened lazily): the randomised
method then reads it blockwise, ``4 + 2 q`` passes for ``q`` power iterations, and keeps in
memory only what the result holds (the ``(2n, k)`` modes, the ``(k, T)`` coefficients, the
``(T,)`` energy of each snapshot) and the ``(2n, k + oversample)`` sketch. Both kinds of
input go through the same steps with the same sketch, so they give the same modes to rounding.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import scipy.linalg

from dcs_gcs.flow import Snapshots
from dcs_gcs.flow.snapshots import is_lazy

Method = Literal["exact", "randomized"]


class POD:
    """POD by exact (LAPACK) or randomised SVD.

    Parameters
    ----------
    n_modes
        Modes to keep. ``None`` keeps all (exact) or ``min(50, rank bound)`` (randomized).
    method
        ``"exact"``: full thin SVD, every singular value. ``"randomized"``: Gaussian sketch of
        ``n_modes + oversample`` columns with ``power_iterations`` subspace iterations
        (Halko et al. 2011), the mean removed implicitly (no centred copy of ``X``); on the
        double gyre the singular values above 1e-10 of the largest match the exact ones to
        1e-8 relative with one iteration (``bench/bench_pod.py``).
    seed
        Seed of the randomised sketch.

    The snapshot matrix may be a dask array (see the module docstring): ``"randomized"``
    only (an exact SVD needs the whole matrix in memory).

    Attributes (after :meth:`fit`)
    ------------------------------
    mean_ : (2n,) temporal mean.
    modes_ : (2n, k) orthonormal modes.
    singular_values_ : (k,) in decreasing order.
    coefficients_ : (k, T) time coefficients ``S V^T`` of the fitted snapshots: their
        projections ``modes_^T (X - mean)`` (to rounding, for both methods), so that what
        needs the snapshots only through the kept modes reads them no more.
    total_energy_ : squared Frobenius norm of the mean-subtracted snapshots.
    snapshot_energy_ : (T,) ``||x(t) - mean||^2`` of each snapshot (sums to
        ``total_energy_``).
    rank : numerical rank (property); ``truncation_error(r)``: relative residual of r modes,
        accurate to rounding level for both methods (the randomised one measures the
        residual beyond its kept modes directly).
    energy_ : (k,) cumulative fraction of ``total_energy_`` held by the first 1..k modes.
    """

    def __init__(
        self,
        n_modes: int | None = None,
        method: Method = "randomized",
        oversample: int = 10,
        power_iterations: int = 1,
        seed: int = 0,
    ):
        if method not in ("exact", "randomized"):
            raise ValueError(f"unknown POD method {method!r} (exact or randomized)")
        if n_modes is not None and n_modes < 1:
            raise ValueError(f"n_modes must be >= 1, got {n_modes}")
        self.n_modes = n_modes
        self.method = method
        self.oversample = oversample
        self.power_iterations = power_iterations
        self.seed = seed

    def fit(self, X: Snapshots | np.ndarray | Any) -> POD:
        """Fit to snapshots ``(2n, T)``: an array, a dask array or a :class:`Snapshots`
        (lazily loaded ones through :meth:`~dcs_gcs.flow.Snapshots.lazy_matrix`)."""
        if isinstance(X, Snapshots):
            X = X.lazy_matrix() if X.lazy else X.matrix(copy=False)
        if is_lazy(X):
            if self.method == "exact":
                raise ValueError(
                    "the exact POD needs the snapshot matrix in memory; use "
                    "method='randomized' for a dask array (or pass X.compute())"
                )
            if any(np.isnan(n) for n in X.shape):
                raise ValueError(
                    "the dask snapshot matrix has unknown chunk sizes: call "
                    "X.compute_chunk_sizes() first"
                )
            X = X.astype(float)
        else:
            X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] < 2:
            raise ValueError(f"snapshot matrix must be (2n, T) with T >= 2, got {X.shape}")
        self.mean_, self.total_energy_ = _mean_and_energy(X)
        if not (np.isfinite(self.mean_).all() and np.isfinite(self.total_energy_)):
            raise ValueError("snapshot matrix has NaN or infinite values")
        rank_bound = min(X.shape[0], X.shape[1] - 1)  # mean removal costs one rank
        if self.method == "exact":
            Xc = X - self.mean_[:, None]
            self.snapshot_energy_ = np.einsum("ij,ij->j", Xc, Xc)
            U, s, Vt = np.linalg.svd(Xc, full_matrices=False)
            self._tail = np.concatenate([np.cumsum((s**2)[::-1])[::-1], [0.0]])
            k = rank_bound if self.n_modes is None else min(self.n_modes, rank_bound)
        else:
            k = min(self.n_modes or 50, rank_bound)
            U, s, Vt = self._randomized_svd(X, k)
        # SVD signs are arbitrary (they change with the LAPACK path and the BLAS thread
        # count): each mode's largest entry is made positive, so that results are repeatable.
        signs = np.sign(U[np.abs(U[:, :k]).argmax(axis=0), np.arange(k)])
        signs[signs == 0] = 1.0
        self.modes_ = U[:, :k] * signs
        self.singular_values_ = s[:k]
        self.coefficients_ = (s[:k] * signs)[:, None] * Vt[:k]
        if self.method == "randomized":
            # Energy beyond the kept modes, from the residual itself: ``total - kept`` would
            # cancel catastrophically (relative accuracy 1e-8 instead of rounding level).
            beyond, self.snapshot_energy_ = _residual_energy(
                X, self.mean_, self.modes_, self.coefficients_
            )
            self._tail = np.concatenate([np.cumsum((s[:k] ** 2)[::-1])[::-1], [0.0]]) + beyond
        if self.total_energy_ > 0:
            self.energy_ = np.cumsum(self.singular_values_**2) / self.total_energy_
        else:
            self.energy_ = np.ones(k)
        return self

    def _randomized_svd(self, X: Any, k: int):
        """Randomised SVD of ``X - mean`` without forming it (the mean enters as rank one)."""
        rng = np.random.default_rng(self.seed)
        mean = self.mean_
        ell = min(k + self.oversample, min(X.shape))
        omega = rng.standard_normal((X.shape[1], ell))
        Q = _orthonormal(_dot(X, omega) - np.outer(mean, omega.sum(axis=0)))
        for _ in range(self.power_iterations):
            Z = _orthonormal(_tdot(X, Q) - (mean @ Q)[None, :])
            Q = _orthonormal(_dot(X, Z) - np.outer(mean, Z.sum(axis=0)))
        B = _tdot(X, Q).T - (Q.T @ mean)[:, None]
        Ub, s, Vt = np.linalg.svd(B, full_matrices=False)
        return Q @ Ub, s, Vt

    def mismatch(self, snapshots: Snapshots) -> str | None:
        """Why this POD does not describe ``snapshots``, or None if it does: another matrix
        shape, or the first and last snapshots' coefficients and energy not the fitted ones
        (to 1e-8 of their size). Reads those two snapshots only."""
        rows, T = 2 * snapshots.n_locations, snapshots.n_snapshots
        what = "the POD does not match the snapshots:"
        if self.modes_.shape[0] != rows:
            return f"{what} it has {self.modes_.shape[0]} rows, they have {rows}"
        if self.coefficients_.shape[1] != T:
            return f"{what} it was fitted to {self.coefficients_.shape[1]} snapshots, not {T}"
        ends = np.unique([0, T - 1])
        X = snapshots.columns(ends)
        scale = np.linalg.norm(X, axis=0) + np.finfo(float).tiny
        Xc = X - self.mean_[:, None]
        coef = self.modes_.T @ Xc
        off = np.linalg.norm(coef - self.coefficients_[:, ends], axis=0) / scale
        energy = np.abs(np.einsum("ij,ij->j", Xc, Xc) - self.snapshot_energy_[ends]) / scale**2
        bad = np.flatnonzero((off > 1e-8) | (energy > 1e-8) | ~np.isfinite(off + energy))
        if bad.size:
            return f"{what} it was fitted to others (snapshot {int(ends[bad[0]])} differs)"
        return None

    @property
    def rank(self) -> int:
        """Numerical rank among the kept modes (singular values above rounding level)."""
        s = self.singular_values_
        if s.size == 0 or s[0] == 0:
            return 0
        tol = s[0] * max(self.modes_.shape) * np.finfo(float).eps
        return int(np.sum(s > tol))

    def modes_for(self, fraction: float) -> int:
        """Fewest modes holding at least ``fraction`` of the fluctuation energy.

        If the kept modes hold less than ``fraction``, the number kept (fit more modes to
        know more).
        """
        if not 0 < fraction <= 1:
            raise ValueError(f"energy fraction must be in (0, 1], got {fraction}")
        hit = np.flatnonzero(self.energy_ >= fraction - 1e-15)
        return int(hit[0]) + 1 if hit.size else int(self.energy_.size)

    def truncation_error(self, r: int) -> float:
        """Relative error ``||X' - P_r X'||_F / ||X'||_F`` of the best rank-``r`` fit.

        From the tail of the spectrum; for ``"randomized"`` the energy beyond the kept modes
        is the measured residual ``||X' - U_k C_k||_F^2``, so the value is accurate to
        rounding level even when tiny. ``r`` beyond the kept modes is clipped to them.
        """
        if self.total_energy_ == 0:
            return 0.0
        r = max(0, min(r, self.singular_values_.size))
        return float(np.sqrt(self._tail[r] / self.total_energy_))

    def transform(self, X: np.ndarray | Any, r: int | None = None) -> np.ndarray:
        """Coefficients ``(r, T)`` of snapshots ``(2n, T)`` (an array or a dask array) in the
        first ``r`` modes."""
        if is_lazy(X):
            return ((X - self.mean_[:, None]).T @ self.modes_[:, :r]).compute().T
        return self.modes_[:, :r].T @ (np.asarray(X) - self.mean_[:, None])

    def inverse_transform(self, coefficients: np.ndarray) -> np.ndarray:
        """Snapshots ``(2n, T)`` from coefficients ``(r, T)``."""
        coefficients = np.asarray(coefficients)
        r = coefficients.shape[0]
        return self.mean_[:, None] + self.modes_[:, :r] @ coefficients


def _mean_and_energy(X: Any, block: int = 256) -> tuple[np.ndarray, float]:
    """Row means ``(2n,)`` and ``||X - mean||_F^2``, in one pass (by row blocks: no
    full-size temporary; a dask array through its stable blockwise variance)."""
    if is_lazy(X):
        import dask

        mean, var = dask.compute(X.mean(axis=1), X.var(axis=1))
        return np.asarray(mean), float(np.sum(var) * X.shape[1])
    mean = np.empty(X.shape[0])
    total = 0.0
    for i in range(0, X.shape[0], block):
        rows = X[i : i + block]
        mean[i : i + block] = rows.mean(axis=1)
        R = rows - mean[i : i + block, None]
        total += float(np.einsum("ij,ij->", R, R))
    return mean, total


def _residual_energy(
    X: Any, mean: np.ndarray, modes: np.ndarray, coefficients: np.ndarray, block: int = 256
) -> tuple[float, np.ndarray]:
    """``||X - mean - modes @ coefficients||_F^2`` and each snapshot's ``||x(t) - mean||^2``
    (T,), in one pass by row blocks (no full-size temporary; blockwise for a dask array)."""
    if is_lazy(X):
        import dask

        def block_energy(block: np.ndarray, block_info: dict) -> np.ndarray:
            (r0, r1), (c0, c1) = block_info[0]["array-location"]
            R = block - mean[r0:r1, None]
            R -= modes[r0:r1] @ coefficients[:, c0:c1]
            return np.full((1, 1), np.einsum("ij,ij->", R, R))

        def column_energy(block: np.ndarray, block_info: dict) -> np.ndarray:
            (r0, r1), _ = block_info[0]["array-location"]
            R = block - mean[r0:r1, None]
            return np.einsum("ij,ij->j", R, R)[None]

        energies = X.map_blocks(block_energy, chunks=(1, 1), dtype=float)
        columns = X.map_blocks(column_energy, chunks=(1, X.chunks[1]), dtype=float)
        total, per = dask.compute(energies.sum(), columns.sum(axis=0))  # X read once
        return float(total), np.asarray(per, dtype=float)
    total = 0.0
    per = np.zeros(X.shape[1])
    for i in range(0, X.shape[0], block):
        R = X[i : i + block] - mean[i : i + block, None]
        per += np.einsum("ij,ij->j", R, R)
        R -= modes[i : i + block] @ coefficients
        total += float(np.einsum("ij,ij->", R, R))
    return total, per


def _orthonormal(Y: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the columns of ``Y`` (thin Householder QR; scipy's, which
    forms Q in about 2/3 of numpy's time)."""
    return scipy.linalg.qr(Y, mode="economic", overwrite_a=True, check_finite=False)[0]


def _dot(X: Any, M: np.ndarray) -> np.ndarray:
    """``X @ M`` for ``M`` (T, l): one pass over ``X`` (blockwise for a dask array)."""
    if is_lazy(X):
        import dask.array as da

        return (X @ da.from_array(M, chunks=(X.chunks[1], -1))).compute()
    return X @ M


def _tdot(X: Any, M: np.ndarray) -> np.ndarray:
    """``X.T @ M`` for ``M`` (2n, l): one pass over ``X`` (blockwise for a dask array)."""
    if is_lazy(X):
        import dask.array as da

        return (X.T @ da.from_array(M, chunks=(X.chunks[0], -1))).compute()
    return X.T @ M
