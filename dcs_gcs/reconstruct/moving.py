"""Whole-field reconstruction from moving samples through a temporal model.

A sample is ``(t, x, y, u, v)``: flow time, position and measured velocity in domain units.
Each gives two linear equations in the temporal model's unknowns ``theta`` (see
:mod:`dcs_gcs.reconstruct.temporal`). Two estimators share them:

* :func:`reconstruct_batch`: least squares over all samples, plain or ridge-regularised by
  the model's prior (the MAP estimate for noise ``sigma``), each measurement weighted by its
  effective noise (the noise plus the model's own residual, correlated in time);
* :class:`KalmanReconstructor`: a causal Kalman filter for live use, fed one sample or a
  batch at a time. By default it also follows the AR state of what no frequency explains
  (with the variance and correlation time measured on the reference); without it
  (``process_noise=0``) its state after all samples *is* the ridge batch estimate.

Every report states the error over the whole reference record and over the sampled window,
the model floor over both, and the error the estimate *predicts* for itself: the floor and the
bias the model's misfit propagates into the estimate (the estimator replayed on noise-free
samples of the reference), plus the noise part.

Bad input: arrays of different lengths or of no samples raise :class:`SampleError`.
Non-finite samples and samples outside the domain (or on a masked cell) are dropped and
counted in ``dropped`` (``on_bad="drop"``, the default) or raise :class:`SampleError` naming
the first one (``on_bad="raise"``); when nothing usable is left, :class:`SampleError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import Snapshots
from dcs_gcs.reconstruct.diagnostics import ModelWarning, floor_warning, outside_warning
from dcs_gcs.reconstruct.spline import Spline2D
from dcs_gcs.reconstruct.temporal import SAMPLE_DT, TemporalModel, _inv_spd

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
    model: TemporalModel, t, x, y, u, v, *, on_bad: OnBad = "drop", allow_empty: bool = False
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


def _measurements(model: TemporalModel, s: SampleSet) -> tuple[np.ndarray, np.ndarray]:
    """Design rows (2N, p) and mean-subtracted measurements (2N,), u rows then v rows."""
    return model.rows(s.t, s.x, s.y), np.concatenate([s.u, s.v]) - model.mean_at(s.x, s.y)


#: Spacing given to a sample at the same time as the previous one (it adds no information
#: about a residual correlated in time).
MIN_SPACING = 1e-9


def sample_spacing(t: np.ndarray, previous: float | None = None) -> np.ndarray:
    """Each sample's spacing (N,): the time since the sample before it in time order (or
    ``previous``), :data:`~dcs_gcs.reconstruct.temporal.SAMPLE_DT` for the first; the
    batch estimate and the Kalman filter weigh samples by it."""
    t = np.asarray(t, dtype=float).ravel()
    order = np.argsort(t, kind="stable")
    ts = t[order]
    prev = np.concatenate([[np.nan if previous is None else previous], ts[:-1]])
    gaps = np.where(np.isnan(prev), SAMPLE_DT, ts - prev)
    out = np.empty_like(t)
    out[order] = np.maximum(gaps, MIN_SPACING)
    return out


@dataclass
class ReconstructionReport:
    """Reconstruction against reference snapshots.

    Errors are relative full-field errors: the grid-summed squared error over the reference
    snapshots, relative to their fluctuation energy about the POD mean. ``error_over_time``
    (T,) is normalised so that its root mean square is ``error``; ``floor`` and
    ``floor_over_time`` are the model's own floor on the same snapshots (the best any
    ``theta`` can do). ``error_map`` (ny, nx) is the RMS over time of the velocity-error
    magnitude at each cell (domain velocity units, NaN at masked cells). ``sample_span`` is
    the first and last sample time.

    ``predicted_over_time`` (T,) is the error the estimate expects of itself, *floor and
    propagated bias included*: the same estimator applied to noise-free samples of the
    reference at the same times and places (what the model's misfit does to the estimate),
    plus the noise part from the estimator's gain (:attr:`noise_over_time`: the measurement
    noise and the field between grid points, which the reference cannot replay);
    ``predicted`` its RMS. ``window`` restricts error, floor and prediction to the sampled window.
    ``warnings`` are :class:`~dcs_gcs.reconstruct.diagnostics.ModelWarning`.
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
    predicted: float | None = None
    noise_over_time: np.ndarray | None = None
    window: dict[str, Any] | None = None
    warnings: list[ModelWarning] = field(default_factory=list)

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
            "predicted": self.predicted,
            "samples": self.samples,
            "dropped": dict(self.dropped),
            "max_error_over_time": float(np.max(self.error_over_time)),
            "sample_span": None if self.sample_span is None else list(self.sample_span),
            "window": None if self.window is None else dict(self.window),
            "model": self.model,
            "warnings": [w.to_dict() for w in self.warnings],
        }

    def describe(self) -> str:
        """One line: error, prediction and floors over the record and the sampled window."""
        text = f"error {self.error:.4g} over the reference record"
        if self.predicted is not None:
            text += f" (predicted {self.predicted:.3g}"
        else:
            text += " ("
        text += f"{', ' if self.predicted is not None else ''}model floor {self.floor:.3g})"
        w = self.window
        if w is not None and w.get("error") is not None:
            text += (
                f"; {w['error']:.4g} over the sampled window [{w['span'][0]:.4g}, "
                f"{w['span'][1]:.4g}] (predicted {w['predicted']:.3g}, floor {w['floor']:.3g})"
            )
        return text


