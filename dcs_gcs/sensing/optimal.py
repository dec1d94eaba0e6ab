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
3. **Restarts.** Exchanges stop in a local optimum (on the multi-gyre at m = 3-4, 6-11 %
   above the best of 30 random starts). Up to :data:`RESTARTS` times, a new start is
   exchanged to its local optimum, which replaces the incumbent when better: alternately
   the incumbent with half its locations replaced by random allowed ones (a nearby basin)
   and a random set (another one), drawn from a generator seeded by the problem's seed.
   The restarts stop after :data:`BUDGET` exchange evaluations (a budget in work: the same
   on any machine, so the same waypoints), after :data:`PATIENCE` restarts in a row that
   found nothing better, at the POD floor (nothing left to gain), or after a wall-time limit
   when one is given.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.linalg import cho_factor, solve_triangular

from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.sensing.problem import ABS_TOLERANCE, TIE, SensingProblem, first_best

#: Upper bound on exchange sweeps (each is m batched evaluations of every candidate).
MAX_SWEEPS = 25
#: Relative improvement an exchange must bring to be taken.
TOLERANCE = 1e-9
#: Perturbed restarts of the exchange search, and the seconds they may take in all.
RESTARTS = 40
#: Absolute improvement a restart must bring (errors below about 1e-11 are rounding: every
#: full-rank set of a flow that r modes resolve scores there).
RESTART_TOLERANCE = 10 * ABS_TOLERANCE
#: Work the restarts may do in all, in exchange evaluations (one scores every candidate in
#: place of one location): a budget in work, not seconds, so the result does not depend on
#: the machine's load (measured: about 0.2-0.9 s on the multi-gyre for m = 1..6).
BUDGET = 200
#: Restarts in a row that find nothing better end the search early.
PATIENCE = 10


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
    work: list[int] | None = None,
) -> np.ndarray:
    """Refine ``locations`` by best single exchanges until none lowers the search error
    (``work[0]`` counts the exchange evaluations done)."""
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
            if work is not None:
                work[0] += 1
            best = first_best(errors, atol=ABS_TOLERANCE)
            if errors[best] < current * (1 - TOLERANCE) - ABS_TOLERANCE:
                locs[j] = candidates[best]
                current = float(errors[best])
                improved = True
        if not improved:
            break
    return locs


def select_optimal(
    problem: SensingProblem,
    progress: ProgressFn | None = None,
    restarts: int = RESTARTS,
    budget: int = BUDGET,
    seconds: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Greedy log-det start, exchanges, then restarts (see the module docstring) until
    ``restarts`` are done or they used ``budget`` exchange evaluations (or, if given,
    ``seconds`` of wall time: then the result depends on the machine's speed).

    Returns the best set and the search error of each local optimum found (the first is
    the greedy start's)."""
    report(progress, 0, 1, "greedy log-det")
    started = time.perf_counter()
    best = exchange(problem, greedy_logdet(problem, problem.m), progress)
    best_err = float(problem.search_errors(best[None])[0])
    errors = [best_err]
    allowed = np.flatnonzero(problem.allowed)
    m = problem.m
    if allowed.size <= m:
        return best, np.asarray(errors)
    rng = np.random.default_rng([problem.seed, 0x0B7, m])
    work = [0]
    idle = 0
    floor = problem.pod_floor
    for k in range(restarts):
        if work[0] >= budget or (seconds is not None and time.perf_counter() - started > seconds):
            break
        if idle >= PATIENCE or best_err <= floor * (1 + TIE) + RESTART_TOLERANCE:
            break  # nothing found for a while, or at the floor: nothing left to find
        report(progress, k, restarts, f"restart {k + 1}/{restarts}")
        if k % 2:  # a random set: another basin
            start = rng.choice(allowed, size=m, replace=False)
        else:  # the incumbent with half its locations moved: a nearby basin
            start = best.copy()
            pool = np.setdiff1d(allowed, best)  # fewer than m // 2 when m nears the allowed
            out = rng.choice(m, size=min(max(1, m // 2), pool.size), replace=False)
            start[out] = rng.choice(pool, size=out.size, replace=False)
        local = exchange(problem, start, work=work)
        err = float(problem.search_errors(local[None])[0])
        errors.append(err)
        # a restart must win clearly: near-ties (mirrored sets of a symmetric flow, errors
        # at rounding level) keep the incumbent, so rounding does not pick the winner
        if err < best_err * (1 - TIE) - RESTART_TOLERANCE:
            best, best_err, idle = local, err, 0
        else:
            idle += 1
    return best, np.asarray(errors)
