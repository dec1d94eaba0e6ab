"""Whole-field reconstruction from static point sensors.

Sensors at ``m`` locations ``L`` measure u and v at every snapshot: measurements ``y`` are
``(2m, T)`` (or ``(2m,)`` for one snapshot), u rows then v rows as in
:meth:`dcs_gcs.flow.Snapshots.rows`. The POD coefficients of the first ``r`` modes are
estimated from them and the field is ``mean + Phi a``. Two estimators:

* ``lstsq``: least squares, ``a = pinv(Phi_L) (y - mean_L)`` (:func:`truncated_pinv`:
  singular values below ``rcond`` of the largest, or of the largest row norm of the modes,
  count as zero), the estimator :mod:`dcs_gcs.sensing` scores;
* ``prior``: Tikhonov regularisation by the POD prior, the MAP estimate for Gaussian noise
  ``sigma`` and coefficients ``a ~ N(0, diag(s_k^2 / T))`` (their variance over the fitted
  snapshots)::

      a = (Phi_L^T Phi_L + sigma^2 diag(T / s_k^2))^-1 Phi_L^T (y - mean_L)

  Well-determined modes are fitted as by least squares; modes the sensors cannot separate
  from the noise shrink toward zero instead of amplifying it, so ``r`` may exceed ``2m``.

Errors are relative full-field errors ``||X_hat - X||_F / ||X - mean||_F``, as everywhere.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import Snapshots
from dcs_gcs.pod import POD

Estimator = Literal["lstsq", "prior"]
#: Default pseudo-inverse cut-off of ``lstsq`` (the one :mod:`dcs_gcs.sensing` scores with).
RCOND = 1e-6


def truncated_pinv(PhiL: np.ndarray, scale: float, rcond: float = RCOND) -> np.ndarray:
    """Pseudo-inverse of the measured rows ``PhiL`` ``(2m, r)``, singular values below
    ``rcond * max(sigma_max, scale)`` dropped.

    ``scale`` is the largest row norm of the full mode matrix, so rows where every mode is
    (numerically) zero, such as velocity components across a wall, read as no measurement
    instead of being inverted at rounding level.
    """
    U, s, Vt = np.linalg.svd(PhiL, full_matrices=False)
    cut = rcond * max(float(s[0]) if s.size else 0.0, scale)
    inv = np.where(s > cut, 1.0 / np.where(s > cut, s, 1.0), 0.0)
    return (Vt.T * inv) @ U.T


def mode_scale(modes: np.ndarray) -> float:
    """The largest row norm of ``modes`` (the reference for :func:`truncated_pinv`)."""
    return float(np.sqrt(np.max(np.einsum("ij,ij->i", modes, modes))))


def noise_draw(seed: int, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal measurement noise of ``shape`` for ``seed`` (the sensing scores' draw)."""
    return np.random.default_rng([int(seed), 0x5E115]).standard_normal(shape)


def measure(
    data: Snapshots | np.ndarray, locations: np.ndarray, noise: float = 0.0, seed: int = 0
) -> np.ndarray:
    """Measurements ``(2m, T)`` of ``data`` (snapshots or a ``(2n, T)`` matrix) at ``locations``,
    with Gaussian noise ``noise`` drawn by :func:`noise_draw` from ``seed``."""
    X = data.matrix(copy=False) if isinstance(data, Snapshots) else np.asarray(data, dtype=float)
    n = X.shape[0] // 2
    locations = np.asarray(locations, dtype=int)
    y = X[np.concatenate([locations, n + locations])]
    if noise > 0:
        y = y + noise * noise_draw(seed, y.shape)
    return y


