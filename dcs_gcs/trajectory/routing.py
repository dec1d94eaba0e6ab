"""Routes around keep-out boxes: where the NLP's initial guess goes when a straight leg would
cross one.

The NLP's keep-out rows are not convex: started from a path straight through a box, IPOPT
pulls each node out through the nearest face, and a path with nodes pulled out on both sides
(or a box sealed to the domain's edge, which has one way round) often ends as
"infeasible". :class:`Router` gives the start a way round instead: the shortest polyline
between two points that keeps ``clearance`` from every box, through the corners of the
boxes grown by ``clearance`` (a visibility graph: the shortest path among rectangles bends
only at their corners), by scipy's Dijkstra. Shapely's STRtree tests which corners see each
other (a leg sees past a box unless it enters the box shrunk by a hair, so legs along a face
count as clear).

Only corners inside the domain and outside every grown box are used, so a route stays in the
domain. A leg from an end that lies within ``clearance`` of a box is tested against the
boxes grown by half that end's distance instead, so it may leave (or enter) the grown square
straight.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import shapely
from scipy.sparse.csgraph import dijkstra

from dcs_gcs.flow import Bounds
from dcs_gcs.trajectory.regions import clearance, grown

#: Most boxes routed around (4 corners each; the graph has one edge test per pair of them):
#: with more, legs are left straight and the NLP finds its own way.
MAX_BOXES = 100


class Router:
    """Shortest routes in ``bounds`` that keep ``clearance`` from ``boxes`` ``(K, 4)``."""

    def __init__(self, boxes: np.ndarray, bounds: Bounds, clearance: float):
        self.boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
        self.bounds = bounds
        self.clearance = float(clearance)
        self._wide = _Obstacles(grown(self.boxes, self.clearance))

    @cached_property
    def _corners(self) -> tuple[np.ndarray, np.ndarray]:
        """The usable corners ``(M, 2)`` and which pairs of them see each other ``(M, M)``."""
        g = grown(self.boxes, self.clearance)
        xs, ys = g[:, [0, 1, 1, 0]].ravel(), g[:, [2, 2, 3, 3]].ravel()
        b = self.bounds
        ok = (xs >= b.xmin) & (xs <= b.xmax) & (ys >= b.ymin) & (ys <= b.ymax)
        ok &= ~self._wide.contains(xs, ys)
        corners = np.column_stack([xs[ok], ys[ok]])
        i, j = np.triu_indices(len(corners), 1)
        sees = np.zeros((len(corners), len(corners)), dtype=bool)
        sees[i, j] = self._wide.clear(corners[i], corners[j])
        return corners, sees | sees.T

    def route(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The polyline ``(P, 2)`` from ``a`` to ``b`` (both included; ``[a, b]`` when the
        straight leg is clear, when no route exists, when an end is in a box, or with more
        than :data:`MAX_BOXES` boxes)."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        straight = np.array([a, b])
        if not len(self.boxes) or len(self.boxes) > MAX_BOXES:
            return straight
        if (clearance(straight, self.boxes) <= 0).any():  # an end in a box: no way out
            return straight
        if self._obstacle(a, b).clear(a[None], b[None])[0]:
            return straight
        corners, sees = self._corners
        m = len(corners)
        nodes = np.vstack([corners, a, b])
        graph = np.zeros((m + 2, m + 2))
        graph[:m, :m] = np.where(sees, _lengths(corners[:, None], corners[None, :]), 0.0)
        for k, end in ((m, a), (m + 1, b)):
            ends = np.repeat(end[None], m, axis=0)
            visible = self._obstacle(end).clear(ends, corners)
            graph[k, :m] = graph[:m, k] = np.where(visible, _lengths(ends, corners), 0.0)
        dist, previous = dijkstra(graph, indices=m, return_predecessors=True)
        if not np.isfinite(dist[m + 1]):
            return straight
        path, k = [m + 1], m + 1
        while k != m:
            k = int(previous[k])
            path.append(k)
        return nodes[path[::-1]]

    def _obstacle(self, *ends: np.ndarray) -> _Obstacles:
        """What a leg from ``ends`` must not cross: the boxes grown by the clearance, or by
        half an end's distance to them when that is less."""
        near = 0.5 * float(clearance(np.array(ends), self.boxes).min())
        return self._wide if near >= self.clearance else _Obstacles(grown(self.boxes, near))


class _Obstacles:
    """Boxes ``(K, 4)`` as a shapely STRtree of the boxes shrunk by a hair."""

    def __init__(self, boxes: np.ndarray):
        self.boxes = boxes
        hair = 1e-9 * max(1.0, float(np.abs(boxes).max(initial=0.0)))
        inner = grown(boxes, -hair)
        self.tree = shapely.STRtree(shapely.box(inner[:, 0], inner[:, 2], inner[:, 1], inner[:, 3]))

    def contains(self, x, y) -> np.ndarray:
        """Whether points are strictly inside any box."""
        x, y = np.atleast_1d(x)[:, None], np.atleast_1d(y)[:, None]
        b = self.boxes
        return ((x > b[:, 0]) & (x < b[:, 1]) & (y > b[:, 2]) & (y < b[:, 3])).any(axis=1)

    def clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether each segment ``a[i]``-``b[i]`` keeps out of every box."""
        if not len(a):
            return np.zeros(0, dtype=bool)
        lines = shapely.linestrings(np.stack([a, b], axis=1))
        hit = self.tree.query(lines, predicate="intersects")[0]
        out = np.ones(len(lines), dtype=bool)
        out[hit] = False
        return out


def _lengths(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a - b, axis=-1)
