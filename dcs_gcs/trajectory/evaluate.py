"""Costs and constraint checks of a saved trajectory, in numpy, independent of the NLP.

Definitions (they are what the NLP optimises and what the plan reports):

- ``D``: duration ``t_f - t_0``.
- ``F``: energy, the integral over time of ``|ground velocity - flow velocity at (x(t), t)|^2``
  along the spline (squared domain units per flow-time unit). It is an integral, not the
  paper's sum over time steps, so it does not change with the number of nodes; the paper's
  sum over steps of length ``dt`` is ``F / dt``.
- ``E``: the error model's expected relative reconstruction error from the samples at the
  nodes, trapezoid weights in time (see :class:`dcs_gcs.reconstruct.HarmonicModel`).
- The relative speed ``|ground velocity - flow|`` (or the ground speed) must stay within
  ``v_max`` everywhere, between nodes too; the acceleration over ground within ``a_max``
  (on a node interval it is linear in time, so it is largest at an end; a C1 spline's
  acceleration jumps at the nodes).
"""

from __future__ import annotations

import numpy as np

from dcs_gcs.flow import FlowField
from dcs_gcs.hermite import hermite
from dcs_gcs.plan import Trajectory

#: Gauss-Lobatto nodes and weights on [0, 1] (5 points, exact for degree-7 polynomials).
LOBATTO_S = np.array([0.0, 0.5 - np.sqrt(21) / 14, 0.5, 0.5 + np.sqrt(21) / 14, 1.0])
LOBATTO_W = np.array([1 / 20, 49 / 180, 16 / 45, 49 / 180, 1 / 20])


def interval_points(traj: Trajectory, s: np.ndarray) -> np.ndarray:
    """Times ``(N - 1, len(s))`` at fractions ``s`` of every node interval."""
    return traj.t[:-1, None] + np.diff(traj.t)[:, None] * np.asarray(s)[None, :]


def quadrature_samples(traj: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The NLP's quadrature points for ``F``: times, positions ``(K, 2)``, time weights ``(K,)``.

    Composite 5-point Gauss-Lobatto rule on every node interval, shared nodes merged; the
    weights sum to the duration. (The information term ``E`` uses the nodes with trapezoid
    weights, the error model's default.)
    """
    h = np.diff(traj.t)
    n = h.size
    t = np.concatenate([traj.t, interval_points(traj, LOBATTO_S[1:4]).ravel()])
    w = np.zeros(t.size)
    w[:n] += h * LOBATTO_W[0]
    w[1 : n + 1] += h * LOBATTO_W[4]
    w[n + 1 :] = (h[:, None] * LOBATTO_W[None, 1:4]).ravel()
    pos, _ = traj.at(t)
    pos[: n + 1] = traj.xy  # exact node positions (at() may round at interval ends)
    order = np.argsort(t, kind="stable")
    return t[order], pos[order], w[order]


def energy(traj: Trajectory, flow: FlowField) -> float:
    """``F`` by the NLP's quadrature rule (see :func:`quadrature_samples`)."""
    t, pos, w = quadrature_samples(traj)
    _, vel = traj.at(t)
    u, v = flow.velocity(pos[:, 0], pos[:, 1], t)
    return float(np.sum(w * ((vel[:, 0] - u) ** 2 + (vel[:, 1] - v) ** 2)))


def speed_excess(
    traj: Trajectory,
    flow: FlowField,
    v_max: float,
    speed_limit: str = "relative",
    samples: int = 64,
) -> np.ndarray:
    """Largest ``speed - v_max`` on every node interval ``(N - 1,)``, sampled densely.

    ``speed`` is relative to the flow (``relative``) or over ground (``ground``);
    ``samples`` points per interval, both ends included.
    """
    t = interval_points(traj, np.linspace(0.0, 1.0, samples))
    pos, vel = traj.at(t)
    if speed_limit == "relative":
        u, v = flow.velocity(pos[..., 0], pos[..., 1], t)
        vel = vel - np.stack([u, v], axis=-1)
    return np.linalg.norm(vel, axis=-1).max(axis=1) - v_max


def positions_dense(traj: Trajectory, samples: int = 64) -> np.ndarray:
    """Positions ``(N - 1, samples, 2)`` sampled densely on every node interval."""
    pos, _ = traj.at(interval_points(traj, np.linspace(0.0, 1.0, samples)))
    return pos


def accelerations(traj: Trajectory, samples: int = 64) -> np.ndarray:
    """Ground accelerations ``(N - 1, samples, 2)`` on every node interval, both ends included.

    The second derivative of the cubic Hermite interpolant, interval by interval (one-sided
    at the nodes, where a C1 spline's acceleration jumps).
    """
    s = np.linspace(0.0, 1.0, samples)[None, :, None]
    h = np.diff(traj.t)[:, None, None]
    p0, p1 = traj.xy[:-1, None], traj.xy[1:, None]
    m0, m1 = traj.velocity[:-1, None] * h, traj.velocity[1:, None] * h
    return hermite(s, p0, m0, p1, m1, order=2) / h**2
