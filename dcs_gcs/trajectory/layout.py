"""Where everything sits in the trajectory NLP's variable and parameter vectors.

Points ``g1, y_1, ..., y_m, g2`` split the path into ``S = m + 1`` segments of ``n`` node
intervals each: ``N = S n`` intervals and ``N + 1`` nodes. Segment-end nodes sit at the
points (parameters, so the path passes through them exactly); the other nodes' positions,
every node's ground velocity and the segment durations are the variables::

    X = [interior x (S (n - 1)), interior y (S (n - 1)), vx (N + 1), vy (N + 1), T (S)]
    P = [px (m + 2), py (m + 2), t0, a1, a2, a3, margins.speed (N), margins.keep (N),
         margins.accel (N)]

Every interval of segment ``k`` lasts ``h = T_k / n``. :class:`Layout` is the one place that
knows this order: it splits and packs both vectors, maps them to node data (numpy or
CasADi) and turns a solution into the saved :class:`~dcs_gcs.plan.Trajectory`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from dcs_gcs.plan import Trajectory


@dataclass
class Margins:
    """Per-interval margins ``(N,)`` the constraints keep: speed (velocity units), keep-out
    (length units) and acceleration."""

    speed: np.ndarray
    keep: np.ndarray
    accel: np.ndarray

    def copy(self) -> Margins:
        return Margins(self.speed.copy(), self.keep.copy(), self.accel.copy())


class Variables(NamedTuple):
    """The variable vector's parts (numpy views or CasADi slices)."""

    ix: Any
    iy: Any
    vx: Any
    vy: Any
    T: Any


class Parameters(NamedTuple):
    """The parameter vector's parts: points, start time, weights ``(a1, a2, a3)``, margins
    ``(speed, keep, accel)``."""

    px: Any
    py: Any
    t0: Any
    weights: Any
    speed: Any
    keep: Any
    accel: Any


class NodeData(NamedTuple):
    """Per interval (columns, ``N``): start position ``p0`` and velocity ``v0`` (2 rows each),
    end position ``p1`` and velocity ``v1``, start time ``ta`` and length ``h``."""

    p0: Any
    v0: Any
    p1: Any
    v1: Any
    ta: Any
    h: Any


