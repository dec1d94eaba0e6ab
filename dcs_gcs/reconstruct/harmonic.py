"""A harmonic model of the POD coefficients, shared by moving-sensor reconstruction and the
trajectory cost's information term E.

Model
-----
With the POD mean ``mean(x)`` and the first ``r`` modes ``Phi(x)`` (rows u then v), the field
is ``[u; v](x, t) = mean(x) + Phi(x) a(t)`` and each coefficient is a truncated Fourier series
of the flow's angular frequency ``w = 2 pi / period``::

    a_k(t) = c_k0 + sum_{h=1..H} (c_kh cos(h w t) + s_kh sin(h w t)) = b(t)^T theta_k

with ``b(t) = [1, cos(w t), sin(w t), ..., cos(H w t), sin(H w t)]`` (``2H + 1`` entries) and
the unknowns ``theta = [theta_1; ...; theta_r]`` (mode-major). A measurement of ``(u, v)`` at
``(t, x, y)`` gives two linear rows in ``theta``::

    [u; v] - mean(x) = Phi(x) a(t) = (Phi(x) kron b(t)^T) theta.

The full model has ``p = r (2H + 1)`` unknowns; by default each mode keeps only the
harmonics that carry its energy (:attr:`HarmonicModel.terms_` lists the columns kept).

In the base's terms, the unknown of ``cos(h w t)`` in mode ``k`` is a column with shape
``e_k`` at frequency ``h w``, that of ``sin(h w t)`` one with shape ``-i e_k``, a constant one
with frequency 0.

Errors are *relative full-field errors*: ``||X_hat - X||_F / ||X - mean||_F`` over the grid
and the snapshot times (the normalisation of :meth:`dcs_gcs.pod.POD.truncation_error`).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar

from dcs_gcs.flow import Snapshots
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct.temporal import (
    SAMPLE_DT,
    TemporalModel,
    reference_rms,
    trapezoid_weights,
    trapezoid_weights_casadi,
)

__all__ = ["SAMPLE_DT", "HarmonicModel", "trapezoid_weights", "trapezoid_weights_casadi"]


class HarmonicModel(TemporalModel):
    """Harmonic model of the first ``r`` POD coefficients (see the module docstring).

    Parameters
    ----------
    target_floor
        When the model size is not fixed, :meth:`fit` picks the model with the fewest
        unknowns ``p`` whose floor is at most ``target_floor`` (ties: the lower floor). If no
        model within the limits meets it, it takes the smallest one whose floor is within
        10 % of the best floor reachable within the limits. The default 1e-2 suits
        measurements with about 1 % noise; a lower target adds unknowns and so noise.
    terms
        ``"auto"``: each mode keeps only the harmonics that carry its energy, chosen from the
        reference coefficients (a harmonic ``h >= 1`` always keeps both its cos and sin, so
        the choice is independent of the flow's phase). A periodic flow's modes usually hold
        a few harmonics each (the double gyre's first mode: odd harmonics only), so this cuts
        the unknowns, and the noise, several-fold. ``"full"``: every mode has every harmonic
        ``0..H`` (``p = r (2H + 1)``).
    max_modes, max_harmonics, max_params
        Limits of the search (modes are also limited by the POD's kept modes).
    prior_scale
        Gaussian prior on ``theta`` used to regularise E and the ridge / Kalman estimates:
        every coefficient of mode ``k`` has prior mean 0 and standard deviation
        ``prior_scale * rms_k``, ``rms_k`` the RMS over the snapshots of POD coefficient
        ``k`` (an upper bound on each harmonic amplitude of mode ``k``): a weak prior.

    Attributes (after :meth:`fit`)
    ------------------------------
    r_ : modes used. n_harmonics_ : highest harmonic used (H). n_params_ : unknowns p.
    terms_ : (p, 2) int, the unknowns: ``theta[i]`` multiplies mode ``terms_[i, 0]`` times
        basis column ``terms_[i, 1]`` of ``b(t)`` (column 0 is 1, ``2h - 1`` is
        ``cos(h w t)``, ``2h`` is ``sin(h w t)``). The rows of a measurement are the columns
        ``terms_[:, 0] * (2H + 1) + terms_[:, 1]`` of ``Phi(x) kron b(t)^T``.
    period_ : period (flow time) of the basis; ``None`` for a steady field (``p = 0``).
    omega_ : ``2 pi / period_`` (0 for a steady field).
    period_estimated_ : True if ``period_`` was estimated from the POD coefficients.
    floor_ : the model's own floor: relative full-field error of the best ``theta`` (least
        squares on the true POD coefficients of the fitted snapshots), including the POD
        truncation; no reconstruction through this model can beat it on those snapshots.
    floor_over_time_ : (T,) the floor's per-snapshot error, normalised like the report's
        ``error_over_time`` (their root mean square is ``floor_``).
    theta_best_ : (p,) that best ``theta``.
    fluctuation_energy_ : mean over the snapshots of ``||x(t) - mean||^2`` (sum over the
        ``2n`` grid rows): the normaliser of the relative errors.
    velocity_rms_ : RMS of the snapshots' velocity components u and v (domain velocity
        units); "1 % noise" in this package means ``sigma = 0.01 * velocity_rms_``.
    coef_rms_ : (r,) RMS of each POD coefficient over the snapshots.
    prior_precision_ : (p,) diagonal prior precision (see ``prior_scale``).
    gram_ : (p,) diagonal of ``Q``: 1 for a constant, 1/2 for a cos or sin (the Gram matrix
        of ``b(t)`` averaged over one period; the modes are orthonormal over the grid).
    bounds_ : the snapshot grid's domain. mean_ (2n,), modes_ (2n, r) on the grid.
    candidates_ : list of ``(p, floor, r, H)`` of every model the search considered.
    """

    def __init__(
        self,
        target_floor: float = 1e-2,
        terms: str = "auto",
        max_modes: int = 10,
        max_harmonics: int = 8,
        max_params: int = 80,
        prior_scale: float = 1.0,
    ):
        if not target_floor > 0:
            raise ValueError(f"target_floor must be positive, got {target_floor}")
        if not prior_scale > 0:
            raise ValueError(f"prior_scale must be positive, got {prior_scale}")
        if terms not in ("auto", "full"):
            raise ValueError(f"terms must be 'auto' or 'full', got {terms!r}")
        self.target_floor = target_floor
        self.terms = terms
        self.max_modes = max_modes
        self.max_harmonics = max_harmonics
        self.max_params = max_params
        self.prior_scale = prior_scale

    # ------------------------------------------------------------------ fitting
    def fit(
        self,
        pod: POD,
        snapshots: Snapshots,
        r: int | None = None,
        n_harmonics: int | None = None,
        period: float | None = None,
    ) -> HarmonicModel:
        """Fit to a fitted ``pod`` and the ``snapshots`` it describes (same grid and rows).

        ``period`` (flow time) is the flow's known period; ``None`` estimates it from the
        POD coefficients (the dominant peak of their power spectrum, its sub-harmonics as
        candidates, refined by minimising the harmonic least-squares residual).
        ``r`` fixes the number of modes and ``n_harmonics`` the highest harmonic (with
        ``terms="full"`` both together fix the model); ``None`` lets the ``target_floor``
        search choose (see the class docstring).
        """
        if period is not None and not period > 0:
            raise ValueError(f"period must be positive, got {period}")
        if n_harmonics is not None and n_harmonics < 0:
            raise ValueError(f"n_harmonics must be >= 0, got {n_harmonics}")
        if r is not None and not 1 <= r <= pod.modes_.shape[1]:
            raise ValueError(f"r must be in 1..{pod.modes_.shape[1]}, got {r}")
        k_max = min(self.max_modes, pod.modes_.shape[1])
        k_max = k_max if r is None else max(k_max, r)
        times, A, _ = self._coefficients_of(pod, snapshots, k_max)  # (k_max, T) true ones
        total = float(pod.total_energy_)
        square = pod.modes_.shape[0] * times.size * reference_rms(pod) ** 2  # ||X||_F^2
        steady = total <= 1e-24 * max(1.0, square)
        h_max = self.max_harmonics if n_harmonics is None else n_harmonics
        if steady:
            self.period_, self.omega_, self.period_estimated_ = None, 0.0, False
        elif period is not None:
            self.period_, self.period_estimated_ = float(period), False
            self.omega_ = 2 * np.pi / self.period_
        else:
            self.omega_ = _estimate_omega(times, A, pod, h_max)
            self.period_ = 2 * np.pi / self.omega_
            self.period_estimated_ = True

        if steady:
            self.r_, self.n_harmonics_, terms = 1, 0, np.zeros((0, 2), dtype=int)
            self.candidates_ = [(0, 0.0, 1, 0)]
        else:
            search = _TermSearch(A, times, self.omega_, h_max, total)
            states = (
                search.full_states(r, n_harmonics)
                if self.terms == "full"
                else search.greedy_states(r)
            )
            self.candidates_ = [(len(tm), fl, rr, _highest(tm)) for rr, tm, fl in states]
            rr, terms, _ = self._choose(states)
            self.r_, self.n_harmonics_ = rr, _highest(terms)
        self.terms_ = terms
        rr = self.r_
        Ar = A[:rr]
        coef_rms = np.sqrt(np.mean(Ar**2, axis=1))
        rms = np.maximum(coef_rms, 1e-12 * max(1.0, float(coef_rms.max(initial=0))))
        shapes = np.zeros((rr, terms.shape[0]), dtype=complex)
        shapes[terms[:, 0], np.arange(terms.shape[0])] = 1.0
        sine = (terms[:, 1] > 0) & (terms[:, 1] % 2 == 0)
        shapes[:, sine] *= -1j  # Re(-i exp(i h w t)) = sin(h w t)
        omegas = ((terms[:, 1] + 1) // 2) * self.omega_
        self._fit_common(pod, snapshots, rr, shapes, omegas, self.prior_scale * rms[terms[:, 0]])
        self.gram_ = np.diag(self.metric_).copy()
        if self.period_ is not None:
            self.frequencies_ = np.array([self.omega_])
        return self

    def _choose(self, states):
        size = [s for s in states if len(s[1]) <= self.max_params] or states
        meet = [s for s in size if s[2] <= self.target_floor]
        if not meet:
            best = min(s[2] for s in size)
            meet = [s for s in size if s[2] <= 1.1 * best]
        # equal term sets reached from different r tie up to rounding: prefer fewer modes
        return min(meet, key=lambda s: (len(s[1]), float(f"{s[2]:.9g}"), s[0]))

    # ------------------------------------------------------------------ evaluation
    def basis(self, t: np.ndarray | float) -> np.ndarray:
        """Harmonic basis ``b(t)`` shaped ``(T, 2H + 1)``."""
        return _basis(np.atleast_1d(np.asarray(t, dtype=float)), self.omega_, self.n_harmonics_)

    def describe(self) -> str:
        """One line: model size, period and floor."""
        src = "estimated" if self.period_estimated_ else "given"
        per = "steady" if self.period_ is None else f"period {self.period_:.6g} ({src})"
        return (
            f"harmonic model: r={self.r_} modes, H={self.n_harmonics_} harmonics, "
            f"p={self.n_params_} unknowns, {per}, floor {self.floor_:.3g}"
        )


def _basis(t: np.ndarray, omega: float, H: int) -> np.ndarray:
    cols = [np.ones_like(t)]
    for h in range(1, H + 1):
        cols += [np.cos(h * omega * t), np.sin(h * omega * t)]
    return np.column_stack(cols)


def _lstsq(B: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares solution of ``B c = y`` by thin QR (``B`` full column rank)."""
    if B.shape[1] == 0:
        return np.zeros((0, *y.shape[1:]))
    Q, R = np.linalg.qr(B)
    return np.linalg.lstsq(R, Q.T @ y, rcond=None)[0]


def _highest(terms: np.ndarray) -> int:
    """Highest harmonic among ``terms`` (0 if none)."""
    return int((terms[:, 1].max(initial=0) + 1) // 2)


class _TermSearch:
    """Candidate models and their floors, from the true coefficients ``A`` (k, T).

    ``floor^2 = (tail_r + sum_k residual_k) / total``: ``tail_r`` the energy outside the
    first r modes, ``residual_k`` the least-squares residual of coefficient k in its terms.
    """

    def __init__(self, A: np.ndarray, times: np.ndarray, omega: float, h_max: int, total):
        self.A, self.total, self.h_max = A, total, h_max
        self.B = _basis(times, omega, h_max)
        energy_k = np.sum(A**2, axis=1)
        self.tail = np.maximum(total - np.cumsum(energy_k), 0.0)  # tail[r-1]: outside r modes
        self.energy_k = energy_k
        C = _lstsq(self.B, A.T).T  # (k, 2H + 1)
        gram = np.r_[1.0, np.full(2 * h_max, 0.5)] * times.size
        e = C**2 * gram
        # energy of harmonic h of mode k: e[k, 0] for h = 0, e[k, 2h-1] + e[k, 2h] else
        self.harmonic_energy = np.column_stack(
            [e[:, 0]] + [e[:, 2 * h - 1] + e[:, 2 * h] for h in range(1, h_max + 1)]
        )
        self._cache: dict = {}

    def _columns(self, k: int, harmonics) -> list[int]:
        cols = []
        for h in sorted(harmonics):
            cols += [0] if h == 0 else [2 * h - 1, 2 * h]
        return cols

    def residual(self, k: int, harmonics: frozenset) -> float:
        key = (k, harmonics)
        if key not in self._cache:
            cols = self._columns(k, harmonics)
            if cols:
                c = _lstsq(self.B[:, cols], self.A[k])
                res = float(np.sum((self.A[k] - self.B[:, cols] @ c) ** 2))
            else:
                res = float(self.energy_k[k])
            self._cache[key] = res
        return self._cache[key]

    def _state(self, r: int, chosen: list[frozenset]):
        terms = [(k, j) for k in range(r) for j in self._columns(k, chosen[k])]
        res = self.tail[r - 1] + sum(self.residual(k, chosen[k]) for k in range(r))
        floor = float(np.sqrt(max(res, 0.0) / self.total))
        used = 1 + max((k for k, _ in terms), default=0)  # modes without terms are not used
        return used, np.array(terms, dtype=int).reshape(-1, 2), floor

    def full_states(self, r: int | None, H: int | None):
        """Every mode with every harmonic ``0..H``, for each ``(r, H)`` allowed."""
        rs = [r] if r is not None else range(1, self.A.shape[0] + 1)
        hs = [H] if H is not None else range(self.h_max + 1)
        return [self._state(rr, [frozenset(range(hh + 1))] * rr) for rr in rs for hh in hs]

    def greedy_states(self, r: int | None):
        """Per r, harmonics added one by one (largest energy per unknown first)."""
        states = []
        for rr in [r] if r is not None else range(1, self.A.shape[0] + 1):
            order = sorted(
                ((k, h) for k in range(rr) for h in range(self.h_max + 1)),
                key=lambda kh: -self.harmonic_energy[kh] / (1 if kh[1] == 0 else 2),
            )
            chosen = [frozenset()] * rr
            for k, h in order:
                chosen = list(chosen)
                chosen[k] = chosen[k] | {h}
                states.append(self._state(rr, chosen))
        return states


def _estimate_omega(times: np.ndarray, A: np.ndarray, pod: POD, h_max: int) -> float:
    """Angular frequency of the POD coefficients ``A`` (k, T) at ``times``.

    The power spectra of the coefficients holding 99.9 % of the energy are summed (times
    resampled uniformly, 8x zero padding); the peak ``f`` and its sub-harmonics ``f/2``,
    ``f/3`` (periods up to the time span) are refined by minimising the 4-harmonic
    least-squares residual of those coefficients (a sub-harmonic wins only if it halves the
    residual); the winner is refined once more with ``h_max`` harmonics on all of ``A``.
    """
    span = float(times[-1] - times[0])
    k = min(A.shape[0], max(1, pod.modes_for(0.999)))
    uniform = np.linspace(times[0], times[-1], times.size)
    Au = np.array([np.interp(uniform, times, a) for a in A[:k]])
    Au = Au - Au.mean(axis=1, keepdims=True)
    nfft = 8 * times.size
    power = np.sum(np.abs(np.fft.rfft(Au, n=nfft, axis=1)) ** 2, axis=0)
    freqs = np.fft.rfftfreq(nfft, d=span / (times.size - 1))
    ok = freqs >= 1.0 / span
    if not ok.any() or not np.any(power[ok] > 0):
        return 2 * np.pi / span
    f_peak = freqs[ok][np.argmax(power[ok])]

    def refine(f0: float, half: float, H: int, coefs: np.ndarray):
        def residual(f_: float) -> float:
            B = _basis(times, 2 * np.pi * f_, H)
            return float(np.sum((coefs.T - B @ _lstsq(B, coefs.T)) ** 2))

        lo = max(f0 - half, 0.5 / span)
        opt = minimize_scalar(
            residual, bounds=(lo, f0 + half), method="bounded", options={"xatol": 1e-12 / span}
        )
        return float(opt.x), float(opt.fun)

    best = None
    for m in (1, 2, 3):
        f = f_peak / m
        if f < 1.0 / span - 1e-12:
            break
        cand = refine(f, 0.5 / (m * span), 4, A[:k])
        if best is None or cand[1] < 0.5 * best[1]:
            best = cand
    f, _ = refine(best[0], 0.05 / span, max(h_max, 1), A)
    return float(2 * np.pi * f)
