"""Waypoint orderings: the paper's seeded random shuffles and a flow-aware search.

Leg estimate
------------
A leg from ``a`` to ``b`` departing at time ``t`` is flown along the straight line in
``LEG_STEPS`` equal steps. On each step the flow ``u`` (at the step's midpoint, at the
current time) splits into along-track ``u_par`` and cross-track ``u_perp`` parts; the
vehicle cancels ``u_perp`` and picks its ground speed ``g`` along the line minimising the
cost per unit length ``(a1 + a3 |g d - u|^2) / g``, i.e. ``g = sqrt(a1 / a3 + |u|^2)``,
capped by the speed limit (``u_par + sqrt(v_max^2 - u_perp^2)`` relative to the flow,
``v_max`` over ground). A step the vehicle cannot make headway on gets the crawl speed
``CRAWL * v_max``. The step adds ``(a1 + a3 |g d - u|^2) dt`` to the cost and ``dt`` to the
clock, so an ordering's estimate follows the flow's change over the mission.

Search
------
For ``m <= EXACT_MAX`` every permutation is scored (vectorised) and the best ``k`` orders
by the estimate are returned; for larger ``m`` nearest-neighbour and random starts are
improved by 2-opt and or-opt moves on the estimate, and the ``k`` best distinct local optima
returned (with the best one's best neighbours when fewer optima were found). The planner
then solves the trajectory NLP for these candidates (the estimate ranks, the NLP decides).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from dcs_gcs.flow import FlowField

#: Steps per leg of the estimate.
LEG_STEPS = 8
#: Largest waypoint count searched exhaustively.
EXACT_MAX = 8
#: Ground speed (fraction of v_max) on a step with no headway against the flow.
CRAWL = 0.05
#: Local-search starts for m > EXACT_MAX.
STARTS = 24


def random_orders(m: int, count: int, seed: int) -> list[list[int]]:
    """``count`` seeded random permutations of ``range(m)`` (the paper's shuffles)."""
    rng = np.random.default_rng([int(seed), 0x5EED])
    return [rng.permutation(m).tolist() for _ in range(count)]


class LegEstimator:
    """Flow-aware cost and time estimates of legs and whole orderings (module docstring).

    Parameters
    ----------
    flow
        The flow field (numpy ``velocity``).
    v_max, speed_limit
        Speed limit, ``"relative"`` to the flow or ``"ground"``.
    weights
        ``(a1, a2, a3)``; ``a2`` (the information term) is not estimated.
    """

    def __init__(
        self,
        flow: FlowField,
        v_max: float,
        speed_limit: str = "relative",
        weights: Sequence[float] = (1.0, 0.0, 1.0),
    ):
        self.flow = flow
        self.v_max = float(v_max)
        self.speed_limit = speed_limit
        self.a1, _, self.a3 = (float(w) for w in weights)

    def legs(self, a: np.ndarray, b: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cost and duration ``(K,)`` of legs from ``a`` to ``b`` ``(K, 2)`` departing at ``t``."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        t = np.broadcast_to(np.asarray(t, dtype=float), a.shape[:1]).copy()
        delta = b - a
        length = np.linalg.norm(delta, axis=1)
        d = delta / np.where(length > 0, length, 1.0)[:, None]
        step = length / LEG_STEPS
        cost = np.zeros_like(t)
        start = t.copy()
        for k in range(LEG_STEPS):
            mid = a + delta * ((k + 0.5) / LEG_STEPS)
            u, v = self.flow.velocity(mid[:, 0], mid[:, 1], t)
            u_par = u * d[:, 0] + v * d[:, 1]
            u_perp2 = np.maximum(u * u + v * v - u_par**2, 0.0)
            if self.speed_limit == "relative":
                reach = self.v_max**2 - u_perp2
                g_max = np.where(reach > 0, u_par + np.sqrt(np.maximum(reach, 0.0)), 0.0)
            else:
                g_max = np.full_like(t, self.v_max)
            g_opt = np.sqrt(self.a1 / self.a3 + u * u + v * v) if self.a3 > 0 else g_max
            g = np.maximum(np.minimum(g_opt, g_max), CRAWL * self.v_max)
            dt = step / g
            rel2 = (g - u_par) ** 2 + u_perp2
            cost += (self.a1 + self.a3 * rel2) * dt
            t = t + dt
        return cost, t - start

    def orders(
        self, points: np.ndarray, orders: np.ndarray, t0: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Estimated cost ``(P,)`` and leg durations ``(P, m + 1)`` of orderings ``(P, m)``.

        ``points`` ``(m + 2, 2)``: start, the waypoints (indexed by ``orders``), goal.
        """
        points = np.asarray(points, dtype=float)
        orders = np.atleast_2d(np.asarray(orders, dtype=int))
        P, m = orders.shape
        seq = np.concatenate(
            [np.zeros((P, 1), dtype=int), orders + 1, np.full((P, 1), m + 1)], axis=1
        )
        t = np.full(P, float(t0))
        total = np.zeros(P)
        times = np.zeros((P, m + 1))
        for leg in range(m + 1):
            c, dt = self.legs(points[seq[:, leg]], points[seq[:, leg + 1]], t)
            total += c
            times[:, leg] = dt
            t = t + dt
        return total, times


def search_orders(
    estimator: LegEstimator,
    start: np.ndarray,
    waypoints: np.ndarray,
    goal: np.ndarray,
    *,
    t0: float = 0.0,
    k: int = 3,
    seed: int = 0,
) -> tuple[list[list[int]], np.ndarray, np.ndarray]:
    """The ``k`` best orderings by the leg estimate, their estimated costs and leg times.

    Exhaustive for ``m <= EXACT_MAX``, else 2-opt / or-opt local search from
    nearest-neighbour and seeded random starts (see the module docstring).
    """
    waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    m = waypoints.shape[0]
    points = np.vstack([start, waypoints, goal])
    if m <= EXACT_MAX:
        perms = np.array(list(itertools.permutations(range(m))), dtype=int).reshape(-1, m)
        cost, _ = estimator.orders(points, perms, t0)
        best = np.argsort(cost, kind="stable")[:k]
        chosen = perms[best]
    else:
        chosen = _local_search(estimator, points, t0, k, seed)
    cost, times = estimator.orders(points, chosen, t0)
    return [list(map(int, o)) for o in chosen], cost, times


def _local_search(
    estimator: LegEstimator, points: np.ndarray, t0: float, k: int, seed: int
) -> np.ndarray:
    """Distinct local optima of 2-opt and or-opt moves, best ``k`` first (topped up with the
    best neighbours of the best optimum when fewer were found)."""
    m = points.shape[0] - 2
    rng = np.random.default_rng([int(seed), 0x0BD])
    starts = [_nearest_neighbour(points)] + [rng.permutation(m) for _ in range(STARTS - 1)]
    found: dict[tuple[int, ...], float] = {}
    for order in starts:
        order = np.asarray(order, dtype=int)
        cost = float(estimator.orders(points, order[None], t0)[0][0])
        while True:
            moves = _neighbours(order)
            costs, _ = estimator.orders(points, moves, t0)
            j = int(np.argmin(costs))
            if costs[j] >= cost - 1e-12:
                break
            order, cost = moves[j], float(costs[j])
        found[tuple(order.tolist())] = cost
    ranked = sorted(found, key=found.__getitem__)[:k]
    if len(ranked) < k:
        moves = _neighbours(np.array(ranked[0]))
        costs, _ = estimator.orders(points, moves, t0)
        for j in np.argsort(costs, kind="stable"):
            if len(ranked) == k:
                break
            if tuple(moves[j].tolist()) not in found:
                ranked.append(tuple(moves[j].tolist()))
    return np.array(ranked, dtype=int)


def _nearest_neighbour(points: np.ndarray) -> np.ndarray:
    m = points.shape[0] - 2
    left, here, order = set(range(m)), points[0], []
    while left:
        j = min(left, key=lambda i: float(np.linalg.norm(points[i + 1] - here)))
        order.append(j)
        left.remove(j)
        here = points[j + 1]
    return np.array(order, dtype=int)


def _neighbours(order: np.ndarray) -> np.ndarray:
    """Every 2-opt reversal and every single-waypoint move (or-opt) of ``order``."""
    m = order.size
    out = []
    for i in range(m - 1):
        for j in range(i + 1, m):
            o = order.copy()
            o[i : j + 1] = o[i : j + 1][::-1]
            out.append(o)
    for i in range(m):
        rest = np.delete(order, i)
        for j in range(m):
            if j != i:
                out.append(np.insert(rest, j, order[i]))
    return np.unique(np.array(out, dtype=int), axis=0)
