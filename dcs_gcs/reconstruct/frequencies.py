"""The frequencies of a flow, found in its POD coefficients (none assumed).

:func:`estimate_frequencies` builds a nested sequence of angular frequencies greedily: at each
step the peak of the summed power spectrum of the coefficients' residual (what the frequencies
found so far leave) is added, refined alone, then *all* frequencies are refined jointly by
variable projection (the amplitudes are eliminated by least squares and the frequencies
minimise what is left, Golub and Pereyra 1973, with Kaufman's Jacobian). Harmonics and
combination tones come out as frequencies of their own when they carry energy; nothing about
them is assumed. A peak whose refinement merges two frequencies (closer than a quarter of
the record's resolution ``2 pi / span``: the record cannot tell them apart) is skipped, and
the search ends when a frequency would remove a negligible share of the energy
(:data:`NEGLIGIBLE`).

:func:`harmonic_frequencies` is the periodic special case: the period is known, the candidates
are its harmonics, and the greedy step picks the harmonic that removes most residual energy.

Both return the frequencies in the order they were found, so the first ``F`` of them are the
``F``-frequency model (:func:`dcs_gcs.reconstruct.fit_temporal_model` chooses ``F`` by
cross-validation).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

#: Zero padding of the periodogram (times the record length).
PADDING = 8
#: A frequency that removes less than this fraction of the coefficients' energy ends the
#: search (its share of a relative error is below 1e-5).
NEGLIGIBLE = 1e-10


def trig_design(t: np.ndarray, omegas: np.ndarray, constant: bool = True) -> np.ndarray:
    """``[1, cos(w_1 t), sin(w_1 t), ..., cos(w_F t), sin(w_F t)]`` shaped ``(T, 2F (+1))``."""
    t = np.asarray(t, dtype=float)
    phase = np.outer(t, np.asarray(omegas, dtype=float))
    cols = np.empty((t.size, 2 * phase.shape[1]))
    cols[:, 0::2] = np.cos(phase)
    cols[:, 1::2] = np.sin(phase)
    return np.column_stack([np.ones(t.size), cols]) if constant else cols


def fit_amplitudes(t: np.ndarray, A: np.ndarray, omegas: np.ndarray) -> np.ndarray:
    """Least-squares coefficients ``(2F + 1, k)`` of ``A`` (k, T) in :func:`trig_design`."""
    B = trig_design(t, omegas)
    return np.linalg.lstsq(B, A.T, rcond=None)[0]


def residual(t: np.ndarray, A: np.ndarray, omegas: np.ndarray) -> np.ndarray:
    """``A`` (k, T) minus its least-squares fit at ``omegas``."""
    B = trig_design(t, omegas)
    return A - (B @ np.linalg.lstsq(B, A.T, rcond=None)[0]).T


def _varpro(
    t: np.ndarray, A: np.ndarray, omegas: np.ndarray, bounds, max_nfev: int = 12
) -> np.ndarray:
    """Frequencies minimising the projected residual ``||(I - P(w)) A^T||``, from ``omegas``."""
    t = np.asarray(t, dtype=float)
    tc = t - t.mean()  # centred time: better conditioned derivatives

    def parts(w):
        B = trig_design(tc, w)
        Q, R = np.linalg.qr(B)
        C = np.linalg.solve(R, Q.T @ A.T) if R.size else np.zeros((0, A.shape[0]))
        Rm = A.T - B @ C  # (T, k)
        return B, Q, C, Rm

    def fun(w):
        return parts(w)[3].ravel()

    def jac(w):
        _, Q, C, _ = parts(w)
        J = np.empty((t.size * A.shape[0], w.size))
        for j, wj in enumerate(w):
            # d B / d w_j touches columns 2j + 1 (cos) and 2j + 2 (sin)
            dB = np.column_stack([-tc * np.sin(wj * tc), tc * np.cos(wj * tc)])
            D = dB @ C[[2 * j + 1, 2 * j + 2]]  # (T, k)
            J[:, j] = -(D - Q @ (Q.T @ D)).ravel()  # Kaufman: -P_perp dB C
        return J

    lo, hi = bounds
    w0 = np.clip(np.asarray(omegas, dtype=float), lo, hi)
    sol = least_squares(fun, w0, jac=jac, bounds=(lo, hi), x_scale="jac", max_nfev=max_nfev)
    return sol.x


def _refine_one(t, A, found: list[float], w0: float, bounds, width: float) -> float:
    """The new frequency alone refined (the others fixed): bounded 1-D minimisation of the
    least-squares residual within half a resolution width of the periodogram's peak."""
    from scipy.optimize import minimize_scalar

    lo, hi = max(bounds[0], w0 - 0.5 * width), min(bounds[1], w0 + 0.5 * width)
    if not hi > lo:
        return w0
    others = np.array(found)

    def res(w):
        return float(np.sum(residual(t, A, np.append(others, w)) ** 2))

    opt = minimize_scalar(res, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6 * width})
    return float(opt.x)


