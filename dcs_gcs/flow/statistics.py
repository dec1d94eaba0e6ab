"""Statistics of a flow over its grid and time span: RMS speed, largest speed, and a bound of
the acceleration a vehicle moving through it sees (what a simulated vehicle needs to be able
to follow a plan, :mod:`sitl.options`)."""

from __future__ import annotations

import numpy as np

from dcs_gcs.flow.base import FlowField

#: Times at which the statistics evaluate the flow, evenly over its grid's time span.
TIMES = 41


def flow_rms(flow: FlowField) -> float:
    """RMS of u and v over the flow's grid at :data:`TIMES` times (domain velocity units)."""
    u, v = _grid_velocity(flow, 0.0, 0.0, 0.0)
    return float(np.sqrt(np.nanmean(np.concatenate([np.ravel(u) ** 2, np.ravel(v) ** 2]))))


def flow_max_speed(flow: FlowField) -> float:
    """Largest flow speed over the flow's grid at :data:`TIMES` times (domain velocity units)."""
    return float(np.nanmax(np.hypot(*_grid_velocity(flow, 0.0, 0.0, 0.0))))


def flow_acceleration(flow: FlowField, v_max: float, relative: bool = True) -> float:
    """Bound of the flow's acceleration ``|du/dt + (v . grad) u|`` seen by a vehicle of
    ground speed ``|v| <= v_max (+ |u| if relative)``: the largest ``|du/dt| + ||grad u||_2
    |v|`` over the flow's grid at :data:`TIMES` times (central differences; domain units)."""
    b = flow.bounds
    ex, et = 1e-6 * max(b.width, b.height), 1e-6 * (flow.period or 1.0)
    u = np.stack(_grid_velocity(flow, 0.0, 0.0, 0.0), axis=-1)

    def derivative(dx: float, dy: float, dt: float) -> np.ndarray:
        plus = np.stack(_grid_velocity(flow, dx, dy, dt), axis=-1)
        minus = np.stack(_grid_velocity(flow, -dx, -dy, -dt), axis=-1)
        return (plus - minus) / (2 * (dx + dy + dt))

    du_dt = np.linalg.norm(derivative(0.0, 0.0, et), axis=-1)
    grad = np.stack([derivative(ex, 0.0, 0.0), derivative(0.0, ex, 0.0)], axis=-1)
    speed = v_max + (np.linalg.norm(u, axis=-1) if relative else 0.0)
    return float(np.nanmax(du_dt + np.linalg.norm(grad, ord=2, axis=(-2, -1)) * speed))


def _grid_velocity(flow: FlowField, dx: float, dy: float, dt: float):
    """``(u, v)`` at the flow's grid nodes, nudged by ``dx, dy`` inward, at :data:`TIMES`
    times + ``dt``.

    Nodes on the domain's edge are moved inward by the nudge first, so that central
    differences stay inside the domain.
    """
    g, b = flow.grid(), flow.bounds
    x = np.clip(g.x, b.xmin + abs(dx), b.xmax - abs(dx)) + dx
    y = np.clip(g.y, b.ymin + abs(dy), b.ymax - abs(dy)) + dy
    times = np.linspace(g.t[0], g.t[-1], TIMES) + dt
    return flow.velocity(x[None, None, :], y[None, :, None], times[:, None, None])
