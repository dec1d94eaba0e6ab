"""The paper's compressed-sensing selection, read literally (Sections II-A and III-A).

What it does, per trial:

1. ``Psi`` is the full orthonormal basis ``U`` of the SVD ``X' = U S V^T`` (``2n x 2n``, as
   MATLAB's ``svd`` returns it): the POD modes of the search basis first (modes past it are at
   rounding level, as arbitrary as the completion), completed by an orthonormal basis of
   their complement (LAPACK's Householder completion, kept implicit so ``C Psi`` costs
   O(m n k); the paper's ``Psi`` is square).
2. ``C`` is a random Gaussian measurement matrix ``m x 2n`` (entries ``N(0, 1/m)``) and
   ``y = C x'`` for one snapshot ``x'`` drawn at random (mean removed).
3. ``s = argmin ||s||_1  s.t.  C Psi s = y`` (eq. 4), solved as a linear program
   (``s = s+ - s-``) by HiGHS through :func:`scipy.optimize.linprog`.
4. The entries of ``s`` are sorted by magnitude and the indices of the largest are read as
   locations (index ``j`` is row ``j`` of ``x``, i.e. location ``j mod n``), skipping
   repeats and kept-out locations, until ``m`` are found. A basic LP solution has at most
   ``m`` non-zeros; if they name fewer than ``m`` usable locations the rest are drawn at
   random (counted in ``Selection.fills``).

The best of ``trials`` sets by the search error is returned with every trial's error.

Why this is ambiguous: in ``x = Psi s`` the vector ``s`` is indexed by *mode*, not by place,
so its support names basis-vector numbers, and reading them as locations is arbitrary. With
``m`` measurements basis pursuit does not recover the flow's coefficients; the support falls
almost entirely on the completion columns (measured: 4 of 100 support entries among the ten
leading POD modes for m = 5 on the double gyre), so the sets are effectively random and the
best of ``trials`` behaves like the ``random`` method (the paper's Fig. 3 shows such scattered
sets). The method is kept as the paper-faithful baseline.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack, qr
from scipy.optimize import linprog

from dcs_gcs.errors import DcsError
from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.sensing.problem import ABS_TOLERANCE, SensingProblem, first_best


class FullBasis:
    """The orthonormal ``(2n, 2n)`` basis ``Psi`` whose first columns are ``modes`` ``(2n, k)``.

    Held as the Householder reflectors of ``modes`` (the completion LAPACK gives), never
    formed: :meth:`left_multiply` computes ``C Psi`` directly.
    """

    def __init__(self, modes: np.ndarray):
        (self._qr, self._tau), r = qr(modes, mode="raw")
        self._k = modes.shape[1]
        self._signs = np.sign(np.diag(r))  # Q[:, :k] diag(signs) = modes

    def left_multiply(self, C: np.ndarray) -> np.ndarray:
        """``C @ Psi`` for ``C`` ``(p, 2n)``."""
        C = np.array(C, dtype=float, order="F")
        out, _work, info = lapack.dormqr(
            "R", "N", self._qr, self._tau, C, lwork=max(1, C.shape[0]) * 64
        )
        if info != 0:
            raise RuntimeError(f"dormqr failed (info {info})")
        out[:, : self._k] *= self._signs
        return out


def l1_solution(theta: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``argmin ||s||_1 s.t. theta s = y`` by the LP ``min 1^T (p + q), theta (p - q) = y``."""
    N = theta.shape[1]
    res = linprog(
        np.ones(2 * N),
        A_eq=np.hstack([theta, -theta]),
        b_eq=y,
        bounds=(0, None),
        method="highs",
    )
    if res.status != 0:
        raise DcsError(f"cs: the L1 problem failed ({res.message})")
    return res.x[:N] - res.x[N:]


def select_cs(
    problem: SensingProblem,
    trials: int,
    rng: np.random.Generator,
    progress: ProgressFn | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Best of ``trials`` literal CS trials (see the module docstring).

    Returns the chosen set, every trial's search error and the number of locations that had
    to be filled at random over all trials.
    """
    n, m = problem.n, problem.m
    Psi = FullBasis(problem.basis)
    sets = np.empty((trials, m), dtype=int)
    fills = 0
    for trial in range(trials):
        report(progress, trial, trials, "cs trials")
        C = rng.standard_normal((m, 2 * n)) / np.sqrt(m)
        snapshot = problem.snapshots.columns([rng.integers(problem.T)])[:, 0]  # read alone
        y = C @ (snapshot - problem.pod.mean_)
        s = l1_solution(Psi.left_multiply(C), y)
        order = np.argsort(-np.abs(s), kind="stable")
        order = order[np.abs(s[order]) > 0]
        picked: list[int] = []
        for j in order:
            loc = int(j % n)
            if problem.allowed[loc] and loc not in picked:
                picked.append(loc)
                if len(picked) == m:
                    break
        if len(picked) < m:
            rest = np.setdiff1d(np.flatnonzero(problem.allowed), picked)
            extra = rng.choice(rest, m - len(picked), replace=False)
            fills += m - len(picked)
            picked.extend(int(e) for e in extra)
        sets[trial] = picked
    report(progress, trials, trials, "cs trials")
    errors = problem.search_errors(sets)
    return sets[first_best(errors, atol=ABS_TOLERANCE)], errors, fills