@dataclass
class MovingEstimate:
    """An estimate of a temporal model's ``theta`` from moving samples.

    ``theta`` (p,); ``covariance`` (p, p) or None (plain least squares without a noise
    level); ``method`` is ``"batch"``, ``"ridge"`` or ``"kalman"``; ``samples`` the samples
    used; ``t_span`` the first and last sample time. ``sigma`` the noise level. A Kalman
    estimate with the AR state also carries ``state`` (r,), the residual coefficients at
    ``state_time``, which fade with the model's correlation times away from it.
    """

    model: TemporalModel
    theta: np.ndarray
    covariance: np.ndarray | None
    method: str
    samples: int
    dropped: dict[str, int]
    t_span: tuple[float, float]
    sigma: float | None = None
    state: np.ndarray | None = None
    state_time: float | None = None
    used: SampleSet | None = None

    def coefficients(self, times: np.ndarray | float) -> np.ndarray:
        """POD coefficients (r, T) at ``times`` (flow time)."""
        a = self.model.coefficients(self.theta, times)
        if self.state is not None and self.state_time is not None:
            t = np.atleast_1d(np.asarray(times, dtype=float)).ravel()
            tau = np.maximum(self.model.coefficient_time_, 1e-12)
            a = a + self.state[:, None] * np.exp(-np.abs(t - self.state_time)[None] / tau[:, None])
        return a

    def field(self, times: np.ndarray | float) -> np.ndarray:
        """Snapshot rows (2n, T) at ``times``: the :class:`Snapshots` layout (u rows, v rows)."""
        m = self.model
        return m.mean_[:, None] + m.modes_ @ self.coefficients(times)

    def grids(self, times: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``u, v`` grids (T, ny, nx) at ``times`` (NaN at masked cells)."""
        return self.model.to_grid(self.field(np.atleast_1d(times)))

    def predicted_error(self, times: np.ndarray | float) -> np.ndarray | None:
        """The posterior's predicted relative error of ``theta`` (T,) at ``times``
        (normalised like the report), or None without a covariance. With a prior this
        includes the prior's shrinkage; it excludes the model floor (see the report's
        ``predicted`` for the total)."""
        if self.covariance is None:
            return None
        return _spread(self.model, self.covariance, times)

    def report(self, reference: Snapshots, chunk: int = 256) -> ReconstructionReport:
        """Compare with ``reference`` snapshots on the model's grid (all their times): one
        pass over them, a block of ``chunk`` snapshots at a time (a lazily loaded record is
        never held whole), for the error, the floor and the replayed prediction."""
        m = self.model
        if reference.shape != m.valid.shape or not np.array_equal(reference.valid, m.valid):
            raise SampleError(
                f"reference grid {reference.shape} does not match the model's {m.valid.shape}"
            )
        times = np.asarray(reference.t, dtype=float)
        replay = self._replay(reference)
        fields = [self.field] if replay is None else [self.field, replay[0].field]
        sq_err, sq_ref, cell_sq, A = _errors(reference, fields, m.mean_, m.modes_, chunk)
        T, n = times.size, reference.n_locations
        denom = np.sqrt(np.mean(sq_ref))
        per = np.sqrt(sq_err[0]) / denom if denom > 0 else np.sqrt(sq_err[0])
        floor, floor_per = m.floor_of(times, A, sq_ref)
        emap, _ = m.to_grid(np.concatenate([np.sqrt(cell_sq / T), np.zeros(n)]))
        predicted, noise = None, None
        if replay is not None and denom > 0:
            predicted, noise = self._prediction(replay[1], sq_err[1], times, denom)
        warnings = list(m.warnings_)
        if self.used is not None:
            w = outside_warning(self.used.t, (float(times[0]), float(times[-1])))
            if w is not None:
                warnings.append(w)
        window = None
        if self.samples and np.all(np.isfinite(self.t_span)):
            window = _window(self.t_span, times, sq_err[0], sq_ref, floor_per, predicted, denom)
        if predicted is not None and noise is not None:
            noise_total = float(np.sqrt(np.mean(noise**2)))
            w = floor_warning(floor, noise_total, "reference record")
            if w is not None:
                warnings.append(w)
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
            predicted=None if predicted is None else float(np.sqrt(np.mean(predicted**2))),
            noise_over_time=noise,
            window=window,
            warnings=warnings,
        )

    def _replay(self, reference: Snapshots) -> tuple[MovingEstimate, np.ndarray] | None:
        """The estimator applied to noise-free reference samples at the same times and
        places, and its gain ``(p, 2N)``; None without samples, a noise level or unknowns."""
        m, s = self.model, self.used
        if s is None or self.sigma is None or m.n_params_ == 0:
            return None
        H, _ = _measurements(m, s)
        var = m.sample_variance(s.x, s.y, self.sigma, sample_spacing(s.t))
        info = (H / var[:, None]).T @ H
        if self.method != "batch":
            info = info + np.diag(m.prior_precision_)
        cov = _inv_spd(info)
        gain = cov @ (H / var[:, None]).T  # (p, 2N)
        u_ref, v_ref = _reference_at(reference, s.t, s.x, s.y)
        z_ref = np.concatenate([u_ref, v_ref]) - m.mean_at(s.x, s.y)
        theta_ref = gain @ z_ref
        return MovingEstimate(m, theta_ref, None, self.method, s.size, {}, self.t_span), gain

    def _prediction(self, gain: np.ndarray, sq: np.ndarray, times: np.ndarray, denom: float):
        """``(predicted_over_time, noise_over_time)`` (see :class:`ReconstructionReport`)
        from the replay's ``gain`` and its squared error per snapshot ``sq`` (T,)."""
        m, s = self.model, self.used
        # the noise, and what the reference cannot replay: the field between its grid points,
        # an error at the grid's scale that a moving sensor leaves within about a cell
        spacing = sample_spacing(s.t)
        step = np.hypot(np.gradient(s.x), np.gradient(s.y)) if s.size > 1 else np.zeros(1)
        cell = min(float(np.min(np.diff(m.grid_x))), float(np.min(np.diff(m.grid_y))))
        samples_per_cell = cell / np.maximum(step, 1e-300)
        inflate = np.clip(samples_per_cell, 1.0, np.maximum(1.0, 2.0 * m.residual_time_ / spacing))
        unseen = self.sigma**2 + m.subgrid_at(s.x, s.y) * np.concatenate([inflate, inflate])
        noise_cov = (gain * unseen) @ gain.T
        noise = _spread(m, noise_cov, times) * np.sqrt(m.fluctuation_energy_) / denom
        bias = np.sqrt(sq) / denom
        return np.sqrt(bias**2 + noise**2), noise


