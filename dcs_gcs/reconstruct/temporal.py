"""Linear temporal models of the POD coefficients: what every model shares.

Model
-----
With the POD mean ``mean(x)`` and the first ``r`` modes ``Phi(x)`` (rows u then v), the field
is ``[u; v](x, t) = mean(x) + Phi(x) a(t)`` and the coefficients are linear in ``p`` unknowns::

    a(t) = G(t) theta,    G(t) = Re( S * exp(i t w^T) )    (r x p)

Column ``j`` of ``G`` is a complex shape ``S[:, j]`` (r,) turning at angular frequency
``w[j]``: a frequency ``w`` with a spectral mode shape ``psi`` owns two columns, ``psi`` and
``-i psi``, so that its two unknowns are the real and imaginary part of its complex amplitude;
the harmonic model (:mod:`~dcs_gcs.reconstruct.harmonic`) gives each mode its own cosine and
sine (``S`` columns ``e_k`` and ``-i e_k``); a frequency 0 is a constant. A measurement of
``(u, v)`` at ``(t, x, y)`` gives two linear rows in ``theta``::

    [u; v] - mean(x) = Phi(x) G(t) theta + rho(x, t) + noise.

``rho`` is what the model cannot represent (the POD truncation and the temporal model's own
misfit). It is measured on the reference: its variance ``s^2(x)`` at each grid point (u and v)
and its correlation time ``tau``. A sensor sampling every ``dt`` sees it as correlated noise,
which informs the unknowns like white noise of variance ``s^2 max(1, 2 tau / dt)`` (the
variance of a time average of a process with integral time scale ``tau``); estimates and
``E`` use that *effective* noise ``sigma^2 + s^2(x) max(1, 2 tau / dt)``, so a model that
cannot hold the flow does not read its own misfit as signal.

The prior on ``theta`` is Gaussian with mean 0 and the training amplitudes as standard
deviations: the reference says which shapes and frequencies exist and how strong they were,
the samples say how strong they are now.

Expected error (E)
------------------
For samples along a path (times ``t``, positions, noise ``sigma``)::

    E^2 = floor_W^2 + trace(Q_W (M + P)^-1) / e_W

``M`` the Fisher information of ``theta`` under the effective noise, ``P`` the prior
precision, ``Q_W`` the mean over the window ``W`` of ``G(t)^T G(t)`` (the full-field squared
error metric, the modes being orthonormal), ``e_W`` the mean fluctuation energy in ``W`` and
``floor_W`` the model's own floor in ``W``: the best any ``theta`` does there on the reference,
POD truncation included. ``E`` is thus the expected relative RMS full-field error including
what the model cannot represent and the bias the misfit propagates into the estimate, not only
the noise. The trajectory cost uses ``W`` = the whole reference record
(:attr:`TemporalModel.cost_window_` says which); :meth:`TemporalModel.expected_error_parts`
also gives the sampled window.

Errors are *relative full-field errors* ``||X_hat - X||_F / ||X - mean||_F`` over the grid
and the snapshot times, as everywhere in the package.

Reading the reference
---------------------
A fit reads the snapshots themselves once: the residual's statistics, in one pass of
:meth:`~dcs_gcs.flow.Snapshots.column_blocks` (a block of snapshots at a time, so a lazily
loaded record larger than memory is never held whole), and the few snapshots of
:func:`subgrid_variance`. The reference coefficients, the energy of each snapshot and the RMS
velocity come from the POD, which holds them (:attr:`~dcs_gcs.pod.POD.coefficients_`,
:attr:`~dcs_gcs.pod.POD.snapshot_energy_`, :func:`reference_rms`).
"""

from __future__ import annotations

import numpy as np

from dcs_gcs.flow import Bounds, Snapshots
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct.spline import Spline2D

#: Default sensor sampling interval (flow time) at which E counts information along a path.
SAMPLE_DT = 0.01
#: Time columns of the reference processed at once when measuring the residual.
CHUNK = 256
#: Rows of the reference used to measure the residual's correlation time (evenly spread).
TAU_ROWS = 2000


