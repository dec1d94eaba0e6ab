"""Whole-field reconstruction from moving samples through the harmonic model.

A sample is ``(t, x, y, u, v)``: flow time, position and measured velocity in domain units.
Each gives two linear equations in the harmonic model's unknowns ``theta`` (see
:mod:`dcs_gcs.reconstruct.harmonic`). Two estimators share them:

* :func:`reconstruct_batch`: least squares over all samples, plain or ridge-regularised by
  the model's prior (the MAP estimate for noise ``sigma``);
* :class:`KalmanReconstructor`: a causal Kalman filter on ``theta`` for live use, fed one
  sample or a batch at a time. Without process noise its state after all samples *is* the
  ridge batch estimate; with ``process_noise > 0`` it lets ``theta`` drift (a random walk),
  forgetting old samples, for flows that are not exactly periodic.

Bad input: arrays of different lengths or of no samples raise :class:`SampleError`.
Non-finite samples and samples outside the domain (or on a masked cell) are dropped and
counted in ``dropped`` (``on_bad="drop"``, the default) or raise :class:`SampleError` naming
the first one (``on_bad="raise"``); when nothing usable is left, :class:`SampleError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import Snapshots
from dcs_gcs.reconstruct.harmonic import HarmonicModel

OnBad = Literal["drop", "raise"]


class SampleError(DcsError):
    """Moving samples that cannot be used: mismatched arrays, none, or none usable."""


@dataclass(frozen=True)
class SampleSet:
    """Validated samples (N,) each, and how many were dropped and why."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    dropped: dict[str, int] = field(default_factory=dict)

    @property
    def size(self) -> int:
        return int(self.t.size)


def clean_samples(
    model: HarmonicModel, t, x, y, u, v, *, on_bad: OnBad = "drop", allow_empty: bool = False
) -> SampleSet:
    """Check samples against ``model``'s domain: see the module docstring for the rules."""
    if on_bad not in ("drop", "raise"):
        raise ValueError(f"on_bad must be 'drop' or 'raise', got {on_bad!r}")
    names = ("t", "x", "y", "u", "v")
    try:
        arrays = [np.atleast_1d(np.asarray(a, dtype=float)).ravel() for a in (t, x, y, u, v)]
    except (TypeError, ValueError) as exc:
        raise SampleError(f"samples are not numeric arrays ({exc})") from None
    sizes = {n: a.size for n, a in zip(names, arrays, strict=True)}
    if len(set(sizes.values())) != 1:
        shown = ", ".join(f"{n}={s}" for n, s in sizes.items())
        raise SampleError(f"sample arrays differ in length ({shown})")
    if arrays[0].size == 0 and not allow_empty:
        raise SampleError("no samples to reconstruct from")
    finite = np.all(np.isfinite(np.vstack(arrays)), axis=0)
    inside = model.contains(arrays[1], arrays[2])
    b = model.bounds_
    if on_bad == "raise":
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
            bad = [n for n, a in zip(names, arrays, strict=True) if not np.isfinite(a[i])]
            raise SampleError(f"sample {i} has a non-finite {', '.join(bad)}")
        if not inside.all():
            i = int(np.flatnonzero(~inside)[0])
            raise SampleError(
                f"sample {i} at ({arrays[1][i]:g}, {arrays[2][i]:g}) is outside the domain "
                f"[{b.xmin:g}, {b.xmax:g}] x [{b.ymin:g}, {b.ymax:g}] or on a masked cell"
            )
    keep = finite & inside
    dropped = {"non_finite": int(np.sum(~finite)), "outside": int(np.sum(finite & ~inside))}
    if not keep.any() and arrays[0].size and not allow_empty:
        raise SampleError(
            f"no usable samples: all {arrays[0].size} dropped ({dropped['non_finite']} "
            f"non-finite, {dropped['outside']} outside the domain [{b.xmin:g}, {b.xmax:g}] x "
            f"[{b.ymin:g}, {b.ymax:g}] or on masked cells)"
        )
    return SampleSet(*(a[keep] for a in arrays), dropped=dropped)


