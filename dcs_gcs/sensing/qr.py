"""QR column pivoting on the POD modes (Manohar et al. 2018, PySensors), location-aware.

PySensors pivots the columns of ``Phi_r^T`` (``r x 2n``) one by one: each pivot is the column
of largest norm after projecting out the chosen ones. Here a *location* owns two columns (its
u and v rows), so the pivot is the location whose pair spans the largest residual area (the
determinant of the pair's residual Gram matrix: a location whose u and v rows are parallel in
mode space does not win on norm alone; the Frobenius norm decides when one direction is left).
Both columns are then projected out (block Businger-Golub pivoting). Once the chosen rows span
all ``r`` modes (``2m > r``), pivoting restarts on the unchosen locations, a second sweep of
the same rule. Pivoting single rows and mapping them to locations breaks
down once ``r > m`` (the error 10^4 to 10^13 times the floor); the block rule does not.

**Guard.** Pivoting looks at the modes' geometry only, never at the reconstruction error, and
on flows whose energy spreads over many modes it can be worse than random sets (measured on
the quasi-periodic test flow at m = 3: 1.83x the POD floor against 1.28x for the best of 20
random sets; on a coarse multi-gyre at m = 4: 3.0x against 2.6x). The pivoted set is
therefore compared with the greedy log-det set of :mod:`~dcs_gcs.sensing.optimal` (a few ms)
and the better of the two by expected error is returned; ``trial_errors`` holds both. Use
``optimal`` when the error matters: it starts from that greedy set and improves it.
"""

from __future__ import annotations

import numpy as np

from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.sensing.problem import ABS_TOLERANCE, TIE, SensingProblem, first_best


def select_qr(
    problem: SensingProblem, progress: ProgressFn | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``problem.m`` locations by block QR pivoting, guarded by the greedy log-det set (see
    the module docstring); returns the set and the expected errors of ``[pivoted, greedy]``.
    Deterministic."""
    from dcs_gcs.sensing.optimal import greedy_logdet

    pivoted = _pivot(problem, progress)
    greedy = greedy_logdet(problem, problem.m)
    errors = problem.search_errors(np.array([pivoted, greedy]))
    chosen = pivoted if errors[0] <= errors[1] * (1 + TIE) + ABS_TOLERANCE else greedy
    return chosen, errors


def _pivot(problem: SensingProblem, progress: ProgressFn | None) -> np.ndarray:
    """The block-pivoted locations."""
    n = problem.n
    A = problem.Phi.T  # (r, 2n)
    residual = A.copy()
    free = problem.allowed.copy()
    scale = float(np.max(np.einsum("ij,ij->j", A, A)))
    chosen: list[int] = []
    for step in range(problem.m):
        report(progress, step, problem.m, "QR pivoting")
        norms = _pair_norms(residual, n)
        if norms[free].max() <= 1e-20 * scale:  # every mode spanned: start a new sweep
            residual = A.copy()
            norms = _pair_norms(residual, n)
        score = _pair_volumes(residual, n)
        if score[free].max() <= 1e-12 * scale * scale:  # one direction left: norms decide
            score = norms
        score[~free] = -1.0
        i = first_best(score, maximise=True)
        chosen.append(i)
        free[i] = False
        block = residual[:, [i, n + i]]
        q, sv, _ = np.linalg.svd(block, full_matrices=False)
        q = q[:, sv > 1e-12 * np.sqrt(scale)]
        residual = residual - q @ (q.T @ residual)
    return np.array(chosen, dtype=int)


def _pair_norms(residual: np.ndarray, n: int) -> np.ndarray:
    """Squared Frobenius norm of each location's residual column pair."""
    sq = np.einsum("ij,ij->j", residual, residual)
    return sq[:n] + sq[n:]


def _pair_volumes(residual: np.ndarray, n: int) -> np.ndarray:
    """Squared area spanned by each location's residual column pair."""
    u, v = residual[:, :n], residual[:, n:]
    uu = np.einsum("ij,ij->j", u, u)
    vv = np.einsum("ij,ij->j", v, v)
    uv = np.einsum("ij,ij->j", u, v)
    return np.maximum(uu * vv - uv * uv, 0.0)