@dataclass(frozen=True)
class Layout:
    """The NLP's vectors for ``m`` waypoints and ``n`` node intervals per segment."""

    m: int
    n: int

    @property
    def S(self) -> int:
        """Segments."""
        return self.m + 1

    @property
    def N(self) -> int:
        """Node intervals (``N + 1`` nodes)."""
        return self.S * self.n

    @property
    def n_interior(self) -> int:
        """Free (interior) nodes."""
        return self.S * (self.n - 1)

    @property
    def n_var(self) -> int:
        return 2 * self.n_interior + 2 * (self.N + 1) + self.S

    @property
    def n_par(self) -> int:
        return 2 * (self.m + 2) + 4 + 3 * self.N

    @property
    def point_nodes(self) -> np.ndarray:
        """Node indices of the start, the waypoints and the goal ``(m + 2,)``."""
        return np.arange(self.S + 1) * self.n

    # ------------------------------------------------------------------ vectors
    def variables(self, X: Any) -> Variables:
        """``X`` split into its parts."""
        k, N = self.n_interior, self.N
        return Variables(
            X[:k],
            X[k : 2 * k],
            X[2 * k : 2 * k + N + 1],
            X[2 * k + N + 1 : 2 * k + 2 * (N + 1)],
            X[self.n_var - self.S : self.n_var],
        )

    def parameters(self, P: Any) -> Parameters:
        """``P`` split into its parts."""
        q, N = self.m + 2, self.N
        w = 2 * q + 1
        return Parameters(
            P[:q],
            P[q : 2 * q],
            P[2 * q],
            P[w : w + 3],
            P[w + 3 : w + 3 + N],
            P[w + 3 + N : w + 3 + 2 * N],
            P[w + 3 + 2 * N : w + 3 + 3 * N],
        )

    def pack(self, xy: np.ndarray, velocity: np.ndarray, T: np.ndarray) -> np.ndarray:
        """``X`` from positions ``(N + 1, 2)`` (the point nodes are dropped), ground
        velocities ``(N + 1, 2)`` at every node and segment durations ``(S,)``."""
        interior = np.delete(np.asarray(xy, dtype=float), self.point_nodes, axis=0)
        velocity = np.asarray(velocity, dtype=float)
        return np.concatenate(
            [interior[:, 0], interior[:, 1], velocity[:, 0], velocity[:, 1], np.asarray(T)]
        )

    def pack_parameters(
        self, points: np.ndarray, t0: float, weights: np.ndarray, margins: Margins
    ) -> np.ndarray:
        """``P`` from the points ``(m + 2, 2)``, the start time, weights and margins."""
        return np.concatenate(
            [
                points[:, 0],
                points[:, 1],
                [t0],
                weights,
                margins.speed,
                margins.keep,
                margins.accel,
            ]
        )

    def bounds(
        self,
        lo: tuple[float, float],
        hi: tuple[float, float],
        speed: float,
        durations: tuple[np.ndarray, np.ndarray],
        rest_at_ends: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of ``X``: interior positions within the box ``lo`` .. ``hi`` ``(x, y)``,
        velocity components within ``+-speed`` (zero at the first and last node with
        ``rest_at_ends``), segment durations within ``durations = (low, high)`` ``(S,)``."""
        k, n_v = self.n_interior, 2 * (self.N + 1)
        lbx = np.concatenate([np.full(k, lo[0]), np.full(k, lo[1]), [-speed] * n_v, durations[0]])
        ubx = np.concatenate([np.full(k, hi[0]), np.full(k, hi[1]), [speed] * n_v, durations[1]])
        if rest_at_ends:
            ends = 2 * k + np.array([0, self.N, self.N + 1, 2 * self.N + 1])
            lbx[ends] = ubx[ends] = 0.0
        return lbx, ubx

    def velocity_slice(self) -> slice:
        """Where ``X`` holds the node velocities."""
        return slice(2 * self.n_interior, 2 * self.n_interior + 2 * (self.N + 1))

    def slowed(self, x: np.ndarray, factor: float) -> np.ndarray:
        """``X`` of the same path flown ``factor`` times slower (velocities divided,
        durations multiplied: accelerations divided by ``factor**2``)."""
        x = x.copy()
        x[self.velocity_slice()] /= factor
        x[self.n_var - self.S :] *= factor
        return x

    # ------------------------------------------------------------------ node data
    @cached_property
    def _matrices(self) -> dict[str, np.ndarray]:
        """Constant matrices mapping points, interior nodes and durations to node data:
        ``fix`` (N + 1, S + 1) and ``free`` (N + 1, S (n - 1)) give node positions,
        ``times`` (N + 1, S) node times after ``t0``, ``steps`` (N, S) interval lengths."""
        S, n, N = self.S, self.n, self.N
        fix = np.zeros((N + 1, S + 1))
        free = np.zeros((N + 1, self.n_interior))
        times = np.zeros((N + 1, S))
        for k in range(S):
            for j in range(n):
                i = k * n + j
                if j == 0:
                    fix[i, k] = 1
                else:
                    free[i, k * (n - 1) + j - 1] = 1
                times[i, :k] = 1
                times[i, k] = j / n
        fix[N, S] = 1
        times[N, :] = 1
        steps = np.zeros((N, S))
        for k in range(S):
            steps[k * n : (k + 1) * n, k] = 1 / n
        return {"fix": fix, "free": free, "times": times, "steps": steps}

    def nodes(self, X: Any, P: Any) -> tuple[Any, Any, Any, Any]:
        """Node positions ``x``, ``y`` and times ``t`` ``(N + 1,)`` and interval lengths
        ``h`` ``(N,)`` of CasADi vectors ``X``, ``P``."""
        mats = {k: ca.DM(v) for k, v in self._matrices.items()}
        var, par = self.variables(X), self.parameters(P)
        x = ca.mtimes(mats["fix"], par.px) + ca.mtimes(mats["free"], var.ix)
        y = ca.mtimes(mats["fix"], par.py) + ca.mtimes(mats["free"], var.iy)
        t = par.t0 + ca.mtimes(mats["times"], var.T)
        h = ca.mtimes(mats["steps"], var.T)
        return x, y, t, h

    def node_data(self, X: Any, P: Any) -> NodeData:
        """The per-interval inputs (columns) of CasADi vectors ``X``, ``P``."""
        x, y, t, h = self.nodes(X, P)
        var, N = self.variables(X), self.N
        return NodeData(
            ca.horzcat(x[:N], y[:N]).T,
            ca.horzcat(var.vx[:N], var.vy[:N]).T,
            ca.horzcat(x[1:], y[1:]).T,
            ca.horzcat(var.vx[1:], var.vy[1:]).T,
            t[:N].T,
            h.T,
        )

    def trajectory(self, x: np.ndarray, points: np.ndarray, t0: float) -> Trajectory:
        """The spline of a solution ``x`` through ``points`` starting at ``t0``."""
        mats = self._matrices
        var = self.variables(np.asarray(x, dtype=float))
        xy = np.column_stack(
            [
                mats["fix"] @ points[:, 0] + mats["free"] @ var.ix,
                mats["fix"] @ points[:, 1] + mats["free"] @ var.iy,
            ]
        )
        t = t0 + mats["times"] @ var.T
        return Trajectory(t, xy, np.column_stack([var.vx, var.vy]), self.point_nodes)
