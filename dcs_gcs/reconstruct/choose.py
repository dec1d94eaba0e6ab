"""The temporal model chosen by the data: :func:`fit_temporal_model`, the one entry point.

Every front end (planner, post-flight review, TUI, MAVProxy) builds its model here::

    model = fit_temporal_model(pod, snapshots, period=spec.flow.period or flow.period)

1. **Frequencies.** Estimated from the reference POD coefficients (greedy periodogram refined
   jointly by variable projection, :mod:`~dcs_gcs.reconstruct.frequencies`), or, with a known
   ``period``, its harmonics; each keeps its spectral mode shape
   (:class:`~dcs_gcs.reconstruct.SpectralModel`).
2. **Size by cross-validation on held-out time windows.** The record is cut into ``folds``
   contiguous windows; for each, frequencies and shapes are estimated again on the rest of the
   record, the amplitudes fitted there, and the window's coefficients predicted. The
   cross-validated error of ``r`` modes and the first ``F`` frequencies is the relative
   full-field error of those predictions over all windows (POD truncation included); to it
   the noise part of the estimate from a typical path is added in quadrature (the finer the
   model, the more unknowns the samples must determine). ``F`` is the smallest whose total
   is within :data:`F_TOLERANCE` of the best of any size, ``r`` the smallest within
   :data:`R_TOLERANCE` of the best at that ``F`` (modes cost no unknowns in this model, only
   computation, so fewer is chosen when they add nothing). A frequency model is kept only if
   it predicts held-out windows better than the mean does.
3. **Short records.** With too few snapshots for the modes asked for, the modes are capped at
   what the snapshots hold; with too few for any frequency estimate (or when no frequency
   model predicts held-out windows), the :class:`~dcs_gcs.reconstruct.PersistenceModel`
   (coefficients constant over the sampled window) is fitted. Each case is a
   :class:`~dcs_gcs.reconstruct.diagnostics.ModelWarning` in the model's ``warnings_``, as is
   a record holding fewer than two cycles of the slowest frequency.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dcs_gcs.flow import Snapshots
from dcs_gcs.pod import POD
from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.reconstruct.diagnostics import ModelWarning, cycles_warning
from dcs_gcs.reconstruct.frequencies import (
    estimate_frequencies,
    fit_amplitudes,
    harmonic_frequencies,
)
from dcs_gcs.reconstruct.spectral import PersistenceModel, SpectralModel
from dcs_gcs.reconstruct.temporal import (
    SAMPLE_DT,
    TemporalModel,
    reference_rms,
    trapezoid_weights,
)

#: Measurement noise the sizing assumes when none is given, as a fraction of the velocity RMS.
DEFAULT_NOISE = 0.01
#: Most modes a model uses (fewer when the snapshots or the POD hold fewer).
MAX_MODES = 24
#: Most frequencies considered (each costs two unknowns).
MAX_FREQUENCIES = 16
#: Modes whose coefficients the frequency search reads (the most energetic ones).
SEARCH_MODES = 12
#: Cross-validation folds (contiguous held-out windows).
FOLDS = 5
#: Fewest snapshots for a frequency estimate with cross-validation.
MIN_SNAPSHOTS = 12
#: A size within this fraction of the best cross-validated error counts as good as the best.
F_TOLERANCE = 0.05
R_TOLERANCE = 0.20
#: A frequency model must predict held-out windows this much better than the mean.
USEFUL = 0.9
#: Relative damping of the cross-validation fits' normal equations.
DAMPING = 1e-8
#: Singular values below this fraction of the first are unresolved (their modes are rounding).
RESOLVED = 1e-10


@dataclass
class CrossValidation:
    """The cross-validation that chose a model's size.

    ``errors`` (len(modes), F + 1): the cross-validated relative error of ``modes[i]`` modes
    with the first ``j`` frequencies (column 0: none, the mean); ``estimation`` (F + 1,) the
    noise part of the expected error of each ``F`` for the sizing design (None without one);
    ``chosen`` ``(r, F)``.
    """

    folds: int
    modes: list[int]
    errors: np.ndarray
    chosen: tuple[int, int]
    seconds: float
    frequencies: list[float] = field(default_factory=list)
    estimation: np.ndarray | None = None

    @property
    def error(self) -> float:
        """The chosen model's cross-validated error."""
        i = self.modes.index(self.chosen[0])
        return float(self.errors[i, self.chosen[1]])

    def to_dict(self) -> dict[str, Any]:
        return {
            "folds": self.folds,
            "modes": list(self.modes),
            "errors": np.where(np.isfinite(self.errors), self.errors, -1.0).tolist(),
            "chosen": list(self.chosen),
            "error": self.error,
            "seconds": self.seconds,
            "frequencies": list(self.frequencies),
            "estimation": None if self.estimation is None else self.estimation.tolist(),
        }


