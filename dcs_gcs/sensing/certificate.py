"""How far a waypoint set is from the best possible: the convex relaxation's bound.

Location-wise D-optimal design picks ``m`` of the ``n`` allowed locations to maximise
``log det(sum_{i in L} G_i)``, ``G_i = Phi_i^T Phi_i`` the ``r x r`` block of location ``i``'s
u and v rows. Relaxing the choice ``z_i in {0, 1}`` to ``0 <= z_i <= 1`` with
``sum z_i = m`` (Joshi and Boyd, "Sensor selection via convex optimization", IEEE Trans.
Signal Processing 57(2), 2009) gives a concave problem::

    maximise log det( sum_i z_i G_i )   s.t.  0 <= z <= 1,  sum z = m

whose optimum ``U`` bounds every set of ``m`` locations from above. A selection's *gap*
``U - log det(Phi_L^T Phi_L)`` (nats) is therefore a certificate: no set is more than ``gap``
better in log det, and ``exp(-gap / r)`` is a lower bound on its D-efficiency (the ratio of
the geometric-mean information of the set to the best set's). The gap is 0 only when the
relaxation's optimum is itself a set of m locations.

The relaxation needs ``2m >= r`` (a set of m locations has ``2m`` rows; fewer than ``r`` make
every log det minus infinity): otherwise no certificate is given. It is solved with cvxpy
(Clarabel: exponential and semidefinite cones); ``log det`` is scored on the same blocks.

The certificate is about the D-optimal criterion, which :mod:`~dcs_gcs.sensing.optimal` uses to
start its search; the reconstruction error it then minimises has no such bound.
"""

from __future__ import annotations

import hashlib
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from dcs_gcs.sensing.problem import SensingProblem


@dataclass(frozen=True)
class Certificate:
    """The bound and a selection's gap to it.

    ``bound``: the relaxation's optimum (upper bound on log det of any ``m`` allowed
    locations); ``logdet``: the selection's; ``gap = bound - logdet`` (nats, >= 0 up to the
    solver's tolerance); ``efficiency``: ``exp(-gap / r)``, a lower bound on the selection's
    D-efficiency; ``status``: the solver's; ``seconds``: the solve's wall time.
    """

    bound: float
    logdet: float
    gap: float
    efficiency: float
    modes: int
    status: str
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "bound": self.bound,
            "logdet": self.logdet,
            "gap": self.gap,
            "efficiency": self.efficiency,
            "modes": self.modes,
            "status": self.status,
            "seconds": self.seconds,
        }


def logdet(problem: SensingProblem, locations: np.ndarray) -> float:
    """``log det(Phi_L^T Phi_L)`` of ``locations`` (-inf when singular)."""
    M = problem.block_gram()[np.asarray(locations, dtype=int)].sum(axis=0)
    sign, value = np.linalg.slogdet(M)
    return float(value) if sign > 0 else float("-inf")


def relaxation_bound(problem: SensingProblem) -> tuple[float, str, np.ndarray | None]:
    """``(bound, status, z)``: the relaxed D-optimal design's optimum over the allowed
    locations (``-inf`` and ``"infeasible"`` when ``2m < r``)."""
    import cvxpy as cp

    r, m = problem.r, problem.m
    if 2 * m < r:
        return float("-inf"), "infeasible", None
    allowed = np.flatnonzero(problem.allowed)
    G = problem.block_gram()[allowed]  # (n_a, r, r)
    # scaled so that the uniform design z = m / n_a has trace r (log det near 0): the solver
    # stalls on the unscaled problem; log det shifts by r log(scale)
    scale = float(np.trace(G.sum(axis=0))) * m / allowed.size / r
    if not scale > 0:
        return float("-inf"), "infeasible", None
    Gs = G / scale
    z = cp.Variable(allowed.size)
    # M(z) = sum_i z_i G_i as one affine expression (rows of the flattened blocks)
    flat = Gs.reshape(allowed.size, r * r)
    M = cp.reshape(flat.T @ z, (r, r), order="C")
    M = (M + M.T) / 2
    prob = cp.Problem(cp.Maximize(cp.log_det(M)), [z >= 0, z <= 1, cp.sum(z) == m])
    with warnings.catch_warnings():  # "Solution may be inaccurate": said by the status
        warnings.simplefilter("ignore", UserWarning)
        try:
            prob.solve(solver=cp.CLARABEL)
        except cp.SolverError:
            try:
                prob.solve(solver=cp.SCS, eps=1e-6)
            except cp.SolverError:
                return float("-inf"), "solver failed", None
    if prob.value is None or not np.isfinite(prob.value) or z.value is None:
        return float("-inf"), str(prob.status), None
    zz = np.zeros(problem.n)
    zz[allowed] = np.clip(z.value, 0.0, 1.0)
    return float(prob.value) + r * float(np.log(scale)), str(prob.status), zz


#: Bounds already solved, by the problem's blocks, allowed set and m (a sweep asks for the
#: same bound for every waypoint set of one m).
_BOUNDS: dict[tuple, tuple[float, str]] = {}


def _cached_bound(problem: SensingProblem) -> tuple[float, str]:
    G = problem.block_gram()
    key = (
        hashlib.sha1(np.ascontiguousarray(G).tobytes()).hexdigest(),
        hashlib.sha1(problem.allowed.tobytes()).hexdigest(),
        problem.m,
    )
    if key not in _BOUNDS:
        if len(_BOUNDS) > 64:
            _BOUNDS.clear()
        bound, status, _ = relaxation_bound(problem)
        _BOUNDS[key] = (bound, status)
    return _BOUNDS[key]


def certify(problem: SensingProblem, locations: np.ndarray) -> Certificate | None:
    """The :class:`Certificate` of ``locations`` (None when ``2m < r`` or the solver fails:
    no bound). The bound is solved once per problem and ``m``."""
    started = time.perf_counter()
    bound, status = _cached_bound(problem)
    if not np.isfinite(bound):
        return None
    value = logdet(problem, locations)
    gap = bound - value
    return Certificate(
        bound=bound,
        logdet=value,
        gap=float(gap),
        efficiency=float(np.exp(-max(gap, 0.0) / problem.r)) if np.isfinite(gap) else 0.0,
        modes=problem.r,
        status=status,
        seconds=time.perf_counter() - started,
    )