def _measurements(model: HarmonicModel, s: SampleSet) -> tuple[np.ndarray, np.ndarray]:
    """Design rows (2N, p) and mean-subtracted measurements (2N,), u rows then v rows."""
    return model.rows(s.t, s.x, s.y), np.concatenate([s.u, s.v]) - model.mean_at(s.x, s.y)


@dataclass
class ReconstructionReport:
    """Reconstruction against reference snapshots.

    Errors are relative full-field errors: the grid-summed squared error over the reference
    snapshots, relative to their fluctuation energy about the POD mean. ``error_over_time``
    (T,) is normalised so that its root mean square is ``error``; ``floor`` and
    ``floor_over_time`` are the harmonic model's own floor on the same snapshots (the best
    any ``theta`` can do). ``predicted_over_time`` (T,) is the estimate's own predicted error
    from its covariance (noise only), or None. ``error_map`` (ny, nx) is the RMS over time of
    the velocity-error magnitude at each cell (domain velocity units, NaN at masked cells).
    ``sample_span`` is the first and last sample time.
    """

    times: np.ndarray
    error: float
    error_over_time: np.ndarray
    floor: float
    floor_over_time: np.ndarray
    error_map: np.ndarray
    samples: int
    dropped: dict[str, int]
    method: str
    model: str
    predicted_over_time: np.ndarray | None = None
    sample_span: tuple[float, float] | None = None

    @property
    def ratio(self) -> float:
        """``error / floor`` (inf when the floor is 0)."""
        return self.error / self.floor if self.floor > 0 else float("inf")

    def summary(self) -> dict:
        """JSON-ready scalars."""
        return {
            "method": self.method,
            "error": self.error,
            "floor": self.floor,
            "ratio": self.ratio,
            "samples": self.samples,
            "dropped": dict(self.dropped),
            "max_error_over_time": float(np.max(self.error_over_time)),
            "sample_span": None if self.sample_span is None else list(self.sample_span),
            "model": self.model,
        }