def _spread(model: TemporalModel, covariance: np.ndarray, times) -> np.ndarray:
    """RMS relative field error (T,) of ``theta`` errors with ``covariance`` at ``times``."""
    G = model.design(times)
    var = np.einsum("tkp,pq,tkq->t", G, covariance, G)
    return np.sqrt(np.maximum(var, 0.0) / model.fluctuation_energy_)


def _errors(reference: Snapshots, field_fns, mean: np.ndarray, modes: np.ndarray, chunk: int):
    """In one pass over ``reference`` (blocks of ``chunk`` snapshots): the squared error
    per snapshot of each of ``field_fns`` ``(len, T)``, the fluctuation about ``mean`` (T,),
    the first field's squared error per cell (n,) and the coefficients ``(r, T)`` in
    ``modes`` about ``mean`` (the floor's, :meth:`TemporalModel.floor_of`)."""
    times = np.asarray(reference.t, dtype=float)
    T, n = times.size, reference.n_locations
    sq_err, sq_ref = np.empty((len(field_fns), T)), np.empty(T)
    cell_sq = np.zeros(n)
    A = np.empty((modes.shape[1], T))
    at_mean = modes.T @ mean
    for sl, X in reference.column_blocks(chunk):  # X (2n, t)
        for i, field_fn in enumerate(field_fns):
            diff = field_fn(times[sl]) - X
            sq_err[i, sl] = np.sum(diff**2, axis=0)
            if i == 0:
                cell_sq += np.sum(diff[:n] ** 2 + diff[n:] ** 2, axis=1)
        sq_ref[sl] = np.sum((X - mean[:, None]) ** 2, axis=0)
        A[:, sl] = modes.T @ X - at_mean[:, None]
    return sq_err, sq_ref, cell_sq, A


