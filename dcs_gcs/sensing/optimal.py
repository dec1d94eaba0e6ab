"""The default method: greedy location-wise D-optimal design refined by exchanges.

1. **Greedy log-det.** Add, one at a time, the location ``i`` (rows ``i`` and ``n + i``
   together) that most increases ``log det(Phi_L^T Phi_L + delta I)``; the gain of a location
   is ``log det(I_2 + B_i M^-1 B_i^T)`` for its ``2 x r`` block ``B_i``, evaluated for every
   candidate at once from one Cholesky factor. While fewer than ``r`` rows are chosen this
   maximises the volume of the new rows outside the span of the chosen ones.
2. **Exchanges on the true error.** Sweep over the chosen locations; for each, try every
   allowed candidate in its place and keep the best if it lowers the expected reconstruction
   error (:meth:`~dcs_gcs.sensing.SensingProblem.swap_errors`, exact up to the energy beyond
   the basis modes, including the noise term). Stop when a sweep changes nothing.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, solve_triangular

from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.sensing.problem import ABS_TOLERANCE, SensingProblem, first_best

#: Upper bound on exchange sweeps (each is m batched evaluations of every candidate).
MAX_SWEEPS = 25
#: Relative improvement an exchange must bring to be taken.
TOLERANCE = 1e-9


def greedy_logdet(problem: SensingProblem, m: int) -> np.ndarray:
    """``m`` locations chosen greedily by log-det gain, among ``problem.allowed``."""
    n, r = problem.n, problem.r
    PhiT = problem.Phi.T
    G = problem.block_gram()
    delta = 1e-10 * m / n
    M = delta * np.eye(r)
    free = problem.allowed.copy()
    chosen: list[int] = []
    for _ in range(m):
        c, _low = cho_factor(M, lower=True)
        V = solve_triangular(c, PhiT, lower=True, check_finite=False)
        Vu, Vv = V[:, :n], V[:, n:]
        a = np.einsum("ij,ij->j", Vu, Vu)
        b = np.einsum("ij,ij->j", Vu, Vv)
        d = np.einsum("ij,ij->j", Vv, Vv)
        gain = np.log(np.maximum((1 + a) * (1 + d) - b * b, 1.0))
        gain[~free] = -np.inf
        i = first_best(gain, maximise=True)
        chosen.append(i)
        free[i] = False
        M = M + G[i]
    return np.array(chosen, dtype=int)


def exchange(
    problem: SensingProblem,
    locations: np.ndarray,
    progress: ProgressFn | None = None,
    max_sweeps: int = MAX_SWEEPS,
) -> np.ndarray:
    """Refine ``locations`` by best single exchanges until none lowers the search error."""
    locs = np.array(locations, dtype=int)
    current = float(problem.search_errors(locs[None])[0])
    for sweep in range(max_sweeps):
        report(progress, sweep, max_sweeps, f"exchange sweep {sweep + 1}")
        improved = False
        for j in range(locs.size):
            free = problem.allowed.copy()
            free[locs] = False
            candidates = np.flatnonzero(free)
            if candidates.size == 0:
                return locs
            errors = problem.swap_errors(locs, j, candidates)
            best = first_best(errors, atol=ABS_TOLERANCE)
            if errors[best] < current * (1 - TOLERANCE) - ABS_TOLERANCE:
                locs[j] = candidates[best]
                current = float(errors[best])
                improved = True
        if not improved:
            break
    return locs


def select_optimal(
    problem: SensingProblem, progress: ProgressFn | None = None
) -> tuple[np.ndarray, None]:
    """Greedy log-det start, then exchanges. Deterministic: no trials."""
    report(progress, 0, 1, "greedy log-det")
    start = greedy_logdet(problem, problem.m)
    return exchange(problem, start, progress), None