@dataclass
class MovingEstimate:
    """An estimate of the harmonic model's ``theta`` from moving samples.

    ``theta`` (p,); ``covariance`` (p, p) or None (plain least squares without a noise
    level); ``method`` is ``"batch"``, ``"ridge"`` or ``"kalman"``; ``samples`` the samples
    used; ``t_span`` the first and last sample time.
    """

    model: HarmonicModel
    theta: np.ndarray
    covariance: np.ndarray | None
    method: str
    samples: int
    dropped: dict[str, int]
    t_span: tuple[float, float]
    sigma: float | None = None

    def coefficients(self, times: np.ndarray | float) -> np.ndarray:
        """POD coefficients (r, T) at ``times`` (flow time)."""
        return self.model.coefficients(self.theta, times)

    def field(self, times: np.ndarray | float) -> np.ndarray:
        """Snapshot rows (2n, T) at ``times``: the :class:`Snapshots` layout (u rows, v rows)."""
        return self.model.field(self.theta, times)

    def grids(self, times: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``u, v`` grids (T, ny, nx) at ``times`` (NaN at masked cells)."""
        return self.model.to_grid(self.field(np.atleast_1d(times)))

    def predicted_error(self, times: np.ndarray | float) -> np.ndarray | None:
        """Predicted relative full-field error (T,) at ``times`` from the covariance (noise
        only, normalised like the report), or None without a covariance."""
        if self.covariance is None:
            return None
        m = self.model
        B = m.basis(times)[:, m.terms_[:, 1]]  # (T, p)
        same = m.terms_[:, 0][:, None] == m.terms_[:, 0][None, :]
        var = np.einsum("ti,ij,tj->t", B, self.covariance * same, B)
        return np.sqrt(np.maximum(var, 0.0) / m.fluctuation_energy_)

    def report(self, reference: Snapshots, chunk: int = 256) -> ReconstructionReport:
        """Compare with ``reference`` snapshots on the model's grid (all their times)."""
        m = self.model
        if reference.shape != m.valid.shape or not np.array_equal(reference.valid, m.valid):
            raise SampleError(
                f"reference grid {reference.shape} does not match the model's {m.valid.shape}"
            )
        times = np.asarray(reference.t, dtype=float)
        T = times.size
        sq_err = np.empty(T)
        sq_ref = np.empty(T)
        cell_sq = np.zeros(reference.n_locations)
        n = reference.n_locations
        for start in range(0, T, chunk):
            sl = slice(start, min(start + chunk, T))
            u = reference.u[sl].reshape(-1, reference.valid.size)[:, reference.cells]
            v = reference.v[sl].reshape(-1, reference.valid.size)[:, reference.cells]
            X = np.concatenate([u, v], axis=1).T  # (2n, t)
            diff = self.field(times[sl]) - X
            sq_err[sl] = np.sum(diff**2, axis=0)
            sq_ref[sl] = np.sum((X - m.mean_[:, None]) ** 2, axis=0)
            cell_sq += np.sum(diff[:n] ** 2 + diff[n:] ** 2, axis=1)
        denom = np.sqrt(np.mean(sq_ref))
        per = np.sqrt(sq_err) / denom if denom > 0 else np.sqrt(sq_err)
        floor, floor_per = m.floor(reference)
        emap, _ = m.to_grid(np.concatenate([np.sqrt(cell_sq / T), np.zeros(n)]))
        predicted = self.predicted_error(times)
        if predicted is not None and denom > 0:
            predicted = predicted * np.sqrt(m.fluctuation_energy_) / denom
        return ReconstructionReport(
            times=times,
            error=float(np.sqrt(np.mean(per**2))),
            error_over_time=per,
            floor=floor,
            floor_over_time=floor_per,
            error_map=emap,
            samples=self.samples,
            dropped=dict(self.dropped),
            method=self.method,
            model=m.describe(),
            predicted_over_time=predicted,
            sample_span=self.t_span,
        )


def reconstruct_batch(
    model: HarmonicModel,
    t,
    x,
    y,
    u,
    v,
    *,
    sigma: float | None = None,
    ridge: bool = False,
    on_bad: OnBad = "drop",
) -> MovingEstimate:
    """Batch least-squares estimate of ``theta`` from samples ``t, x, y, u, v`` (N,).

    ``ridge=False``: ordinary least squares (minimum-norm if under-determined); its
    covariance uses ``sigma`` if given, else the residual's noise estimate (None if there
    are no spare equations). ``ridge=True``: the MAP estimate under the model's prior
    ``N(0, diag(1 / prior_precision_))`` and noise ``sigma`` (required), exactly what
    :class:`KalmanReconstructor` reaches without process noise.
    """
    s = clean_samples(model, t, x, y, u, v, on_bad=on_bad)
    H, z = _measurements(model, s)
    p = model.n_params_
    if ridge:
        if sigma is None or not sigma > 0:
            raise ValueError("ridge regression needs the noise level sigma > 0")
        info = H.T @ H / sigma**2 + np.diag(model.prior_precision_)
        cov = _inv_spd(info)
        theta = cov @ (H.T @ z) / sigma**2
        method = "ridge"
    else:
        theta, _, rank, _ = np.linalg.lstsq(H, z, rcond=None)
        dof = H.shape[0] - p
        if sigma is None and dof > 0 and rank == p:
            sigma_est = float(np.sqrt(np.sum((H @ theta - z) ** 2) / dof))
        else:
            sigma_est = sigma
        cov = None
        if sigma_est is not None and rank == p:
            cov = _inv_spd(H.T @ H) * sigma_est**2
        method, sigma = "batch", sigma_est
    return MovingEstimate(
        model,
        theta,
        cov,
        method,
        s.size,
        s.dropped,
        (float(s.t.min()), float(s.t.max())),
        sigma,
    )


class KalmanReconstructor:
    """Causal Kalman filter on the harmonic model's ``theta``.

    Parameters
    ----------
    model
        A fitted :class:`HarmonicModel`.
    sigma
        Measurement noise (domain velocity units, each of u and v).
    process_noise
        Random-walk rate of ``theta``: per unit flow time the covariance grows by
        ``process_noise`` times the prior covariance (0: ``theta`` is constant and the
        filter equals the ridge batch estimate).
    on_bad
        How :meth:`update` treats non-finite or out-of-domain samples (``"drop"``: counted in
        :attr:`dropped`; ``"raise"``: :class:`SampleError`).

    The state starts at the prior (mean 0, covariance ``diag(1 / prior_precision_)``).
    Samples within a batch are fused in time order; a sample older than the last one fused
    gets no prediction step.
    """

    def __init__(
        self,
        model: HarmonicModel,
        sigma: float,
        process_noise: float = 0.0,
        on_bad: OnBad = "drop",
    ):
        if not sigma > 0:
            raise ValueError(f"sigma must be positive, got {sigma}")
        if process_noise < 0:
            raise ValueError(f"process_noise must be >= 0, got {process_noise}")
        self.model = model
        self.sigma = float(sigma)
        self.process_noise = float(process_noise)
        self.on_bad = on_bad
        self.reset()

    def reset(self) -> None:
        """Back to the prior, no samples."""
        m = self.model
        self.theta = np.zeros(m.n_params_)
        self.covariance = np.diag(1.0 / m.prior_precision_)
        self.samples = 0
        self.dropped = {"non_finite": 0, "outside": 0}
        self.t_last: float | None = None
        self._t_first: float | None = None

    def update(self, t, x, y, u, v) -> KalmanReconstructor:
        """Fuse one sample (scalars) or a batch (arrays (N,)); returns self."""
        s = clean_samples(self.model, t, x, y, u, v, on_bad=self.on_bad, allow_empty=True)
        for key, count in s.dropped.items():
            self.dropped[key] += count
        if s.size == 0:
            return self
        order = np.argsort(s.t, kind="stable")
        s = SampleSet(*(a[order] for a in (s.t, s.x, s.y, s.u, s.v)), dropped=s.dropped)
        H, z = _measurements(self.model, s)
        n = s.size
        if self.process_noise == 0:
            self._fuse(H, z)
        else:
            prior_cov = 1.0 / self.model.prior_precision_
            for i in range(n):
                if self.t_last is not None and s.t[i] > self.t_last:
                    grow = self.process_noise * (s.t[i] - self.t_last)
                    self.covariance[np.diag_indices_from(self.covariance)] += grow * prior_cov
                self._fuse(H[[i, n + i]], z[[i, n + i]])
                ti = float(s.t[i])
                self.t_last = ti if self.t_last is None else max(self.t_last, ti)
        self.samples += n
        self.t_last = float(s.t[-1]) if self.t_last is None else max(self.t_last, float(s.t[-1]))
        t0 = float(s.t[0])
        self._t_first = t0 if self._t_first is None else min(self._t_first, t0)
        return self

    def _fuse(self, H: np.ndarray, z: np.ndarray) -> None:
        P, s2 = self.covariance, self.sigma**2
        innovation = z - H @ self.theta
        if H.shape[0] < H.shape[1]:  # gain form with a Joseph update
            S = H @ P @ H.T + s2 * np.eye(H.shape[0])
            K = np.linalg.solve(S, H @ P).T
            IKH = np.eye(P.shape[0]) - K @ H
            self.covariance = IKH @ P @ IKH.T + s2 * (K @ K.T)
            self.theta = self.theta + K @ innovation
        else:  # information form
            info = _inv_spd(P) + H.T @ H / s2
            self.covariance = _inv_spd(info)
            self.theta = self.theta + self.covariance @ (H.T @ innovation) / s2
        self.covariance = (self.covariance + self.covariance.T) / 2

    @property
    def estimate(self) -> MovingEstimate:
        """The current estimate (a copy)."""
        span = (self._t_first, self.t_last) if self.samples else (float("nan"), float("nan"))
        return MovingEstimate(
            self.model,
            self.theta.copy(),
            self.covariance.copy(),
            "kalman",
            self.samples,
            dict(self.dropped),
            span,
            self.sigma,
        )


def _inv_spd(A: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive definite matrix (Cholesky; eigen fallback)."""
    try:
        L = np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh((A + A.T) / 2)
        w = np.maximum(w, w.max() * 1e-14)
        return (V / w) @ V.T
    Linv = np.linalg.solve(L, np.eye(A.shape[0]))
    return Linv.T @ Linv
