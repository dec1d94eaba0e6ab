"""Models from the flow's own frequencies, and the model of records too short for any.

:class:`SpectralModel`: each frequency ``w_f`` found in the reference coefficients
(:mod:`~dcs_gcs.reconstruct.frequencies`) keeps its spectral mode shape ``psi_f`` (r,): the
complex least-squares amplitudes of the reference coefficients at ``w_f``, the pure-oscillation
DMD mode at that frequency. The coefficients are::

    a(t) = sum_f Re( c_f psi_f exp(i w_f t) ) / |psi_f|

with one unknown complex amplitude ``c_f`` per frequency (2 real unknowns, whatever ``r``), so
a flow with F frequencies needs ``2F`` unknowns however many modes hold it; fitting each mode's
cosine and sine independently at the same frequencies (``2 r F`` unknowns) was ill-conditioned
from one moving sensor (condition numbers 1e4 to 5e6 measured on a quasi-periodic flow). The
prior standard deviation of each real unknown is ``|psi_f| / sqrt 2`` (the reference's
amplitude: its expected energy is the reference's). With a known period the frequencies are its
harmonics (the periodic special case).

:class:`PersistenceModel`: when the record is too short for any frequency (or no frequency
predicts held-out parts of it), the coefficients are taken as constant over the sampled window,
``a(t) = c`` (r unknowns, prior from the reference's coefficient variance): what the samples
can determine. Its expected error is over the sampled window, where the constant holds up to
the coefficients' own variation in a window of that length (from their correlation time).
"""

from __future__ import annotations

import numpy as np

from dcs_gcs.flow import Snapshots
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct.frequencies import fit_amplitudes
from dcs_gcs.reconstruct.temporal import SAMPLE_DT, TemporalModel, _mx_column


class SpectralModel(TemporalModel):
    """Frequencies with their spectral mode shapes (see the module docstring).

    Parameters
    ----------
    prior_scale
        Prior standard deviations are ``prior_scale`` times the reference amplitudes.

    Attributes (after :meth:`fit`, besides :class:`~dcs_gcs.reconstruct.temporal.TemporalModel`'s)
    ----------------------------------------------------------------------------------------
    period_ : the period the frequencies are harmonics of, when given; else None.
    amplitudes_ : (F,) ``|psi_f|`` of each frequency on the reference.
    cross_validation_ : the :class:`~dcs_gcs.reconstruct.choose.CrossValidation` that chose
        the size, when fitted by :func:`~dcs_gcs.reconstruct.fit_temporal_model` (else None).
    """

    kind = "spectral"

    def __init__(self, prior_scale: float = 1.0):
        if not prior_scale > 0:
            raise ValueError(f"prior_scale must be positive, got {prior_scale}")
        self.prior_scale = prior_scale
        self.cross_validation_ = None

    def fit(
        self,
        pod: POD,
        snapshots: Snapshots,
        r: int,
        omegas: np.ndarray,
        period: float | None = None,
    ) -> SpectralModel:
        """Fit ``r`` modes and the angular frequencies ``omegas`` (F,) to the reference
        ``snapshots`` (described by ``pod``)."""
        if not 1 <= r <= pod.modes_.shape[1]:
            raise ValueError(f"r must be in 1..{pod.modes_.shape[1]}, got {r}")
        omegas = np.asarray(omegas, dtype=float).ravel()
        if np.any(~np.isfinite(omegas)) or np.any(omegas <= 0):
            raise ValueError(f"frequencies must be positive, got {omegas.tolist()}")
        times, A, _ = self._coefficients_of(pod, snapshots, r)
        C = fit_amplitudes(times, A, omegas) if omegas.size else np.zeros((1, r))
        shapes, cols, std, amps = [], [], [], []
        for f, w in enumerate(omegas):
            psi = C[2 * f + 1] - 1j * C[2 * f + 2]
            amp = float(np.linalg.norm(psi))
            amps.append(amp)
            if amp <= 1e-14 * max(1.0, float(np.abs(C).max())):
                continue
            unit = psi / amp
            shapes += [unit, -1j * unit]
            cols += [w, w]
            std += [self.prior_scale * amp / np.sqrt(2)] * 2
        self.period_ = None if period is None else float(period)
        self.amplitudes_ = np.asarray(amps)
        S = np.array(shapes).T if shapes else np.zeros((r, 0), complex)
        offset = C[0] if omegas.size else None
        self._fit_common(pod, snapshots, r, S, np.asarray(cols), np.asarray(std), offset)
        return self

    def describe(self) -> str:
        """One line: modes, frequencies (as periods), unknowns, floor."""
        if self.frequencies_.size == 0:
            what = "no frequency"
        else:
            periods = ", ".join(f"{p:.4g}" for p in sorted(2 * np.pi / self.frequencies_)[::-1])
            src = f"harmonics of the period {self.period_:.6g}" if self.period_ else "estimated"
            what = f"{self.frequencies_.size} frequencies ({src}; periods {periods})"
        return (
            f"spectral model: r={self.r_} modes, {what}, p={self.n_params_} unknowns, "
            f"floor {self.floor_:.3g}"
        )