class TemporalModel:
    """Base of the linear temporal models (see the module docstring).

    Subclasses choose the columns (:meth:`_columns`) and call :meth:`_fit_common`.

    Attributes (after ``fit``)
    --------------------------
    r_ : modes used. n_params_ : unknowns p.
    shapes_ : (r, p) complex column shapes ``S``. omegas_ : (p,) their angular frequencies.
    frequencies_ : the distinct non-zero angular frequencies.
    theta_best_ : (p,) least-squares ``theta`` on the reference coefficients.
    floor_ : the model floor over the reference record: the relative full-field error of
        ``theta_best_``, POD truncation included. floor_over_time_ : (T,) per snapshot,
        normalised so that its RMS is ``floor_``.
    times_ : (T,) reference times. record_ : (first, last) reference time.
    fluctuation_energy_ : mean over the snapshots of ``||x(t) - mean||^2``;
        fluctuation_over_time_ (T,) the same per snapshot.
    velocity_rms_ : RMS of the snapshots' u and v ("1 % noise" is ``0.01 * velocity_rms_``).
    coef_rms_ : (r,) RMS of each POD coefficient.
    prior_precision_ : (p,) diagonal prior precision.
    residual_variance_ : (2n,) variance of the residual ``rho`` at each grid row.
    residual_time_ : its correlation time ``tau`` (flow time).
    subgrid_variance_ : (2n,) the error between the grid points: the splines'
        interpolation error, estimated from the grid itself (:func:`subgrid_variance`), not
        in the floor (the reference has no data there). It adds to the residual in the
        effective noise with the weight ``subgrid_share_`` (a sensor at the flow's speed
        leaves a cell's error sooner than the residual's correlation time).
    truncation_variance_ : (2n,) the part of it beyond the r modes (the POD truncation).
    coefficient_residual_ : (r,) variance of each coefficient's misfit (the in-span part) and
        coefficient_time_ (r,) its correlation time: the AR state of the Kalman filter.
    metric_ : (p, p) ``Q`` over the record.
    cost_window_ : ``"record"``: E of the trajectory cost is over the reference record.
    warnings_ : list of :class:`~dcs_gcs.reconstruct.diagnostics.ModelWarning` from the fit.
    bounds_, mean_ (2n,), modes_ (2n, r).
    """

    kind = "temporal"
    cost_window_ = "record"

    # ------------------------------------------------------------------ fitting
    def _coefficients_of(self, pod: POD, snapshots: Snapshots, k: int):
        """Times, the reference coefficients ``(k, T)`` in the first ``k`` modes and the
        centred energy of each snapshot ``(T,)``, from ``pod`` (checked to describe
        ``snapshots``; two snapshots read)."""
        problem = pod.mismatch(snapshots)
        if problem is not None:
            raise ValueError(problem)
        return np.asarray(snapshots.t, dtype=float), pod.coefficients_[:k], pod.snapshot_energy_

    def _fit_common(
        self,
        pod: POD,
        snapshots: Snapshots,
        r: int,
        shapes: np.ndarray,
        omegas: np.ndarray,
        prior_std: np.ndarray,
        offset: np.ndarray | None = None,
    ) -> None:
        """Everything after the columns are known: floor, residual, prior, splines (the
        subclass's ``fit`` checked ``pod`` with :meth:`_coefficients_of`).

        ``offset`` (r,) moves the model's mean to ``pod.mean_ + Phi offset``: the constant of
        a frequency fit, which differs from the sample mean when the record does not hold
        whole cycles of every frequency."""
        times = np.asarray(snapshots.t, dtype=float)
        A, energy_t = pod.coefficients_[:r], pod.snapshot_energy_
        mean = pod.mean_.copy()
        if offset is not None:  # ||x - mean - Phi o||^2 = ||x - mean||^2 - 2 o.a + ||Phi o||^2
            offset = np.asarray(offset, dtype=float)
            shift = pod.modes_[:, :r] @ offset
            mean = mean + shift
            energy_t = np.maximum(energy_t - 2.0 * (offset @ A) + shift @ shift, 0.0)
            A = A - offset[:, None]
        self.r_ = int(r)
        self.shapes_ = np.asarray(shapes, dtype=complex).reshape(r, -1)
        self.omegas_ = np.asarray(omegas, dtype=float).ravel()
        self.n_params_ = int(self.omegas_.size)
        nz = self.omegas_[self.omegas_ > 0]
        self.frequencies_ = np.unique(np.round(nz, 12)) if nz.size else np.zeros(0)
        self.times_ = times
        self.record_ = (float(times[0]), float(times[-1]))
        self.mean_ = mean
        self.modes_ = pod.modes_[:, :r].copy()
        self.fluctuation_over_time_ = energy_t
        self.fluctuation_energy_ = float(np.mean(energy_t))
        self.velocity_rms_ = reference_rms(pod)
        self.coef_rms_ = np.sqrt(np.mean(A**2, axis=1))
        self.bounds_ = Bounds(
            float(snapshots.x[0]),
            float(snapshots.x[-1]),
            float(snapshots.y[0]),
            float(snapshots.y[-1]),
        )
        G = self.design(times)  # (T, r, p)
        self.theta_best_ = _lstsq(G.reshape(r * times.size, self.n_params_), A.T.ravel())
        misfit = A - np.einsum("tkp,p->kt", G, self.theta_best_)  # (r, T) in-span
        tail = np.maximum(energy_t - np.sum(A**2, axis=0), 0.0)  # out-of-span energy
        scale = np.sqrt(self.fluctuation_energy_)
        per = np.sqrt(tail + np.sum(misfit**2, axis=0))
        square = mean.size * self.velocity_rms_**2  # the mean over time of ||x(t)||^2
        steady = self.fluctuation_energy_ <= 1e-24 * max(1e-300, square)
        if steady:  # nothing varies: rounding is no floor (and E is 0)
            self.fluctuation_energy_ = 0.0
        self.floor_over_time_ = per / scale if scale > 0 and not steady else np.zeros(times.size)
        self.floor_ = float(np.sqrt(np.mean(self.floor_over_time_**2)))
        self.metric_ = np.einsum("tkp,tkq->pq", G, G) / times.size
        std = np.maximum(np.asarray(prior_std, dtype=float), 1e-12 * max(1.0, scale))
        self.prior_precision_ = 1.0 / std**2
        self._measure_residual(snapshots, times, G)
        self.subgrid_variance_ = subgrid_variance(snapshots)
        # a sensor moving at the flow's speed leaves a grid cell's interpolation error within
        # a cell's crossing time: that share of the residual's correlation time
        cell = min(float(np.min(np.diff(snapshots.x))), float(np.min(np.diff(snapshots.y))))
        crossing = cell / max(self.velocity_rms_, 1e-300)
        tau = self.residual_time_
        self.subgrid_share_ = float(min(1.0, crossing / (2 * tau))) if tau > 0 else 1.0
        self._reference_coefficients = A
        self.coefficient_residual_ = np.mean(misfit**2, axis=1)
        self.coefficient_time_ = np.array([_correlation_time(times, m[None]) for m in misfit])
        self._build_splines(snapshots)
        self._casadi_cache: dict = {}
        self.warnings_ = []

    def _measure_residual(self, snapshots: Snapshots, times: np.ndarray, G: np.ndarray) -> None:
        """``residual_variance_`` (2n,), ``truncation_variance_`` (2n,) and ``residual_time_``
        of ``rho`` on the reference: one pass over its snapshots, a block at a time."""
        a_fit = np.einsum("tkp,p->kt", G, self.theta_best_)  # (r, T)
        T, n2 = times.size, self.mean_.size
        sq = np.zeros(n2)
        sq_out = np.zeros(n2)
        rows = np.unique(np.linspace(0, n2 - 1, min(TAU_ROWS, n2)).astype(int))
        sampled = np.empty((rows.size, T))
        for sl, X in snapshots.column_blocks(CHUNK):
            Xc = X - self.mean_[:, None]
            out = Xc - self.modes_ @ (self.modes_.T @ Xc)  # beyond the r modes
            rho = Xc - self.modes_ @ a_fit[:, sl]
            sq += np.sum(rho**2, axis=1)
            sq_out += np.sum(out**2, axis=1)
            sampled[:, sl] = rho[rows]
        self.residual_variance_ = sq / T
        self.truncation_variance_ = sq_out / T
        self.residual_time_ = _correlation_time(times, sampled)

    def _build_splines(self, snapshots: Snapshots) -> None:
        ny, nx = snapshots.shape
        empty = np.empty((0, ny, nx))
        self._grid = Snapshots(snapshots.x, snapshots.y, np.empty(0), empty, empty, snapshots.valid)
        n = snapshots.n_locations
        g2 = self.subgrid_variance_
        s2 = self.residual_variance_ + self.subgrid_share_ * g2
        t2 = self.truncation_variance_ + self.subgrid_share_ * g2
        stacked = np.concatenate(
            [
                self.modes_[:n],
                self.modes_[n:],
                self.mean_[:n, None],
                self.mean_[n:, None],
                s2[:n, None],
                s2[n:, None],
                t2[:n, None],
                t2[n:, None],
                g2[:n, None],
                g2[n:, None],
            ],
            axis=1,
        )  # (n, 2r + 8): phi, mean, residual, truncation and sub-grid variances (u, v each)
        grid = np.zeros((snapshots.valid.size, stacked.shape[1]))
        grid[snapshots.cells] = stacked
        values = grid.reshape(ny, nx, -1).transpose(1, 0, 2)  # (nx, ny, F)
        self._spline = Spline2D.interpolate(
            np.asarray(snapshots.x, float), np.asarray(snapshots.y, float), values
        )

    # ------------------------------------------------------------------ evaluation
    def design(self, t: np.ndarray | float) -> np.ndarray:
        """``G(t)`` shaped ``(T, r, p)``."""
        t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
        e = np.exp(1j * np.outer(t, self.omegas_))  # (T, p)
        return np.real(self.shapes_[None, :, :] * e[:, None, :])

    def coefficients(self, theta: np.ndarray, t: np.ndarray | float) -> np.ndarray:
        """POD coefficients ``a(t)`` ``(r, T)`` of parameters ``theta`` (p,)."""
        return np.einsum("tkp,p->kt", self.design(t), np.asarray(theta, dtype=float))

    def field(self, theta: np.ndarray, t: np.ndarray | float) -> np.ndarray:
        """Snapshot rows ``(2n, T)`` (grid locations, u rows then v rows) at times ``t``."""
        return self.mean_[:, None] + self.modes_ @ self.coefficients(theta, t)

    def to_grid(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Snapshot rows ``(2n, ...)`` to grids ``u, v`` ``(..., ny, nx)`` (NaN at masked cells)."""
        return self._grid.to_grid(rows)

    @property
    def grid_x(self) -> np.ndarray:
        """Grid axis x (nx,) of the fitted snapshots."""
        return self._grid.x

    @property
    def grid_y(self) -> np.ndarray:
        """Grid axis y (ny,) of the fitted snapshots."""
        return self._grid.y

    @property
    def valid(self) -> np.ndarray:
        """Validity mask (ny, nx) of the fitted snapshots' grid."""
        return self._grid.valid

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """True where ``(x, y)`` is in the domain (within 1e-9 of its size) and the nearest
        grid cell is valid (not masked)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        b = self.bounds_
        tol = 1e-9 * max(b.width, b.height)
        inside = b.contains(x, y, tol) & np.isfinite(x) & np.isfinite(y)
        ix = _nearest(self._grid.x, np.where(inside, x, self._grid.x[0]))
        iy = _nearest(self._grid.y, np.where(inside, y, self._grid.y[0]))
        return inside & self._grid.valid[iy, ix]

    def _eval(self, x, y) -> np.ndarray:
        b = self.bounds_
        x = np.clip(np.atleast_1d(np.asarray(x, dtype=float)), b.xmin, b.xmax)
        y = np.clip(np.atleast_1d(np.asarray(y, dtype=float)), b.ymin, b.ymax)
        x, y = np.broadcast_arrays(x, y)
        return self._spline(x.ravel(), y.ravel())

    def modes_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Interpolated modes ``(2N, r)`` at N points: rows ``0..N-1`` u, ``N..2N-1`` v."""
        vals = self._eval(x, y)
        rr = self.r_
        return np.concatenate([vals[:, :rr], vals[:, rr : 2 * rr]], axis=0)

    def mean_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Interpolated mean ``(2N,)`` at N points: u entries then v entries."""
        vals = self._eval(x, y)
        return np.concatenate([vals[:, 2 * self.r_], vals[:, 2 * self.r_ + 1]])

    def residual_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Interpolated residual variance ``s^2`` ``(2N,)`` at N points (u then v, >= 0), the
        sub-grid error included with its share (see ``subgrid_variance_``)."""
        vals = self._eval(x, y)
        rr = self.r_
        return np.maximum(np.concatenate([vals[:, 2 * rr + 2], vals[:, 2 * rr + 3]]), 0.0)

    def truncation_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Interpolated variance ``(2N,)`` of the field beyond the r modes (u then v, >= 0):
        the part of the residual no temporal model of these modes can reach."""
        vals = self._eval(x, y)
        rr = self.r_
        return np.maximum(np.concatenate([vals[:, 2 * rr + 4], vals[:, 2 * rr + 5]]), 0.0)

    def subgrid_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Interpolated sub-grid variance ``(2N,)`` at N points (u then v, >= 0)."""
        vals = self._eval(x, y)
        rr = self.r_
        return np.maximum(np.concatenate([vals[:, 2 * rr + 6], vals[:, 2 * rr + 7]]), 0.0)

    def rows(self, t: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Design matrix ``(2N, p)`` of N measurements (u rows, then v rows) in ``theta``."""
        t, x, y = (np.atleast_1d(np.asarray(a, dtype=float)).ravel() for a in (t, x, y))
        phi = self.modes_at(x, y)  # (2N, r)
        tt = np.concatenate([t, t])
        re = phi @ self.shapes_.real
        im = phi @ self.shapes_.imag
        ph = np.outer(tt, self.omegas_)
        return re * np.cos(ph) - im * np.sin(ph)

    def sample_variance(
        self, x: np.ndarray, y: np.ndarray, sigma: float, dt: float | np.ndarray = SAMPLE_DT
    ) -> np.ndarray:
        """Effective noise variance ``(2N,)`` of measurements at N points (u rows, then v
        rows) spaced ``dt`` apart in time (a number, or one per point):
        ``sigma^2 + s^2(x) max(1, 2 tau / dt)`` (see the module docstring)."""
        dt = np.broadcast_to(np.asarray(dt, dtype=float), np.shape(np.atleast_1d(x)))
        inflate = np.maximum(1.0, 2.0 * self.residual_time_ / np.maximum(dt, 1e-300))
        return sigma**2 + self.residual_at(x, y) * np.concatenate([inflate, inflate])

    # ------------------------------------------------------------------ information and E
    def information(
        self,
        t: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        sigma: float,
        weights: np.ndarray | None = None,
        sample_dt: float = SAMPLE_DT,
    ) -> np.ndarray:
        """Fisher information ``M`` (p, p) of ``theta`` from a path (no prior).

        ``M = sum_i w_i H_i^T H_i / (sample_dt v_i)``: ``H_i`` (2, p) the rows of node ``i``,
        ``v_i`` their effective noise variance (:meth:`sample_variance` at ``sample_dt``),
        ``w_i`` quadrature weights in flow time (default: trapezoid on ``t``). So ``M``
        approximates the information of a sensor sampling ``(u, v)`` every ``sample_dt``
        along the path with noise ``sigma``, independent of the number of nodes.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
        w = trapezoid_weights(t) if weights is None else np.asarray(weights, float).ravel()
        H = self.rows(t, x, y)
        v = self.sample_variance(x, y, sigma, sample_dt)
        w2 = np.concatenate([w, w]) / (sample_dt * v)
        return (H * w2[:, None]).T @ H

    def window_metric(self, t: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """``Q_W`` (p, p): ``G^T G`` averaged over the nodes ``t`` with ``weights``."""
        t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
        w = trapezoid_weights(t) if weights is None else np.asarray(weights, float).ravel()
        if not w.sum() > 0:
            w = np.ones(t.size)
        G = self.design(t)
        return np.einsum("t,tkp,tkq->pq", w, G, G) / w.sum()

    def window_floor(self, t0: float, t1: float) -> tuple[float, float]:
        """``(floor_W, e_W)``: the model floor and mean fluctuation energy over the reference
        snapshots in ``[t0, t1]`` (the nearest snapshot when none falls inside).

        The floor is the best any ``theta`` does in the window: the least-squares ``theta``
        for the window's coefficients (and the POD truncation there); it is at most the
        record floor restricted to the window.
        """
        times = self.times_
        inside = (times >= t0 - 1e-12) & (times <= t1 + 1e-12)
        if not inside.any():
            mid = 0.5 * (t0 + t1)
            inside = np.zeros(times.size, bool)
            inside[int(np.argmin(np.abs(times - mid)))] = True
        e_w = float(np.mean(self.fluctuation_over_time_[inside]))
        if e_w <= 0:
            return 0.0, 0.0
        fl = self.floor_over_time_[inside] ** 2 * self.fluctuation_energy_
        floor2 = float(np.mean(fl))
        A = self._window_coefficients(inside)
        if A is not None and self.n_params_:
            G = self.design(times[inside])
            fit = np.einsum("tkp,p->kt", G, self.theta_best_)
            theta = _lstsq(G.reshape(-1, self.n_params_), A.T.ravel())  # p > 0 here
            local = np.einsum("tkp,p->kt", G, theta)
            # the window's own best theta removes part of the in-span misfit
            gain = np.mean(np.sum((A - fit) ** 2, axis=0) - np.sum((A - local) ** 2, axis=0))
            floor2 = max(floor2 - max(gain, 0.0), 0.0)
        return float(np.sqrt(floor2 / e_w)), e_w

    def _window_coefficients(self, inside: np.ndarray) -> np.ndarray | None:
        """The reference coefficients (r, T_W) at the snapshots ``inside`` (kept from fit)."""
        A = getattr(self, "_reference_coefficients", None)
        return None if A is None else A[:, inside]

    def expected_error_parts(
        self,
        t: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        sigma: float,
        weights: np.ndarray | None = None,
        sample_dt: float = SAMPLE_DT,
    ) -> dict:
        """The expected error of samples along a path over the reference record and over the
        sampled window, each as ``{"total", "floor", "estimation", "span"}`` (see the module
        docstring; ``total^2 = floor^2 + estimation^2``)."""
        t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
        cov = self._posterior(t, x, y, sigma, weights, sample_dt)
        out = {}
        est = self._estimation(cov, self.metric_, self.fluctuation_energy_)
        out["record"] = _parts(self.floor_, est, self.record_)
        span = (float(t.min()), float(t.max()))
        floor_w, e_w = self.window_floor(*span)
        est_w = self._estimation(cov, self.window_metric(t, weights), e_w)
        out["window"] = _parts(floor_w, est_w, span)
        return out

    def expected_error(
        self,
        t: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        sigma: float,
        weights: np.ndarray | None = None,
        sample_dt: float = SAMPLE_DT,
    ) -> float:
        """E of the trajectory cost: the expected relative full-field error over the
        reference record (floor included), for samples along a path (see the module
        docstring; :meth:`expected_error_parts` gives the parts and the sampled window)."""
        if self.fluctuation_energy_ == 0:
            return 0.0
        cov = self._posterior(np.atleast_1d(t), x, y, sigma, weights, sample_dt)
        est = self._estimation(cov, self.metric_, self.fluctuation_energy_)
        return float(np.hypot(self.floor_, est))

    def _posterior(self, t, x, y, sigma, weights, sample_dt) -> np.ndarray:
        P = np.diag(self.prior_precision_)
        if self.n_params_ == 0:
            return np.zeros((0, 0))
        A = self.information(t, x, y, sigma, weights, sample_dt) + P
        return _inv_spd(A)

    def _estimation(self, cov: np.ndarray, Q: np.ndarray, energy: float) -> float:
        if self.n_params_ == 0 or energy <= 0:
            return 0.0
        return float(np.sqrt(max(float(np.einsum("ij,ji->", Q, cov)), 0.0) / energy))

    def expected_error_expr(
        self, t, x, y, sigma: float, weights=None, sample_dt: float = SAMPLE_DT
    ):
        """:meth:`expected_error` as a CasADi MX expression.

        ``t``, ``x``, ``y`` are (N, 1) column MX (or anything ``casadi.vertcat`` accepts,
        symbolic or numeric); ``weights`` (N, 1) MX or ``None`` (trapezoid on ``t``, built
        symbolically so free segment durations are differentiated). The spline evaluation is
        one mapped ``Function`` call over the N nodes and ``M`` is two matrix products, so
        the graph size does not grow with N; exact Hessians work.

        E couples all nodes, so its Hessian is dense (3N x 3N). ``nlpsol``'s default Hessian
        of the Lagrangian uses symmetric colouring, whose build time grows steeply with N on
        this term; passing ``hess_lag`` built as ``triu(jacobian(gradient(L, x), x))`` avoids
        it. E is an integral, so a modest number of nodes (50-100) represents it well.
        """
        import casadi as ca

        t, x, y = (_mx_column(a) for a in (t, x, y))
        if self.fluctuation_energy_ == 0:
            return ca.MX(0)
        if self.n_params_ == 0:
            return ca.MX(self.floor_)
        N = t.shape[0]
        if weights is None and self.fast_derivatives:
            from dcs_gcs.reconstruct.expected_error import expected_error_function

            return expected_error_function(self, N, sigma, sample_dt)(ca.vertcat(t, x, y))
        A = self._information_expr(t, x, y, sigma, weights, sample_dt)
        A = A + ca.diag(ca.DM(self.prior_precision_))
        tr = ca.trace(ca.solve(A, ca.DM(self.metric_)))
        return ca.sqrt(tr / self.fluctuation_energy_ + self.floor_**2)

    def _information_expr(self, t, x, y, sigma: float, weights, sample_dt: float):
        """:meth:`information` as a CasADi MX expression of (N, 1) columns ``t, x, y``."""
        import casadi as ca

        N = t.shape[0]
        w = trapezoid_weights_casadi(t) if weights is None else _mx_column(weights)
        rr = self.r_
        b = self.bounds_
        pts = ca.horzcat(ca.fmin(ca.fmax(x, b.xmin), b.xmax), ca.fmin(ca.fmax(y, b.ymin), b.ymax))
        vals = self._spline_function().map(N)(pts.T).T  # (N, 2r + 2)
        inflate = max(sample_dt, 2.0 * self.residual_time_)
        phase = ca.mtimes(t, ca.DM(self.omegas_).T)  # (N, p)
        cos, sin = ca.cos(phase), ca.sin(phase)
        Sre, Sim = ca.DM(self.shapes_.real), ca.DM(self.shapes_.imag)
        M = 0
        for k, offset in enumerate((0, rr)):  # u rows, then v rows
            phi = vals[:, offset : offset + rr]
            Z = ca.mtimes(phi, Sre) * cos - ca.mtimes(phi, Sim) * sin  # (N, p)
            s2 = ca.fmax(vals[:, 2 * rr + k], 0)
            wk = w / (sigma**2 * sample_dt + inflate * s2)
            M = M + ca.mtimes((Z * ca.repmat(wk, 1, self.n_params_)).T, Z)
        return M

    #: E's CasADi expression has exact hand-derived derivatives
    #: (:mod:`~dcs_gcs.reconstruct.expected_error`); False: CasADi's AD of the expression.
    fast_derivatives = True

    def _spline_function(self):
        """CasADi spline ``[x; y] -> [phi_u; phi_v; s2_u; s2_v]``."""
        if "noise" not in self._casadi_cache:
            import casadi as ca

            rr = self.r_
            phi = self._spline.casadi_function("temporal_modes", slice(0, 2 * rr))
            s2 = self._spline.casadi_function("temporal_residual", slice(2 * rr + 2, 2 * rr + 4))
            p = ca.MX.sym("p", 2)
            self._casadi_cache["noise"] = ca.Function(
                "temporal_rows", [p], [ca.vertcat(phi(p), s2(p))]
            )
        return self._casadi_cache["noise"]

    def mean_function(self):
        """CasADi ``Function`` ``[x; y] -> [mean_u; mean_v]`` (the spline of the mean)."""
        if "mean" not in self._casadi_cache:
            self._casadi_cache["mean"] = self._spline.casadi_function(
                "temporal_mean", slice(2 * self.r_, 2 * self.r_ + 2)
            )
        return self._casadi_cache["mean"]

    def modes_function(self):
        """CasADi ``Function`` ``[x; y] -> [phi_u (r); phi_v (r)]`` (the spline of the modes)."""
        if "phi" not in self._casadi_cache:
            self._casadi_cache["phi"] = self._spline.casadi_function(
                "temporal_modes", slice(0, 2 * self.r_)
            )
        return self._casadi_cache["phi"]

    # ------------------------------------------------------------------ reference comparison
    def floor(self, snapshots: Snapshots) -> tuple[float, np.ndarray]:
        """The model floor on other reference ``snapshots`` (same grid): the best ``theta``
        for them, and its relative full-field error overall and per snapshot (T,). One pass
        over the snapshots (:func:`project`)."""
        if 2 * snapshots.n_locations != self.mean_.size:
            rows = 2 * snapshots.n_locations
            raise ValueError(f"snapshots have {rows} rows, the model {self.mean_.size}")
        A, energy = project(snapshots, self.mean_, self.modes_)
        return self.floor_of(np.asarray(snapshots.t, dtype=float), A, energy)

    def floor_of(
        self, times: np.ndarray, A: np.ndarray, energy: np.ndarray
    ) -> tuple[float, np.ndarray]:
        """:meth:`floor` of reference snapshots at ``times`` (T,) given by their coefficients
        ``A`` (r, T) in the model's modes about its mean and their centred energy (T,)."""
        G = self.design(times)
        theta = _lstsq(G.reshape(self.r_ * times.size, self.n_params_), A.T.ravel())
        fit = np.einsum("tkp,p->kt", G, np.asarray(theta, dtype=float))
        tail = np.maximum(energy - np.sum(A**2, axis=0), 0.0)
        per = np.sqrt(tail + np.sum((A - fit) ** 2, axis=0))
        denom = np.sqrt(np.mean(energy))
        per = per / denom if denom > 0 else np.zeros(times.size)
        return float(np.sqrt(np.mean(per**2))), per

    def describe(self) -> str:
        """One line: the model, its size and floor."""
        return (
            f"{self.kind} model: r={self.r_} modes, p={self.n_params_} unknowns, "
            f"floor {self.floor_:.3g}"
        )

    def to_dict(self) -> dict:
        """JSON-ready description (kind, sizes, frequencies, floor, residual, warnings)."""
        return {
            "kind": self.kind,
            "description": self.describe(),
            "modes": self.r_,
            "unknowns": self.n_params_,
            "frequencies": self.frequencies_.tolist(),
            "periods": (2 * np.pi / self.frequencies_).tolist(),
            "floor": self.floor_,
            "record": list(self.record_),
            "residual_time": self.residual_time_,
            "cost_window": self.cost_window_,
            "warnings": [w.to_dict() for w in self.warnings_],
        }


#: Snapshots used to estimate the interpolation error between grid points.
SUBGRID_SNAPSHOTS = 16


def subgrid_variance(snapshots: Snapshots) -> np.ndarray:
    """Variance (2n,) of the cubic splines' interpolation error between grid points.

    The grid's own data estimate it: splines through every other node (the four half grids
    of x and y parities) predict the nodes they leave out, and splines through every fourth
    node give the rate at which the error falls with the spacing (``h^4`` for a smooth field,
    slower at kinks: coasts, fronts); the full grid's error is the half grid's divided by
    ``2^rate`` (rate clipped to 1..4; averaged over :data:`SUBGRID_SNAPSHOTS` snapshots spread
    over the record). Smooth, well-resolved flows give almost nothing; sharp fronts, coasts
    and coarse grids do not: between the grid points the field is then not what the splines
    say, and samples there carry that error as noise.
    """
    ny, nx = snapshots.shape
    n = snapshots.n_locations
    if nx < 8 or ny < 8:
        return np.zeros(2 * n)
    x, y = np.asarray(snapshots.x, float), np.asarray(snapshots.y, float)
    pick = np.unique(np.linspace(0, snapshots.t.size - 1, SUBGRID_SNAPSHOTS).astype(int))
    fields = np.concatenate(snapshots.frames(pick))  # (2K, ny, nx)
    fields = np.nan_to_num(np.transpose(fields, (2, 1, 0)), nan=0.0)  # (nx, ny, 2K)
    sq = np.zeros((nx, ny, fields.shape[2]))
    count = np.zeros((nx, ny, 1))
    gx, gy = np.meshgrid(x, y, indexing="ij")
    for px in (0, 1):
        for py in (0, 1):
            ix, iy = np.arange(px, nx, 2), np.arange(py, ny, 2)
            half = Spline2D.interpolate(x[ix], y[iy], fields[np.ix_(ix, iy)])
            left = np.ones((nx, ny), bool)
            left[np.ix_(ix, iy)] = False  # nodes this half grid leaves out
            inside = (gx >= x[ix[0]]) & (gx <= x[ix[-1]]) & (gy >= y[iy[0]]) & (gy <= y[iy[-1]])
            use = left & inside
            pred = half(gx[use], gy[use])
            sq[use] += (pred - fields[use]) ** 2
            count[use] += 1
    K = pick.size
    mean_sq = sq / np.maximum(count, 1)  # nodes no half grid leaves out inside its span: 0
    per_u = mean_sq[:, :, :K].mean(axis=2).T.ravel()[snapshots.cells]
    per_v = mean_sq[:, :, K:].mean(axis=2).T.ravel()[snapshots.cells]
    rate = _convergence_rate(x, y, fields, gx, gy)
    return np.concatenate([per_u, per_v]) / 4.0**rate


def _convergence_rate(x, y, fields, gx, gy) -> float:
    """How fast the splines' error falls as the spacing halves (log2 of the error ratio of
    every fourth and every other node at the nodes both leave out; 4 for a cubic's smooth
    case; 2, the cautious guess, when the grid is too small to tell)."""
    nx, ny = x.size, y.size
    if nx < 13 or ny < 13:
        return 2.0
    errors = []
    for step in (2, 4):
        ix, iy = np.arange(0, nx, step), np.arange(0, ny, step)
        spline = Spline2D.interpolate(x[ix], y[iy], fields[np.ix_(ix, iy)])
        odd = np.ones((nx, ny), bool)
        odd[::2, ::2] = False
        span = (gx <= x[ix[-1]]) & (gy <= y[iy[-1]])
        use = odd & span & (np.arange(nx)[:, None] < ix[-1]) & (np.arange(ny)[None, :] < iy[-1])
        errors.append(np.sqrt(np.mean((spline(gx[use], gy[use]) - fields[use]) ** 2)))
    if not errors[0] > 0:
        return 4.0
    return float(np.clip(np.log2(errors[1] / errors[0]), 1.0, 4.0))


def _parts(floor: float, estimation: float, span) -> dict:
    return {
        "total": float(np.hypot(floor, estimation)),
        "floor": float(floor),
        "estimation": float(estimation),
        "span": [float(span[0]), float(span[1])],
    }


def reference_rms(pod: POD) -> float:
    """RMS of the entries (u and v) of the snapshots ``pod`` was fitted to, from the POD
    alone: ``sqrt((||X - mean||_F^2 + T ||mean||^2) / (2n T))``."""
    rows, T = pod.modes_.shape[0], pod.coefficients_.shape[1]
    return float(np.sqrt((pod.total_energy_ + T * float(pod.mean_ @ pod.mean_)) / (rows * T)))


def project(
    snapshots: Snapshots, mean: np.ndarray, modes: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients ``(r, T)`` of ``snapshots`` in ``modes`` (2n, r) about ``mean`` (2n,),
    and their centred energy ``||x(t) - mean||^2`` (T,): one pass, a block at a time."""
    T = snapshots.n_snapshots
    A, energy = np.empty((modes.shape[1], T)), np.empty(T)
    at_mean = modes.T @ mean
    for sl, X in snapshots.column_blocks(CHUNK):
        A[:, sl] = modes.T @ X - at_mean[:, None]
        energy[sl] = np.sum((X - mean[:, None]) ** 2, axis=0)
    return A, energy


def _correlation_time(times: np.ndarray, R: np.ndarray) -> float:
    """Integral time scale of the rows of ``R`` (k, T) at ``times``: the summed normalised
    autocovariance integrated to its first zero crossing (at least half a sample spacing)."""
    T = times.size
    if T < 3:
        return float(times[-1] - times[0]) if T > 1 else 0.0
    dt = float(np.median(np.diff(times)))
    R = np.asarray(R, dtype=float)
    uniform = np.linspace(times[0], times[-1], T)
    if not np.allclose(np.diff(times), dt, rtol=1e-6, atol=0):
        R = np.array([np.interp(uniform, times, row) for row in R])
    R = R - R.mean(axis=1, keepdims=True)
    f = np.fft.rfft(R, n=2 * T, axis=1)
    ac = np.fft.irfft(np.sum(np.abs(f) ** 2, axis=0), n=2 * T)[:T]
    if not ac[0] > 0:
        return 0.5 * dt
    ac = ac / ac[0] * T / np.arange(T, 0, -1)  # unbiased estimate of the correlation
    neg = np.flatnonzero(ac[: T // 2] <= 0)
    stop = int(neg[0]) if neg.size else T // 2
    return float(dt * (0.5 + np.sum(ac[1:stop])))


def _nearest(axis: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Index of the nearest entry of the increasing ``axis`` to each of ``values``."""
    i = np.clip(np.searchsorted(axis, values), 1, axis.size - 1)
    return np.where(values - axis[i - 1] <= axis[i] - values, i - 1, i)


def _lstsq(B: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares (minimum-norm) solution of ``B c = y``."""
    if B.shape[1] == 0:
        return np.zeros((0, *y.shape[1:]))
    return np.linalg.lstsq(B, y, rcond=None)[0]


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


def _mx_column(a):
    """A CasADi (N, 1) MX from an MX, a list of MX scalars or numbers."""
    import casadi as ca

    if isinstance(a, (list, tuple)):
        a = ca.vertcat(*a)
    return ca.vec(a if isinstance(a, ca.MX) else ca.MX(ca.DM(np.asarray(a, dtype=float))))


def trapezoid_weights(t: np.ndarray) -> np.ndarray:
    """Trapezoid quadrature weights (N,) on nodes ``t`` (a single node gets weight 0)."""
    t = np.asarray(t, dtype=float).ravel()
    w = np.zeros_like(t)
    if t.size > 1:
        d = np.diff(t)
        w[:-1] += d / 2
        w[1:] += d / 2
    return w


def trapezoid_weights_casadi(t):
    """:func:`trapezoid_weights` of a CasADi (N, 1) column (N >= 2)."""
    import casadi as ca

    d = t[1:] - t[:-1]
    z = ca.MX.zeros(1, 1)
    return (ca.vertcat(d, z) + ca.vertcat(z, d)) / 2