def fit_temporal_model(
    pod: POD,
    snapshots: Snapshots,
    period: float | None = None,
    *,
    modes: int | None = None,
    max_frequencies: int = MAX_FREQUENCIES,
    folds: int = FOLDS,
    prior_scale: float = 1.0,
    noise: float | None = None,
    design: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    progress: ProgressFn | None = None,
) -> TemporalModel:
    """The temporal model of ``snapshots`` (described by the fitted ``pod``), its size chosen
    by cross-validation (see the module docstring).

    ``period`` (flow time) is the flow's known period (None: frequencies estimated);
    ``modes`` caps the modes (None: :data:`MAX_MODES`); ``max_frequencies`` the frequencies.
    Each size is judged by its total expected error: the cross-validated error and the noise
    part of the unknowns' estimate from a sampling ``design`` ``(t, x, y)`` with measurement
    ``noise`` sigma (:func:`_estimation_by_size`), so modes and frequencies finer than the
    noise lets the samples resolve are not used. ``noise`` defaults to the package's 1 % of
    the velocity RMS, ``design`` to :func:`default_design`: with both defaults the model
    depends on the flow only (what :mod:`dcs_gcs.analysis` uses).
    Returns a :class:`SpectralModel` or a :class:`PersistenceModel` with ``warnings_`` and
    ``cross_validation_`` set.
    """
    if period is not None and not (np.isfinite(period) and period > 0):
        raise ValueError(f"period must be a positive number, got {period!r}")
    started = time.perf_counter()
    problem = pod.mismatch(snapshots)  # the reference is read through its POD from here on
    if problem is not None:
        raise ValueError(problem)
    times = np.asarray(snapshots.t, dtype=float)
    T = times.size
    warnings: list[ModelWarning] = []
    s = pod.singular_values_
    resolved = int(np.sum(s > RESOLVED * s[0])) if s.size and s[0] > 0 else 0
    asked = MAX_MODES if modes is None else int(modes)
    k = max(1, min(asked, pod.modes_.shape[1], max(resolved, 1), max(T - 1, 1)))
    if modes is not None and modes > min(T - 1, pod.modes_.shape[1]):
        warnings.append(
            ModelWarning(
                "short-record",
                f"{modes} modes asked for, but {T} snapshots hold at most {max(T - 1, 1)} "
                f"(and the POD keeps {pod.modes_.shape[1]}): using {k}",
                {"asked": int(modes), "snapshots": T, "modes": k},
            )
        )
    report(progress, 0, folds + 2, "temporal model: frequencies")
    A, energy = pod.coefficients_[:k], pod.snapshot_energy_  # (k, T), (T,)
    rms = reference_rms(pod)
    steady = pod.total_energy_ <= 1e-24 * max(1.0, pod.modes_.shape[0] * T * rms**2)
    if resolved == 0 or steady:  # a steady field: nothing varies
        model = SpectralModel(prior_scale).fit(pod, snapshots, 1, np.zeros(0))
        model.warnings_ = warnings
        return model
    F_cap = min(max_frequencies, max((T - 3) // 2, 0))
    if T < MIN_SNAPSHOTS or F_cap < 1:
        warnings.append(
            ModelWarning(
                "short-record",
                f"{T} snapshots over {times[-1] - times[0]:.4g} are too few to estimate any "
                f"frequency (at least {MIN_SNAPSHOTS} are needed): the coefficients are held "
                "constant over the sampled window (persistence), and the reconstruction is "
                "trusted there only",
                {"snapshots": T, "needed": MIN_SNAPSHOTS},
            )
        )
        return _persistence(pod, snapshots, k, prior_scale, warnings)

    def frequencies_of(t, a):
        if period is not None:
            return harmonic_frequencies(t, a, period, F_cap)
        return estimate_frequencies(t, a[:SEARCH_MODES], F_cap)

    omegas = frequencies_of(times, A)
    cv = _cross_validate(times, A, energy, frequencies_of, F_cap, folds, progress)
    cv.frequencies = omegas.tolist()
    cv.errors = cv.errors[:, : omegas.size + 1]  # sizes the whole record supports
    if noise is None:
        noise = DEFAULT_NOISE * rms
    if design is None:
        design = default_design(snapshots)
    if noise > 0 and omegas.size:
        cv.estimation = _estimation_by_size(pod, snapshots, A, omegas, noise, design, prior_scale)
    cv.chosen = _choose(cv.errors, cv.estimation)
    r, F = cv.chosen
    if F == 0 or cv.error > USEFUL:
        warnings.append(
            ModelWarning(
                "short-record",
                f"no frequency model predicts held-out parts of the {T}-snapshot record better "
                f"than the mean (cross-validated error {cv.error:.3g}): the coefficients are "
                "held constant over the sampled window (persistence)",
                {"snapshots": T, "cv_error": cv.error},
            )
        )
        model = _persistence(pod, snapshots, k, prior_scale, warnings)
        model.cross_validation_ = cv
        return model
    report(progress, folds + 1, folds + 2, "temporal model: fit")
    model = SpectralModel(prior_scale).fit(pod, snapshots, r, omegas[:F], period)
    w = cycles_warning(model.frequencies_, model.record_)
    if w is not None:
        warnings.append(w)
    model.warnings_ = warnings
    cv.seconds = time.perf_counter() - started
    model.cross_validation_ = cv
    report(progress, folds + 2, folds + 2, "temporal model: done")
    return model


def default_design(snapshots: Snapshots, samples: int = 2000) -> tuple[np.ndarray, ...]:
    """A sensor crossing the domain's diagonal over the first quarter of the record, sampled
    every :data:`~dcs_gcs.reconstruct.temporal.SAMPLE_DT` (at most ``samples`` samples): the
    path sizes are judged by when no planned one is known."""
    t = np.asarray(snapshots.t, dtype=float)
    duration = 0.25 * float(t[-1] - t[0])
    n = int(np.clip(duration / SAMPLE_DT, 2, samples))
    s = np.linspace(0.0, 1.0, n)
    x, y = np.asarray(snapshots.x, float), np.asarray(snapshots.y, float)
    return t[0] + s * duration, x[0] + s * (x[-1] - x[0]), y[0] + s * (y[-1] - y[0])


def _persistence(pod, snapshots, k, prior_scale, warnings) -> PersistenceModel:
    model = PersistenceModel(prior_scale).fit(pod, snapshots, k)
    model.warnings_ = warnings
    return model


def _cross_validate(times, A, energy, frequencies_of, F_max, folds, progress) -> CrossValidation:
    """Cross-validated errors of every ``(r, F)`` (see the module docstring)."""
    started = time.perf_counter()
    k, T = A.shape
    folds = max(2, min(folds, T // 4))
    edges = np.linspace(0, T, folds + 1).round().astype(int)
    err = np.zeros((k, F_max + 1))
    total = 0.0
    for i in range(folds):
        report(progress, 1 + i, folds + 2, f"temporal model: cross-validation {i + 1}/{folds}")
        held = np.zeros(T, bool)
        held[edges[i] : edges[i + 1]] = True
        train = ~held
        fl = float(np.sum(energy[held]))
        total += fl
        err[:, 0] += fl
        om = frequencies_of(times[train], A[:, train])
        F = om.size
        if F == 0:
            err[:, 1:] += fl
            continue
        C = fit_amplitudes(times[train], A[:, train], om)  # (2F + 1, k)
        S = (C[1::2] - 1j * C[2::2]).T  # (k, F) spectral shapes
        S = np.repeat(S, 2, axis=1)
        S[:, 1::2] *= -1j  # columns psi, -i psi
        wc = np.repeat(om, 2)
        Atr = A[:, train] - C[0][:, None]  # about the fit's constant (the model's mean)
        Aw = A[:, held] - C[0][:, None]
        Gtr = np.real(S[None] * np.exp(1j * np.outer(times[train], wc))[:, None, :])  # (T, k, p)
        Gw = np.real(S[None] * np.exp(1j * np.outer(times[held], wc))[:, None, :])
        N = np.cumsum(np.einsum("tkp,tkq->kpq", Gtr, Gtr), axis=0)  # (k, p, p) cumulative in r
        c = np.cumsum(np.einsum("tkp,kt->kp", Gtr, Atr), axis=0)
        Nw = np.cumsum(np.einsum("tkp,tkq->kpq", Gw, Gw), axis=0)
        cw = np.cumsum(np.einsum("tkp,kt->kp", Gw, Aw), axis=0)
        # fl - sum_{k<r} A^2 is the window's energy beyond r modes; plus the misfit within
        base = fl - np.cumsum(np.sum(A[:, held] ** 2, axis=1)) + np.cumsum(np.sum(Aw**2, axis=1))
        for f in range(1, F_max + 1):
            p = 2 * min(f, F)
            for r in range(k):
                # damped relative to each column's own scale: nearly collinear frequencies
                # cannot blow up, weak but resolved ones are not shrunk
                Nr = N[r, :p, :p]
                damp = DAMPING * np.diag(np.diag(Nr)) + 1e-300 * np.eye(p)
                theta = np.linalg.solve(Nr + damp, c[r, :p])
                e = base[r] - 2 * theta @ cw[r, :p] + theta @ Nw[r, :p, :p] @ theta
                err[r, f] += max(e, 0.0)
    errors = np.sqrt(err / total) if total > 0 else np.zeros_like(err)
    return CrossValidation(
        folds=folds,
        modes=list(range(1, k + 1)),
        errors=errors,
        chosen=(1, 0),
        seconds=time.perf_counter() - started,
    )


def _choose(errors: np.ndarray, estimation: np.ndarray | None) -> tuple[int, int]:
    """``(r, F)``: the fewest frequencies within :data:`F_TOLERANCE` of the best total, then
    the fewest modes within :data:`R_TOLERANCE` of the best at that ``F``. The total is the
    cross-validated error, with ``estimation`` (F + 1,) added in quadrature when given."""
    total = errors if estimation is None else np.hypot(errors, estimation[None, :])
    best = float(total.min())
    by_f = total.min(axis=0)
    F = int(np.flatnonzero(by_f <= best * (1 + F_TOLERANCE) + 1e-15)[0])
    col = total[:, F]
    r = int(np.flatnonzero(col <= col.min() * (1 + R_TOLERANCE) + 1e-15)[0]) + 1
    return r, F


def _estimation_by_size(pod, snapshots, A, omegas, noise, design, prior_scale) -> np.ndarray:
    """The noise part of the expected error over the record (F + 1,) for the first ``F``
    frequencies (all the modes of ``A``), sampled along ``design`` ``(t, x, y)`` every
    :data:`~dcs_gcs.reconstruct.temporal.SAMPLE_DT` with noise ``noise``; modes read at the
    nearest grid cell (a sizing estimate, not the model's E)."""
    t, x, y = (np.atleast_1d(np.asarray(a, dtype=float)).ravel() for a in design)
    times = np.asarray(snapshots.t, dtype=float)
    k = A.shape[0]
    ix = np.abs(np.asarray(snapshots.x)[None, :] - x[:, None]).argmin(axis=1)
    iy = np.abs(np.asarray(snapshots.y)[None, :] - y[:, None]).argmin(axis=1)
    loc = np.full(snapshots.valid.size, -1)
    loc[snapshots.cells] = np.arange(snapshots.n_locations)
    where = loc[iy * snapshots.shape[1] + ix]
    keep = where >= 0
    if keep.sum() < 2:
        return np.zeros(omegas.size + 1)
    t, where = t[keep], where[keep]
    n = snapshots.n_locations
    phi = np.concatenate([pod.modes_[where, :k], pod.modes_[n + where, :k]])  # (2N, k)
    C = fit_amplitudes(times, A, omegas)
    psi = (C[1::2] - 1j * C[2::2]).T  # (k, F)
    amp = np.maximum(np.linalg.norm(psi, axis=0), 1e-300)
    S = np.repeat(psi / amp, 2, axis=1)
    S[:, 1::2] *= -1j
    wc = np.repeat(omegas, 2)
    std = np.repeat(prior_scale * amp / np.sqrt(2), 2)
    tt = np.concatenate([t, t])
    H = np.real((phi @ S) * np.exp(1j * np.outer(tt, wc)))  # (2N, 2F)
    w = np.concatenate([trapezoid_weights(t)] * 2) / (noise**2 * SAMPLE_DT)
    M = (H * w[:, None]).T @ H
    G = np.real(S[None] * np.exp(1j * np.outer(times, wc))[:, None, :])  # (T, k, 2F)
    Q = np.einsum("tkp,tkq->pq", G, G) / times.size
    e = float(np.mean(np.sum(A**2, axis=0)))
    out = [0.0]
    for F in range(1, omegas.size + 1):
        p = 2 * F
        try:
            cov = np.linalg.inv(M[:p, :p] + np.diag(1 / std[:p] ** 2))
        except np.linalg.LinAlgError:  # e.g. a period far longer than the record: these
            out.append(np.inf)  # frequencies cannot be told from the mean by this path
            continue
        out.append(float(np.sqrt(max(np.trace(Q[:p, :p] @ cov), 0.0) / e)) if e > 0 else 0.0)
    return np.asarray(out)