class PersistenceModel(TemporalModel):
    """Constant coefficients over the sampled window (see the module docstring)."""

    kind = "persistence"
    cost_window_ = "sampled"

    def __init__(self, prior_scale: float = 1.0):
        if not prior_scale > 0:
            raise ValueError(f"prior_scale must be positive, got {prior_scale}")
        self.prior_scale = prior_scale
        self.cross_validation_ = None
        self.period_ = None

    def fit(self, pod: POD, snapshots: Snapshots, r: int) -> PersistenceModel:
        """Fit ``r`` modes of the reference ``snapshots`` (described by ``pod``)."""
        if not 1 <= r <= pod.modes_.shape[1]:
            raise ValueError(f"r must be in 1..{pod.modes_.shape[1]}, got {r}")
        _, A, _ = self._coefficients_of(pod, snapshots, r)
        rms = np.sqrt(np.mean(A**2, axis=1))
        self._fit_common(
            pod, snapshots, r, np.eye(r, dtype=complex), np.zeros(r), self.prior_scale * rms
        )
        self.tail_energy_ = float(
            max(self.fluctuation_energy_ - np.sum(np.mean(A**2, axis=1)), 0.0)
        )
        return self

    def window_floor(self, t0: float, t1: float) -> tuple[float, float]:
        """The expected floor of a constant over a window of length ``t1 - t0``: the
        coefficients' own variance about their window mean (an exponentially correlated
        process with the measured variance and correlation time), plus the POD truncation."""
        e = self.fluctuation_energy_
        if e <= 0:
            return 0.0, 0.0
        within = _within_window(t1 - t0, self.coefficient_time_, np)
        var = float(np.sum(self.coefficient_residual_ * within))
        return float(np.sqrt((self.tail_energy_ + var) / e)), e

    def expected_error(
        self,
        t: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        sigma: float,
        weights: np.ndarray | None = None,
        sample_dt: float = SAMPLE_DT,
    ) -> float:
        """E of the trajectory cost: the expected error over the *sampled* window."""
        parts = self.expected_error_parts(t, x, y, sigma, weights, sample_dt)
        return parts["window"]["total"]

    def expected_error_expr(
        self, t, x, y, sigma: float, weights=None, sample_dt: float = SAMPLE_DT
    ):
        """:meth:`expected_error` as a CasADi MX expression (the window is the path's span)."""
        import casadi as ca

        t, x, y = (_mx_column(a) for a in (t, x, y))
        e = self.fluctuation_energy_
        if e == 0:
            return ca.MX(0)
        N = t.shape[0]
        A = self._information_expr(t, x, y, sigma, weights, sample_dt)
        A = A + ca.diag(ca.DM(self.prior_precision_))
        tr = ca.trace(ca.solve(A, ca.DM.eye(self.r_)))
        within = _within_window(t[N - 1] - t[0], self.coefficient_time_, ca)
        var = ca.dot(ca.DM(self.coefficient_residual_), within)
        return ca.sqrt((tr + self.tail_energy_ + var) / e)

    def describe(self) -> str:
        return (
            f"persistence model: r={self.r_} modes held constant over the sampled window, "
            f"p={self.n_params_} unknowns (no frequency can be estimated from the record)"
        )


def _within_window(duration, tau: np.ndarray, xp):
    """Fraction of an exponentially correlated process's variance left about its mean over a
    window of ``duration``: ``1 - g(D / tau)``, ``g(s) = 2/s - 2 (1 - exp(-s)) / s^2``."""
    tau = np.maximum(np.asarray(tau, dtype=float), 1e-12)
    if xp is np:
        s = np.maximum(float(duration), 1e-9) / tau
        g = np.where(s < 1e-4, 1 - s / 3, 2 / s - 2 * (1 - np.exp(-s)) / s**2)
        return 1 - g
    import casadi as ca

    s = ca.fmax(duration, 1e-4 * float(tau.min())) / ca.DM(tau)
    return 1 - (2 / s - 2 * (1 - ca.exp(-s)) / s**2)
