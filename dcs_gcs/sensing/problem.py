"""The sensing problem: snapshots, their POD, the number of modes, noise and the scoring.

Error definition (used by every method and reported by :class:`~dcs_gcs.sensing.Selection`)
------------------------------------------------------------------------------------------
Sensors at a set ``L`` of locations measure u and v (rows ``L`` and ``n + L`` of the snapshot
matrix ``X`` ``(2n, T)``) at every snapshot, with additive Gaussian noise of standard deviation
``sigma`` (velocity units of the flow). The POD coefficients of the first ``r`` modes ``Phi``
are fitted by least squares, ``A = pinv(Phi_L) (y_L - mean_L)`` (pseudo-inverse truncated at
``RCOND = 1e-6`` of the largest singular value, or of the largest row norm of ``Phi``: a
nearly blind set reads as missing those modes instead of amplifying the residual a
millionfold), and the field is
``X_hat = mean + Phi A``. The error is the full-field relative L2 error over all snapshots,
relative to the *fluctuation* norm (the stricter choice)::

    error = ||X_hat - X||_F / ||X - mean||_F.

Because ``Phi^T (X - mean) = C_r`` (the fitted coefficients) and ``Phi`` is orthonormal, this
splits exactly into ``error^2 = floor^2 + ||A - C_r||_F^2 / ||X - mean||_F^2``, where
``floor = ||X' - Phi C_r||_F / ||X'||_F`` is the POD truncation error of the ``r`` modes
(``pod_floor``): no linear reconstruction with these modes does better. Only the ``2m`` measured
rows are needed, O(m r T) per set, never a full-field product.

With noise, :meth:`SensingProblem.evaluate` reports both the error of one seeded noise
realisation and its expectation ``floor^2 + ||A_0 - C_r||^2 + T sigma^2 ||pinv(Phi_L)||_F^2``
(divided by ``||X'||^2``; ``A_0`` is the noise-free fit). Methods *choose* by the expectation
(the search criterion below), never by one noise draw, so no method is tuned to the draw it is
then scored on.

The snapshots themselves are read only there: the ``2m`` measured rows over every snapshot
(one pass, :meth:`~dcs_gcs.flow.Snapshots.matrix_rows`; a lazily loaded record is never held
whole); everything else is the POD's modes and coefficients.

Search criterion (cheap, batched)
---------------------------------
With ``Y = U_k S_k`` (the ``k >= r`` kept modes, scaled), ``X'_L ~ Y_L``, and the fit residual
``A - C_r`` lives in coefficient space: ``[-(I - P) S_r, M^+ Phi_L^T Y_L,tail]`` with
``M = Phi_L^T Phi_L`` and ``P`` the projector onto the modes the set observes (a set blind to a
mode scores as missing that mode's energy). Per-location blocks ``Phi_i^T Phi_i`` and
``Phi_i^T Y_i,tail`` are summed, so a set costs O(m r k) and thousands are scored at once by
batched eigendecompositions; only the energy beyond ``k`` modes at the measured rows is left out
(the exact :meth:`~SensingProblem.evaluate` includes it).
"""

from __future__ import annotations

import numpy as np

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import Snapshots
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct.static import RCOND, mode_scale, noise_draw, truncated_pinv
from dcs_gcs.sensing.mask import KeepOut, allowed_candidates
from dcs_gcs.sensing.swap import swap_parts

#: Modes kept for the search criterion beyond the ``r`` used (at least this many in all).
MIN_BASIS_MODES = 40
#: Modes used by default have ``s_j > RESOLVED * s_1``: below that a mode's shape is rounding
#: (it differs between exact and randomised POD, and with the BLAS thread count), and its
#: energy, under 1e-20 of the first mode's, changes no error that matters.
RESOLVED = 1e-10
#: Differences of the relative error below which two scores tie and an exchange is not
#: worth taking: errors this small are rounding (every full-rank set of a flow that r modes
#: resolve scores ~1e-11).
ABS_TOLERANCE = 1e-12
#: Scores this close (relative) are ties, broken by the lowest candidate index: the double
#: gyre is symmetric, and rounding alone (another BLAS thread count) must not pick the mirror.
TIE = 1e-6