def _periodogram_peak(t: np.ndarray, R: np.ndarray, lo: float, hi: float, taken) -> float | None:
    """Angular frequency of the largest peak of the summed power of ``R`` (k, T) in
    ``[lo, hi]``, away from the ``taken`` ones (within one resolution width)."""
    span = float(t[-1] - t[0])
    T = t.size
    uniform = np.linspace(t[0], t[-1], T)
    if np.allclose(np.diff(t), span / (T - 1), rtol=1e-6, atol=0):
        Ru = R
    else:
        Ru = np.array([np.interp(uniform, t, row) for row in R])
    Ru = Ru - Ru.mean(axis=1, keepdims=True)
    nfft = PADDING * T
    power = np.sum(np.abs(np.fft.rfft(Ru, n=nfft, axis=1)) ** 2, axis=0)
    w = 2 * np.pi * np.fft.rfftfreq(nfft, d=span / (T - 1))
    ok = (w >= lo) & (w <= hi)
    width = 2 * np.pi / span
    for wt in taken:
        ok &= np.abs(w - wt) > 0.5 * width
    if not ok.any() or not np.any(power[ok] > 0):
        return None
    return float(w[ok][np.argmax(power[ok])])


def frequency_limits(t: np.ndarray) -> tuple[float, float]:
    """Angular frequencies a record at times ``t`` can resolve: from one cycle over the
    record (slower ones are a trend, indistinguishable from the mean) to the Nyquist
    frequency of its median spacing."""
    span = float(t[-1] - t[0])
    dt = float(np.median(np.diff(t)))
    return 2 * np.pi / span, np.pi / dt


def estimate_frequencies(
    t: np.ndarray, A: np.ndarray, n: int, *, weights: np.ndarray | None = None
) -> np.ndarray:
    """Up to ``n`` angular frequencies of the coefficients ``A`` (k, T) at times ``t``, in the
    order the greedy search found them (see the module docstring).

    ``weights`` (k,) scale the rows first (default 1: every coefficient counts with its
    energy, as in the field). Stops early when the residual has no energy left or no
    resolvable peak remains.
    """
    t = np.asarray(t, dtype=float)
    A = np.asarray(A, dtype=float)
    if weights is not None:
        A = A * np.asarray(weights, dtype=float)[:, None]
    if t.size < 4 or n <= 0:
        return np.zeros(0)
    lo, hi = frequency_limits(t)
    total = float(np.sum((A - A.mean(axis=1, keepdims=True)) ** 2))
    found: list[float] = []
    excluded: list[float] = []
    width = 2 * np.pi / float(t[-1] - t[0])  # the record's frequency resolution
    while len(found) < n and len(excluded) < n:
        if 2 * (len(found) + 1) + 1 > t.size - 1:
            break
        R = residual(t, A, np.array(found))
        if float(np.sum(R**2)) <= 1e-24 * max(total, 1e-300):
            break
        peak = _periodogram_peak(t, R, lo, hi, found + excluded)
        if peak is None:
            break
        start = _refine_one(t, A, found, peak, (lo, hi), width)
        refined = _varpro(t, A, np.array([*found, start]), (lo, hi))
        if np.any(np.diff(np.sort(refined)) < 0.25 * width):
            # two frequencies merged: the record cannot tell them apart; try another peak
            excluded.append(peak)
            continue
        before = float(np.sum(R**2))
        if before - float(np.sum(residual(t, A, refined) ** 2)) < NEGLIGIBLE * total:
            break
        found = [float(w) for w in refined]
    if found:  # a last joint refinement, to convergence (unless it merges two)
        final = _varpro(t, A, np.array(found), (lo, hi), max_nfev=50)
        if not np.any(np.diff(np.sort(final)) < 0.25 * width):
            found = list(final)
    return np.asarray(found)


def harmonic_frequencies(t: np.ndarray, A: np.ndarray, period: float, n: int) -> np.ndarray:
    """Up to ``n`` harmonics ``h 2 pi / period`` of the coefficients ``A`` (k, T), greedily: the
    harmonic that removes the most residual energy first (below the Nyquist frequency)."""
    t = np.asarray(t, dtype=float)
    _, hi = frequency_limits(t) if t.size > 1 else (0.0, np.inf)
    base = 2 * np.pi / period
    candidates = [h * base for h in range(1, min(int(hi / base), 2 * n + 8) + 1)]
    chosen: list[float] = []
    total = float(np.sum((A - A.mean(axis=1, keepdims=True)) ** 2))
    for _ in range(min(n, len(candidates))):
        if 2 * (len(chosen) + 1) + 1 > t.size - 1:
            break
        Q = np.linalg.qr(trig_design(t, np.array(chosen)))[0]
        R = A.T - Q @ (Q.T @ A.T)  # (T, k) residual
        best, gain_best = None, 0.0
        for w in candidates:
            if w in chosen:
                continue
            P = trig_design(t, np.array([w]), constant=False)
            P = P - Q @ (Q.T @ P)
            q = np.linalg.qr(P)[0]
            gain = float(np.sum((q.T @ R) ** 2))
            if gain > gain_best:
                best, gain_best = w, gain
        if best is None or gain_best <= 1e-20 * max(total, 1e-300):
            break
        chosen.append(best)
    return np.asarray(chosen)