def _window(span, times, sq_err, sq_ref, floor_per, predicted, denom) -> dict[str, Any]:
    """Error, floor and prediction over the reference snapshots in the sampled window."""
    inside = (times >= span[0] - 1e-12) & (times <= span[1] + 1e-12)
    out: dict[str, Any] = {"span": [float(span[0]), float(span[1])], "snapshots": int(inside.sum())}
    if not inside.any() or not denom > 0:
        out.update(error=None, floor=None, predicted=None)
        return out
    e_w = float(np.mean(sq_ref[inside]))
    scale = denom**2 / e_w if e_w > 0 else 0.0
    out["error"] = float(np.sqrt(np.mean(sq_err[inside]) / e_w)) if e_w > 0 else 0.0
    out["floor"] = float(np.sqrt(np.mean(floor_per[inside] ** 2) * scale))
    out["predicted"] = (
        None if predicted is None else float(np.sqrt(np.mean(predicted[inside] ** 2) * scale))
    )
    return out


#: Most bytes of reference snapshots (u and v, float64) :func:`_reference_at` reads at once:
#: samples spanning more snapshots are taken in windows of snapshots.
REFERENCE_BYTES = 64 << 20
#: Snapshots a window of :func:`_reference_at` reaches beyond its samples on each side.
MARGIN = 3
#: Samples :func:`_reference_at` evaluates at once in a window (each at every snapshot).
SAMPLE_BATCH = 4096