def first_best(values: np.ndarray, maximise: bool = False, atol: float = 0.0) -> int:
    """Index of the best of ``values`` (lowest index among ties within :data:`TIE`
    relative, or ``atol`` absolute)."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0
    best = finite.max() if maximise else finite.min()
    slack = max(TIE * abs(best), atol)
    near = values >= best - slack if maximise else values <= best + slack
    return int(np.flatnonzero(near)[0])


class SensingProblem:
    """Everything the selection methods share for ``m`` waypoints.

    Parameters
    ----------
    snapshots
        The flow sampled on its grid; candidates are its valid cells (``snapshots.points``).
    m
        Number of waypoints (locations).
    pod
        A POD fitted to ``snapshots.matrix()`` (fitted here, randomised, when ``None``).
    modes
        Number of POD modes ``r``. ``None``: ``2m`` (what ``m`` locations determine), capped
        by the resolved modes (:data:`RESOLVED`) and, with noise, by the modes above the
        noise (mode ``j`` is kept while ``s_j^2 > T sigma^2 n / m``: its energy exceeds the
        noise it brings in through an isotropic design of ``m`` of ``n`` locations).
    noise
        Measurement noise ``sigma`` (standard deviation, velocity units of the flow).
    keep_out
        Candidates no waypoint may take (see :func:`~dcs_gcs.sensing.allowed_candidates`).
    seed
        Seed of the scoring noise realisation (the methods draw from their own streams).

    Attributes
    ----------
    n, T : locations and snapshots.
    r : modes used.
    basis : (2n, kb) the POD modes the search criterion uses (``kb = max(40, 4r)`` at most).
    allowed : (n,) candidates a waypoint may take.
    pod_floor : truncation error of the ``r`` modes.
    """

    def __init__(
        self,
        snapshots: Snapshots,
        m: int,
        *,
        pod: POD | None = None,
        modes: int | None = None,
        noise: float = 0.0,
        keep_out: KeepOut = None,
        seed: int = 0,
    ):
        if not isinstance(m, int | np.integer) or isinstance(m, bool) or m < 1:
            raise DcsError(f"number of waypoints m must be an integer >= 1, got {m!r}")
        if not np.isfinite(noise) or noise < 0:
            raise DcsError(f"noise sigma must be a finite number >= 0, got {noise!r}")
        if modes is not None and (isinstance(modes, bool) or int(modes) != modes or modes < 1):
            raise DcsError(f"number of modes must be an integer >= 1, got {modes!r}")
        self.snapshots = snapshots
        self.n, self.T = snapshots.n_locations, snapshots.n_snapshots
        self.m = int(m)
        self.noise = float(noise)
        self.seed = int(seed)
        self.allowed = allowed_candidates(snapshots.points, keep_out)
        n_allowed = int(self.allowed.sum())
        if self.m > n_allowed:
            where = " outside the keep-out areas" if n_allowed < self.n else ""
            raise DcsError(
                f"m = {self.m} waypoints but only {n_allowed} candidate locations{where}"
            )
        bound = min(2 * self.n, self.T - 1)
        if modes is not None and modes > bound:
            raise DcsError(
                f"{modes} modes requested but {self.T} snapshots of {self.n} locations "
                f"have at most {bound}"
            )
        want = int(modes) if modes is not None else 2 * self.m
        if pod is None:
            pod = POD(min(bound, max(MIN_BASIS_MODES, 2 * want)), seed=seed).fit(snapshots)
        else:
            problem = pod.mismatch(snapshots)
            if problem is not None:
                raise DcsError(problem)
        self.pod = pod
        k = pod.modes_.shape[1]
        if modes is None:
            resolved = int(np.sum(pod.singular_values_ > RESOLVED * pod.singular_values_[0]))
            r = min(want, max(min(pod.rank, resolved), 1), k)
            if self.noise > 0:
                above = pod.singular_values_**2 > self.T * self.noise**2 * self.n / self.m
                r = min(r, max(int(above.sum()), 1))
        elif modes > k:
            raise DcsError(f"{modes} modes requested but the POD keeps only {k}")
        else:
            r = int(modes)
        self.r = r
        self.total = pod.total_energy_
        self.pod_floor = pod.truncation_error(r)
        self._tail_energy = self.pod_floor**2 * self.total
        s = pod.singular_values_
        self.Phi = pod.modes_[:, :r]
        self.C = pod.coefficients_[:r]
        self._s_r = s[:r]
        kb = min(k, max(MIN_BASIS_MODES, 4 * r))  # search basis (an exact POD keeps them all)
        self.basis = pod.modes_[:, :kb]
        Ytail = pod.modes_[:, r:kb] * s[r:kb]
        self._Ytail = Ytail
        self._scale = mode_scale(self.Phi)
        n = self.n
        # Per-location blocks: Phi_i^T Phi_i (n, r, r) and Phi_i^T Ytail_i (n, r, k - r).
        Pu, Pv = self.Phi[:n], self.Phi[n:]
        self._G = np.einsum("ia,ib->iab", Pu, Pu) + np.einsum("ia,ib->iab", Pv, Pv)
        self._H = np.einsum("ia,ib->iab", Pu, Ytail[:n]) + np.einsum("ia,ib->iab", Pv, Ytail[n:])

    # ------------------------------------------------------------------ helpers
    def rows(self, locations: np.ndarray) -> np.ndarray:
        """Snapshot-matrix rows ``(2m,)`` of ``locations``: u rows then v rows."""
        return self.snapshots.rows(locations)

    # ------------------------------------------------------------------ search criterion
    def _criterion(self, M: np.ndarray, H: np.ndarray) -> np.ndarray:
        """Expected relative errors of sets with summed blocks ``M`` (N, r, r), ``H``.

        ``M = Phi_L^T Phi_L`` and ``H = Phi_L^T Y_L,tail``; the truncated pseudo-inverse of
        :data:`RCOND` gives ``A - C_r = [-(I - P) S_r, M^+ H]`` (``P`` the projector onto
        the observed modes) and the noise term ``sigma^2 T trace(M^+)``.
        """
        N = M.shape[0]
        if self.total <= 0:
            return np.zeros(N)
        lam, V = np.linalg.eigh(M)
        keep = lam > (RCOND**2) * np.maximum(lam[:, -1:], self._scale**2)
        inv = np.where(keep, 1.0 / np.where(keep, lam, 1.0), 0.0)
        VH = np.einsum("nji,njk->nik", V, H)
        err2 = self._tail_energy + np.einsum("ni,nik->n", inv**2, VH**2)
        unseen = np.einsum("nij,i->nj", V**2, self._s_r**2)
        err2 = err2 + np.where(keep, 0.0, unseen).sum(axis=1)
        if self.noise > 0:
            err2 = err2 + self.T * self.noise**2 * inv.sum(axis=1)
        return np.sqrt(np.maximum(err2, 0.0) / self.total)

    def search_errors(self, sets: np.ndarray) -> np.ndarray:
        """Search criterion (expected relative error) of location sets ``(N, m')``."""
        sets = np.atleast_2d(np.asarray(sets, dtype=int))
        return self._criterion(self._G[sets].sum(axis=1), self._H[sets].sum(axis=1))

    def swap_errors(self, locations: np.ndarray, j: int, candidates: np.ndarray) -> np.ndarray:
        """Search criterion of ``locations`` with entry ``j`` replaced by each candidate.

        By low-rank updates of the kept part (:mod:`dcs_gcs.sensing.swap`) where they are
        valid, else by the batched criterion; both give the same values.
        """
        keep = np.delete(np.asarray(locations, dtype=int), j)
        candidates = np.asarray(candidates, dtype=int)
        parts = None
        if self.total > 0:
            parts = swap_parts(
                self.Phi, self._Ytail, self._s_r, self.n, self.rows(keep), candidates
            )
        if parts is None:
            return self._swap_generic(keep, candidates)
        excess, unseen, noise_trace, ok = parts
        err2 = self._tail_energy + excess + unseen
        if self.noise > 0:
            err2 = err2 + self.T * self.noise**2 * noise_trace
        out = np.sqrt(np.maximum(err2, 0.0) / self.total)
        if not ok.all():
            out[~ok] = self._swap_generic(keep, candidates[~ok])
        return out

    def _swap_generic(self, keep: np.ndarray, candidates: np.ndarray) -> np.ndarray:
        M = self._G[keep].sum(axis=0) + self._G[candidates]
        H = self._H[keep].sum(axis=0) + self._H[candidates]
        return self._criterion(M, H)

    def block_gram(self) -> np.ndarray:
        """``Phi_i^T Phi_i`` ``(n, r, r)`` of every location."""
        return self._G

    # ------------------------------------------------------------------ exact evaluation
    def evaluate(self, locations: np.ndarray) -> tuple[float, float]:
        """``(error, expected_error)`` of a set, exactly (see the module docstring).

        ``error`` includes one noise realisation drawn from ``seed`` (the same for every
        method scored with the same seed and ``m``); without noise the two are equal.
        """
        rows = self.rows(locations)
        XL = self.snapshots.matrix_rows(rows) - self.pod.mean_[rows, None]
        PhiL = self.Phi[rows]
        R = XL - PhiL @ self.C
        pinv = truncated_pinv(PhiL, self._scale)
        D = pinv @ R - (np.eye(self.r) - pinv @ PhiL) @ self.C  # A - C_r, noise free
        clean = float(np.einsum("ij,ij->", D, D))
        if self.total <= 0:
            return 0.0, 0.0
        expected = clean + self.T * self.noise**2 * float(np.einsum("ij,ij->", pinv, pinv))
        if self.noise > 0:
            E = noise_draw(self.seed, (rows.size, self.T))
            Dn = D + self.noise * (pinv @ E)
            realised = float(np.einsum("ij,ij->", Dn, Dn))
        else:
            realised = clean
        return (
            float(np.sqrt((self._tail_energy + realised) / self.total)),
            float(np.sqrt((self._tail_energy + expected) / self.total)),
        )
