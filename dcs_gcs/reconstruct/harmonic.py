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

The mean and modes are interpolated in space by C2 tensor-product cubic B-splines through
the grid values (not-a-knot end conditions; masked cells count as zero velocity). The same
knots and coefficients are evaluated by numpy and by a CasADi ``Function.bspline`` (for the
NLP), so both agree to rounding. Positions are clamped to the domain before evaluation.

Errors are *relative full-field errors*: ``||X_hat - X||_F / ||X - mean||_F`` over the grid
and the snapshot times (the normalisation of :meth:`dcs_gcs.pod.POD.truncation_error`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline
from scipy.optimize import minimize_scalar

from dcs_gcs.flow import Bounds, Snapshots
from dcs_gcs.pod import POD

#: Default sensor sampling interval (flow time) at which E counts information along a path.
SAMPLE_DT = 0.01


@dataclass(frozen=True)
class _Spline2D:
    """Tensor-product B-spline with ``F`` outputs: knots ``tx``, ``ty``; coefficients
    ``(ncx, ncy, F)``; degrees ``kx``, ``ky``."""

    tx: np.ndarray
    ty: np.ndarray
    coef: np.ndarray
    kx: int
    ky: int

    @classmethod
    def interpolate(cls, x: np.ndarray, y: np.ndarray, values: np.ndarray) -> _Spline2D:
        """Interpolating spline through ``values`` ``(nx, ny, F)`` on the grid ``x``, ``y``."""
        kx, ky = min(3, x.size - 1), min(3, y.size - 1)
        sx = make_interp_spline(x, values, k=kx, axis=0)
        sy = make_interp_spline(y, sx.c, k=ky, axis=1)  # BSpline keeps its axis first
        return cls(sx.t, sy.t, np.ascontiguousarray(np.swapaxes(sy.c, 0, 1)), kx, ky)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Values ``(N, F)`` at points ``x``, ``y`` (N,) inside the knot span."""
        bx = BSpline.design_matrix(x, self.tx, self.kx)
        by = BSpline.design_matrix(y, self.ty, self.ky).toarray()
        ncx, ncy, nf = self.coef.shape
        tmp = (bx @ self.coef.reshape(ncx, ncy * nf)).reshape(-1, ncy, nf)
        return np.einsum("nyf,ny->nf", tmp, by)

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


class HarmonicModel:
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
        X = snapshots.matrix()
        if X.shape[0] != pod.modes_.shape[0]:
            raise ValueError(
                f"POD has {pod.modes_.shape[0]} rows but the snapshots have {X.shape[0]}"
            )
        if period is not None and not period > 0:
            raise ValueError(f"period must be positive, got {period}")
        if n_harmonics is not None and n_harmonics < 0:
            raise ValueError(f"n_harmonics must be >= 0, got {n_harmonics}")
        times = np.asarray(snapshots.t, dtype=float)
        Xc = X - pod.mean_[:, None]
        total = float(np.einsum("ij,ij->", Xc, Xc))
        k_max = min(self.max_modes, pod.modes_.shape[1])
        if r is not None:
            if not 1 <= r <= pod.modes_.shape[1]:
                raise ValueError(f"r must be in 1..{pod.modes_.shape[1]}, got {r}")
            k_max = max(k_max, r)
        A = pod.modes_[:, :k_max].T @ Xc  # (k_max, T) true coefficients
        self.fluctuation_energy_ = total / times.size
        self.velocity_rms_ = float(np.sqrt(np.mean(X**2)))
        self.bounds_ = Bounds(
            float(snapshots.x[0]),
            float(snapshots.x[-1]),
            float(snapshots.y[0]),
            float(snapshots.y[-1]),
        )
        steady = total <= 1e-24 * max(1.0, float(np.einsum("ij,ij->", X, X)))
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
        self.n_params_ = int(terms.shape[0])
        self.mean_ = pod.mean_.copy()
        self.modes_ = pod.modes_[:, : self.r_].copy()
        Ar = A[: self.r_]
        self.theta_best_ = self._least_squares_theta(Ar, times)
        self.coef_rms_ = np.sqrt(np.mean(Ar**2, axis=1))
        rms = np.maximum(self.coef_rms_, 1e-12 * max(1.0, float(self.coef_rms_.max(initial=0))))
        self.prior_precision_ = 1.0 / (self.prior_scale * rms[terms[:, 0]]) ** 2
        self.gram_ = np.where(terms[:, 1] == 0, 1.0, 0.5)
        fit = self.modes_ @ self.coefficients(self.theta_best_, times)
        per = np.linalg.norm(Xc - fit, axis=0)
        self.floor_over_time_ = (
            np.zeros(times.size) if steady else per / np.sqrt(total / times.size)
        )
        self.floor_ = float(np.sqrt(np.mean(self.floor_over_time_**2)))
        self._build_splines(snapshots)
        self._casadi_cache: dict = {}
        return self

    def _choose(self, states):
        size = [s for s in states if len(s[1]) <= self.max_params] or states
        meet = [s for s in size if s[2] <= self.target_floor]
        if not meet:
            best = min(s[2] for s in size)
            meet = [s for s in size if s[2] <= 1.1 * best]
        # equal term sets reached from different r tie up to rounding: prefer fewer modes
        return min(meet, key=lambda s: (len(s[1]), float(f"{s[2]:.9g}"), s[0]))

    def _least_squares_theta(self, A: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Best ``theta`` for true coefficients ``A`` (r, T) at ``times`` (per-mode LS)."""
        B = self.basis(times)
        theta = np.zeros(self.n_params_)
        for k in range(self.r_):
            sel = np.flatnonzero(self.terms_[:, 0] == k)
            if sel.size:
                theta[sel] = _lstsq(B[:, self.terms_[sel, 1]], A[k])
        return theta

    def _build_splines(self, snapshots: Snapshots) -> None:
        ny, nx = snapshots.shape
        empty = np.empty((0, ny, nx))
        self._grid = Snapshots(snapshots.x, snapshots.y, np.empty(0), empty, empty, snapshots.valid)
        n = snapshots.n_locations
        stacked = np.concatenate(
            [self.modes_[:n], self.modes_[n:], self.mean_[:n, None], self.mean_[n:, None]], axis=1
        )  # (n, 2r + 2): phi_u, phi_v, mean_u, mean_v
        grid = np.zeros((snapshots.valid.size, stacked.shape[1]))
        grid[snapshots.cells] = stacked
        values = grid.reshape(ny, nx, -1).transpose(1, 0, 2)  # (nx, ny, F)
        self._spline = _Spline2D.interpolate(
            np.asarray(snapshots.x, float), np.asarray(snapshots.y, float), values
        )

    # ------------------------------------------------------------------ evaluation
    def basis(self, t: np.ndarray | float) -> np.ndarray:
        """Harmonic basis ``b(t)`` shaped ``(T, 2H + 1)``."""
        return _basis(np.atleast_1d(np.asarray(t, dtype=float)), self.omega_, self.n_harmonics_)

    def coefficients(self, theta: np.ndarray, t: np.ndarray | float) -> np.ndarray:
        """POD coefficients ``a(t)`` ``(r, T)`` of parameters ``theta`` (p,)."""
        C = np.zeros((self.r_, 2 * self.n_harmonics_ + 1))
        np.add.at(C, (self.terms_[:, 0], self.terms_[:, 1]), np.asarray(theta, dtype=float))
        return C @ self.basis(t).T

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

    def _clamp(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        b = self.bounds_
        x = np.clip(np.atleast_1d(np.asarray(x, dtype=float)), b.xmin, b.xmax)
        y = np.clip(np.atleast_1d(np.asarray(y, dtype=float)), b.ymin, b.ymax)
        return np.broadcast_arrays(x, y)

    def _eval(self, x, y) -> np.ndarray:
        x, y = self._clamp(x, y)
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

    def rows(self, t: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Design matrix ``(2N, p)`` of N measurements (u rows, then v rows) in ``theta``."""
        t, x, y = (np.atleast_1d(np.asarray(a, dtype=float)).ravel() for a in (t, x, y))
        phi = self.modes_at(x, y)  # (2N, r)
        b = self.basis(np.concatenate([t, t]))  # (2N, 2H + 1)
        return phi[:, self.terms_[:, 0]] * b[:, self.terms_[:, 1]]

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

        ``M = sum_i w_i H_i^T H_i / (sigma^2 sample_dt)``: ``H_i`` (2, p) the rows of node
        ``i``, ``w_i`` quadrature weights in flow time (default: trapezoid on ``t``), so ``M``
        approximates the information of a sensor sampling ``(u, v)`` every ``sample_dt``
        along the path with noise ``sigma`` (domain velocity units, each component),
        independent of the number of nodes.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
        w = trapezoid_weights(t) if weights is None else np.asarray(weights, float).ravel()
        H = self.rows(t, x, y)
        w2 = np.concatenate([w, w])
        return (H * w2[:, None]).T @ H / (sigma**2 * sample_dt)

    def expected_error(
        self,
        t: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        sigma: float,
        weights: np.ndarray | None = None,
        sample_dt: float = SAMPLE_DT,
    ) -> float:
        """Expected relative full-field error E caused by noise, for samples along a path.

        ``E = sqrt( trace(Q (M + P)^-1) / e_fluct )`` where

        * ``M`` is :meth:`information` (noise ``sigma`` per component, samples every
          ``sample_dt`` flow time along the path, trapezoid weights on the nodes ``t``);
        * ``P = diag(prior_precision_)`` is the prior (see the class docstring), so E is
          finite with few or no samples (with none, ``E = sqrt(sum(gram_ /
          prior_precision_) / e_fluct)``, of order one: about the square root of the number
          of harmonics per mode);
        * ``Q = I_r kron diag(1, 1/2, ..., 1/2)`` is the full-field squared-error metric
          averaged over one period (the modes are orthonormal over the grid);
        * ``e_fluct`` is :attr:`fluctuation_energy_`.

        So ``E^2`` is the posterior expected mean-square full-field error over a period,
        relative to the mean-square field fluctuation: E is a relative RMS error on the same
        scale as :attr:`floor_` (it excludes the model floor itself; the expected total is
        about ``sqrt(E^2 + floor_^2)``).
        """
        if self.n_params_ == 0 or self.fluctuation_energy_ == 0:
            return 0.0
        M = self.information(t, x, y, sigma, weights, sample_dt)
        A = M + np.diag(self.prior_precision_)
        L = np.linalg.cholesky(A)
        Linv = np.linalg.solve(L, np.eye(A.shape[0]))
        tr = float(np.einsum("ij,ij,j->", Linv, Linv, self.gram_))
        return float(np.sqrt(tr / self.fluctuation_energy_))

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
        this term (measured: 0.35 s at N = 60, 1.2 s at 100, 13.5 s at 200); passing
        ``hess_lag`` built as ``triu(jacobian(gradient(L, x), x))`` avoids it (0.02-0.05 s)
        and solves in the same iterations. E is an integral, so a modest number of nodes
        (e.g. 50-100 with their own weights) represents it well.
        """
        import casadi as ca

        t, x, y = (_mx_column(a) for a in (t, x, y))
        if self.n_params_ == 0 or self.fluctuation_energy_ == 0:
            return ca.MX(0)
        N = t.shape[0]
        w = trapezoid_weights_casadi(t) if weights is None else _mx_column(weights)
        rr, p = self.r_, self.n_params_
        b = self.bounds_
        pts = ca.horzcat(ca.fmin(ca.fmax(x, b.xmin), b.xmax), ca.fmin(ca.fmax(y, b.ymin), b.ymax))
        phi = self._phi_function().map(N)(pts.T).T  # (N, 2r): phi_u then phi_v
        cols = {0: ca.MX.ones(N, 1)}
        for h in sorted({(j + 1) // 2 for j in self.terms_[:, 1] if j > 0}):
            cols[2 * h - 1] = ca.cos(h * self.omega_ * t)
            cols[2 * h] = ca.sin(h * self.omega_ * t)
        B = ca.horzcat(*[cols[int(j)] for j in self.terms_[:, 1]])  # (N, p)
        modes = [int(k) for k in self.terms_[:, 0]]
        W = ca.repmat(w, 1, p)
        M = 0
        for offset in (0, rr):  # u rows, then v rows
            Z = phi[:, [offset + k for k in modes]] * B  # (N, p) measurement rows
            M = M + ca.mtimes((Z * W).T, Z)
        A = M / (sigma**2 * sample_dt) + ca.diag(ca.DM(self.prior_precision_))
        tr = ca.trace(ca.solve(A, ca.diag(ca.DM(self.gram_))))
        return ca.sqrt(tr / self.fluctuation_energy_)

    def _phi_function(self):
        if "phi" not in self._casadi_cache:
            self._casadi_cache["phi"] = self._spline.casadi_function(
                "harmonic_modes", slice(0, 2 * self.r_)
            )
        return self._casadi_cache["phi"]

    def mean_function(self):
        """CasADi ``Function`` ``[x; y] -> [mean_u; mean_v]`` (the spline of the mean)."""
        if "mean" not in self._casadi_cache:
            self._casadi_cache["mean"] = self._spline.casadi_function(
                "harmonic_mean", slice(2 * self.r_, 2 * self.r_ + 2)
            )
        return self._casadi_cache["mean"]

    def modes_function(self):
        """CasADi ``Function`` ``[x; y] -> [phi_u (r); phi_v (r)]`` (the spline of the modes)."""
        return self._phi_function()

    # ------------------------------------------------------------------ reference comparison
    def floor(self, snapshots: Snapshots) -> tuple[float, np.ndarray]:
        """The model floor on other reference ``snapshots`` (same grid): the best ``theta``
        for them, and its relative full-field error overall and per snapshot (T,)."""
        X = snapshots.matrix()
        if X.shape[0] != self.mean_.size:
            raise ValueError(f"snapshots have {X.shape[0]} rows, the model {self.mean_.size}")
        times = np.asarray(snapshots.t, dtype=float)
        Xc = X - self.mean_[:, None]
        theta = self._least_squares_theta(self.modes_.T @ Xc, times)
        res = Xc - self.modes_ @ self.coefficients(theta, times)
        denom = np.sqrt(np.mean(np.sum(Xc**2, axis=0)))
        per = np.linalg.norm(res, axis=0) / denom if denom > 0 else np.zeros(times.size)
        return float(np.sqrt(np.mean(per**2))), per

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


def _nearest(axis: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Index of the nearest entry of the increasing ``axis`` to each of ``values``."""
    i = np.clip(np.searchsorted(axis, values), 1, axis.size - 1)
    return np.where(values - axis[i - 1] <= axis[i] - values, i - 1, i)


def _lstsq(B: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares solution of ``B c = y`` by thin QR (``B`` full column rank)."""
    if B.shape[1] == 0:
        return np.zeros((0, *y.shape[1:]))
    Q, R = np.linalg.qr(B)
    return np.linalg.lstsq(R, Q.T @ y, rcond=None)[0]


def _highest(terms: np.ndarray) -> int:
    """Highest harmonic among ``terms`` (0 if none)."""
    return int((terms[:, 1].max(initial=0) + 1) // 2)


def _mx_column(a):
    """A CasADi (N, 1) MX from an MX, a list of MX scalars or numbers."""
    import casadi as ca

    if isinstance(a, (list, tuple)):
        a = ca.vertcat(*a)
    return ca.vec(a if isinstance(a, ca.MX) else ca.MX(ca.DM(np.asarray(a, dtype=float))))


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