def _reference_at(reference: Snapshots, t, x, y) -> tuple[np.ndarray, np.ndarray]:
    """The reference's u, v at samples: bicubic splines in space (the models' splines) and a
    cubic spline in time through the snapshots the samples span, :data:`MARGIN` more on each
    side; masked cells count as 0, times outside the record take its nearest end.

    Samples spanning more snapshots than :data:`REFERENCE_BYTES` hold are taken in windows
    of that many (each window's spline through its own snapshots and margins), so that a
    long path over a record larger than memory reads a window at a time; a window's spline
    differs from one through the whole span by the end effect of a not-a-knot spline
    :data:`MARGIN` snapshots away, the order of the interpolation error itself.
    """
    rt = np.asarray(reference.t, dtype=float)
    t = np.clip(np.asarray(t, dtype=float), rt[0], rt[-1])
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    frame_bytes = 2 * 8 * reference.valid.size
    span = max(int(REFERENCE_BYTES // frame_bytes) - 2 * MARGIN, 1)  # snapshots per window
    at = np.searchsorted(rt, t)
    window = (at - at.min()) // span if at.size else at
    u, v = np.empty(t.size), np.empty(t.size)
    for w in np.unique(window):
        pick = np.flatnonzero(window == w)
        u[pick], v[pick] = _reference_window(reference, rt, t[pick], x[pick], y[pick])
    return u, v


def _reference_window(reference: Snapshots, rt, t, x, y) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_reference_at` of samples within one window (``t`` clamped to the record)."""
    from scipy.interpolate import BSpline, make_interp_spline

    lo = max(int(np.searchsorted(rt, t.min())) - MARGIN, 0)
    hi = min(int(np.searchsorted(rt, t.max())) + MARGIN, rt.size - 1)
    K = hi - lo + 1
    vals = np.concatenate(reference.frames(np.arange(lo, hi + 1)))
    spline = Spline2D.interpolate(
        np.asarray(reference.x, float),
        np.asarray(reference.y, float),
        np.transpose(np.nan_to_num(vals, nan=0.0), (2, 1, 0)),  # (nx, ny, 2K)
    )
    xs = np.clip(x, reference.x[0], reference.x[-1])
    ys = np.clip(y, reference.y[0], reference.y[-1])
    out = np.empty((2, t.size))
    for first in range(0, t.size, SAMPLE_BATCH):
        b = slice(first, first + SAMPLE_BATCH)
        tb = t[b]
        at = spline(xs[b], ys[b]).reshape(tb.size, 2, K)  # every sample at every snapshot
        if K == 1:
            out[:, b] = at[:, :, 0].T
            continue
        ts = make_interp_spline(rt[lo : hi + 1], np.moveaxis(at, 2, 0), k=min(3, K - 1))
        B = BSpline.design_matrix(tb, ts.t, ts.k).tocoo()  # (N, K') four entries a row
        for comp in (0, 1):
            c = ts.c[:, :, comp]  # (K', N)
            out[comp, b] = np.bincount(B.row, B.data * c[B.col, B.row], minlength=tb.size)
    return out[0], out[1]


def reconstruct_batch(
    model: TemporalModel,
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

    With ``sigma``, every measurement is weighted by its effective noise variance
    (:meth:`~dcs_gcs.reconstruct.temporal.TemporalModel.sample_variance`: the noise plus
    the model's residual, correlated over its time scale, at the samples' spacing).
    ``ridge=False``: (weighted) least squares (minimum-norm if under-determined); its
    covariance uses ``sigma`` if given, else the residual's noise estimate (None if there
    are no spare equations). ``ridge=True``: the MAP estimate under the model's prior
    ``N(0, diag(1 / prior_precision_))`` and that noise (``sigma`` required), exactly what
    :class:`KalmanReconstructor` reaches without process noise.
    """
    s = clean_samples(model, t, x, y, u, v, on_bad=on_bad)
    H, z = _measurements(model, s)
    p = model.n_params_
    if ridge:
        if sigma is None or not sigma > 0:
            raise ValueError("ridge regression needs the noise level sigma > 0")
        var = model.sample_variance(s.x, s.y, sigma, sample_spacing(s.t))
        info = (H / var[:, None]).T @ H + np.diag(model.prior_precision_)
        cov = _inv_spd(info)
        theta = cov @ ((H / var[:, None]).T @ z)
        method = "ridge"
    else:
        scale = np.ones(z.size)
        if sigma is not None and sigma > 0:
            scale = 1 / np.sqrt(model.sample_variance(s.x, s.y, sigma, sample_spacing(s.t)))
        Hs, zs = H * scale[:, None], z * scale
        theta, _, rank, _ = np.linalg.lstsq(Hs, zs, rcond=None)
        dof = H.shape[0] - p
        cov = None
        if sigma is not None and sigma > 0 and rank == p:
            cov = _inv_spd(Hs.T @ Hs)
        elif sigma is None and dof > 0 and rank == p:
            sigma = float(np.sqrt(np.sum((H @ theta - z) ** 2) / dof))
            cov = _inv_spd(H.T @ H) * sigma**2
        method = "batch"
    return MovingEstimate(
        model,
        theta,
        cov,
        method,
        s.size,
        s.dropped,
        (float(s.t.min()), float(s.t.max())),
        sigma,
        used=s,
    )


class KalmanReconstructor:
    """Causal Kalman filter on a temporal model's ``theta``, and the AR state of its residual.

    Parameters
    ----------
    model
        A fitted temporal model.
    sigma
        Measurement noise (domain velocity units, each of u and v).
    process_noise
        ``None`` (default): the AR state. What no frequency explains, the misfit of each
        coefficient, is a state of its own: an exponentially correlated (AR(1)) process per
        mode with the variance and correlation time measured on the reference
        (``coefficient_residual_``, ``coefficient_time_``). The filter follows it near the
        samples; away from them it fades to zero. Measurements then carry only the field
        beyond the modes as correlated noise. ``0``: ``theta`` constant, no AR state, and
        the filter equals the ridge batch estimate. ``> 0``: ``theta`` a random walk whose
        covariance grows by ``process_noise`` times the prior covariance per unit flow time
        (forgetting old samples), without the AR state.
    on_bad
        How :meth:`update` treats non-finite or out-of-domain samples (``"drop"``: counted in
        :attr:`dropped`; ``"raise"``: :class:`SampleError`).

    The state starts at the prior (mean 0, covariance ``diag(1 / prior_precision_)``).
    Samples within a batch are fused in time order; a sample older than the last one fused
    gets no prediction step. Each sample's noise is the model's effective variance at its
    spacing from the previous sample (:func:`sample_spacing`), as in the batch estimate.
    """

    def __init__(
        self,
        model: TemporalModel,
        sigma: float,
        process_noise: float | None = None,
        on_bad: OnBad = "drop",
    ):
        if not sigma > 0:
            raise ValueError(f"sigma must be positive, got {sigma}")
        if process_noise is not None and process_noise < 0:
            raise ValueError(f"process_noise must be >= 0, got {process_noise}")
        self.model = model
        self.sigma = float(sigma)
        self.process_noise = process_noise
        self.ar = process_noise is None and bool(np.any(model.coefficient_residual_ > 0))
        self.on_bad = on_bad
        self.reset()

    def reset(self) -> None:
        """Back to the prior, no samples."""
        m = self.model
        p, r = m.n_params_, m.r_ if self.ar else 0
        self.theta = np.zeros(p + r)
        cov = np.concatenate([1.0 / m.prior_precision_, m.coefficient_residual_[:r]])
        self.covariance = np.diag(cov)
        self.samples = 0
        self.dropped = {"non_finite": 0, "outside": 0}
        self.t_last: float | None = None
        self._t_first: float | None = None
        self._used: list[SampleSet] = []

    def update(self, t, x, y, u, v) -> KalmanReconstructor:
        """Fuse one sample (scalars) or a batch (arrays (N,)); returns self."""
        m = self.model
        s = clean_samples(m, t, x, y, u, v, on_bad=self.on_bad, allow_empty=True)
        for key, count in s.dropped.items():
            self.dropped[key] += count
        if s.size == 0:
            return self
        order = np.argsort(s.t, kind="stable")
        s = SampleSet(*(a[order] for a in (s.t, s.x, s.y, s.u, s.v)), dropped=s.dropped)
        self._used.append(s)
        H, z = _measurements(m, s)
        n = s.size
        if self.ar:
            H = np.hstack([H, m.modes_at(s.x, s.y)])
        spacing = sample_spacing(s.t, self.t_last)
        if self.ar:
            var = np.concatenate(
                [self._ar_variance(s, spacing, 0), self._ar_variance(s, spacing, 1)]
            )
        else:
            var = (
                np.concatenate(
                    [
                        m.sample_variance(s.x[[i]], s.y[[i]], self.sigma, spacing[i])
                        for i in range(n)
                    ]
                )
                .reshape(n, 2)
                .T.ravel()
            )
        if self.process_noise == 0:
            self._fuse(H, z, var)
        else:
            for i in range(n):
                if self.t_last is not None and s.t[i] > self.t_last:
                    self._predict(float(s.t[i] - self.t_last))
                self._fuse(H[[i, n + i]], z[[i, n + i]], var[[i, n + i]])
                ti = float(s.t[i])
                self.t_last = ti if self.t_last is None else max(self.t_last, ti)
        self.samples += n
        self.t_last = float(s.t[-1]) if self.t_last is None else max(self.t_last, float(s.t[-1]))
        t0 = float(s.t[0])
        self._t_first = t0 if self._t_first is None else min(self._t_first, t0)
        return self

    def _ar_variance(self, s: SampleSet, spacing: np.ndarray, component: int) -> np.ndarray:
        """Noise of u (0) or v (1) rows with the AR state: sigma plus the truncation, inflated
        by its correlation at each sample's spacing."""
        m = self.model
        n = s.size
        trunc = m.truncation_at(s.x, s.y)[component * n : (component + 1) * n]
        inflate = np.maximum(1.0, 2.0 * m.residual_time_ / spacing)
        return self.sigma**2 + trunc * inflate

    def _predict(self, dt: float) -> None:
        P = self.covariance
        m = self.model
        p = m.n_params_
        if self.ar:
            phi = np.exp(-dt / np.maximum(m.coefficient_time_, 1e-12))
            self.theta[p:] *= phi
            P[p:, :] *= phi[:, None]
            P[:, p:] *= phi[None, :]
            idx = np.arange(p, p + m.r_)
            P[idx, idx] += m.coefficient_residual_ * (1 - phi**2)
        elif self.process_noise:
            grow = self.process_noise * dt
            P[np.diag_indices(p)] += grow / m.prior_precision_

    def _fuse(self, H: np.ndarray, z: np.ndarray, var: np.ndarray) -> None:
        P = self.covariance
        innovation = z - H @ self.theta
        if H.shape[0] < H.shape[1]:  # gain form with a Joseph update
            S = H @ P @ H.T + np.diag(var)
            K = np.linalg.solve(S, H @ P).T
            IKH = np.eye(P.shape[0]) - K @ H
            self.covariance = IKH @ P @ IKH.T + (K * var) @ K.T
            self.theta = self.theta + K @ innovation
        else:  # information form
            Hw = H / var[:, None]
            info = _inv_spd(P) + Hw.T @ H
            self.covariance = _inv_spd(info)
            self.theta = self.theta + self.covariance @ (Hw.T @ innovation)
        self.covariance = (self.covariance + self.covariance.T) / 2

    @property
    def estimate(self) -> MovingEstimate:
        """The current estimate (a copy)."""
        span = (self._t_first, self.t_last) if self.samples else (float("nan"), float("nan"))
        p = self.model.n_params_
        used = None
        if self._used:
            used = SampleSet(
                *(np.concatenate([getattr(u, k) for u in self._used]) for k in "txyuv")
            )
        return MovingEstimate(
            self.model,
            self.theta[:p].copy(),
            self.covariance[:p, :p].copy(),
            "kalman",
            self.samples,
            dict(self.dropped),
            span,
            self.sigma,
            state=self.theta[p:].copy() if self.ar else None,
            state_time=self.t_last if self.ar else None,
            used=used,
        )