class StaticReconstructor:
    """POD coefficients and fields from static point measurements.

    Parameters
    ----------
    modes
        Modes ``r``. ``None``: ``min(2m, rank)`` for ``lstsq``; every numerically non-zero
        kept mode for ``prior``.
    method
        ``"lstsq"`` or ``"prior"`` (see the module docstring).
    noise
        Measurement noise sigma; required (> 0) by ``prior``.
    rcond
        Pseudo-inverse cut-off of ``lstsq``.

    Attributes (after :meth:`fit`)
    ------------------------------
    locations_ : (m,) sensor locations.
    r_ : modes used.
    gain_ : (r, 2m) the linear estimator, ``a = gain_ @ (y - mean_L)``.
    """

    def __init__(
        self,
        modes: int | None = None,
        method: Estimator = "lstsq",
        noise: float = 0.0,
        rcond: float = RCOND,
    ):
        if method not in ("lstsq", "prior"):
            raise DcsError(f"unknown reconstruction method {method!r} (lstsq or prior)")
        if method == "prior" and not noise > 0:
            raise DcsError(f"the prior estimator needs a noise sigma > 0, got {noise!r}")
        if noise < 0:
            raise DcsError(f"noise sigma must be >= 0, got {noise!r}")
        self.modes = modes
        self.method = method
        self.noise = noise
        self.rcond = rcond

    def fit(self, pod: POD, locations: np.ndarray) -> StaticReconstructor:
        """Prepare the estimator for sensors at ``locations`` (indices of the POD's locations)."""
        locations = np.asarray(locations, dtype=int).ravel()
        n = pod.modes_.shape[0] // 2
        if locations.size == 0:
            raise DcsError("no sensor locations given")
        if locations.min() < 0 or locations.max() >= n:
            raise DcsError(f"sensor locations must be in 0..{n - 1}, got {locations.tolist()}")
        k = pod.modes_.shape[1]
        if self.modes is None:
            rank = max(pod.rank, 1)
            r = min(2 * locations.size, rank) if self.method == "lstsq" else rank
        else:
            r = int(self.modes)
            if not 1 <= r <= k:
                raise DcsError(f"modes must be in 1..{k} (the POD's kept modes), got {r}")
        rows = np.concatenate([locations, n + locations])
        PhiL = pod.modes_[rows, :r]
        if self.method == "lstsq":
            gain = truncated_pinv(PhiL, mode_scale(pod.modes_[:, :r]), self.rcond)
        else:
            T = pod.coefficients_.shape[1]
            s = np.maximum(pod.singular_values_[:r], np.finfo(float).tiny)
            M = PhiL.T @ PhiL + np.diag(self.noise**2 * T / s**2)
            gain = np.linalg.solve(M, PhiL.T)
        self.pod_ = pod
        self.locations_ = locations
        self.rows_ = rows
        self.r_ = r
        self.gain_ = gain
        return self

    def coefficients(self, measurements: np.ndarray) -> np.ndarray:
        """POD coefficients ``(r, T)`` from measurements ``(2m, T)`` (``(r,)`` from ``(2m,)``)."""
        y = np.asarray(measurements, dtype=float)
        if y.shape[0] != self.rows_.size:
            raise DcsError(
                f"measurements have {y.shape[0]} rows, expected {self.rows_.size} "
                f"(u then v at {self.locations_.size} locations)"
            )
        if not np.isfinite(y).all():
            raise DcsError("measurements contain NaN or infinite values")
        mean = self.pod_.mean_[self.rows_]
        return self.gain_ @ (y - (mean if y.ndim == 1 else mean[:, None]))

    def predict(self, measurements: np.ndarray) -> np.ndarray:
        """The reconstructed field rows ``(2n, T)`` (or ``(2n,)``)."""
        a = self.coefficients(measurements)
        field = self.pod_.modes_[:, : self.r_] @ a
        return field + (self.pod_.mean_ if field.ndim == 1 else self.pod_.mean_[:, None])


def relative_error(X: np.ndarray, X_hat: np.ndarray, mean: np.ndarray) -> float:
    """``||X_hat - X||_F / ||X - mean||_F`` over every row and snapshot."""
    X = np.asarray(X, dtype=float)
    mean = np.asarray(mean, dtype=float)
    ref = np.linalg.norm(X - (mean if X.ndim == 1 else mean[:, None]))
    diff = np.linalg.norm(np.asarray(X_hat, dtype=float) - X)
    return float(diff / ref) if ref > 0 else float(diff)


def error_maps(
    snapshots: Snapshots, X_hat: np.ndarray, X: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Error grids ``(u_hat - u, v_hat - v)`` shaped ``(T, ny, nx)`` (NaN off the valid cells).

    ``X`` defaults to the snapshots' own matrix; pass it to avoid rebuilding it.
    """
    X = snapshots.matrix(copy=False) if X is None else X
    return snapshots.to_grid(np.asarray(X_hat) - X)
