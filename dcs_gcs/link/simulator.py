"""Options of the built-in SITL vehicle (``dcs-sitl``) for a mission: ``dcs-gcs demo`` and the
TUI start the vehicle with these, so that it flies the same geography, flow and timing."""

from __future__ import annotations

import numpy as np

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import FlowField, load_flow
from dcs_gcs.plan import Plan
from dcs_gcs.spec import MissionSpec

#: Flow-sensor noise of the simulated vehicle, as a fraction of the flow's RMS speed.
SENSOR_NOISE = 0.01
#: Own-speed headroom of the simulated vehicle over v_max, for position corrections.
SPEED_MARGIN = 0.1


def flow_rms(flow: FlowField) -> float:
    """RMS of u and v over the flow's grid at 41 times (domain velocity units)."""
    g = flow.grid()
    times = np.linspace(g.t[0], g.t[-1], 41)
    u, v = flow.velocity(g.x[None, None, :], g.y[None, :, None], times[:, None, None])
    return float(np.sqrt(np.nanmean(np.concatenate([np.ravel(u) ** 2, np.ravel(v) ** 2]))))


def vehicle_limits(spec: MissionSpec, flow: FlowField | None = None) -> dict[str, float]:
    """The spec's vehicle as SITL parameters ``SIM_MAX_SPD`` and ``SIM_MAX_ACC`` (m/s, m/s^2).

    The SITL limits the vehicle's *own* velocity through the water (ground velocity minus
    flow) and its rate of change. ``v_max`` (relative to the flow) is such an own speed:
    ``SIM_MAX_SPD`` is ``v_max`` in m/s plus ``SPEED_MARGIN`` for the controller's position
    corrections on top of the plan's feed-forward velocity (with ``speed_limit = "ground"``
    the flow's largest speed is added first: the vehicle must also stem the flow).
    ``a_max`` bounds the acceleration over ground, which is the own acceleration plus the
    flow's acceleration along the path (``Du/Dt = du/dt + (v . grad) u``, ``v`` the ground
    velocity). So that the vehicle can give ``a_max`` over ground in any state of the flow,
    ``SIM_MAX_ACC`` is ``a_max`` plus the largest such flow acceleration at the speeds the
    vehicle may fly (:func:`flow_acceleration`), converted with
    ``a[m/s^2] = a * length_scale / time_scale**2``. Neither depends on the plan. ``flow``
    is loaded from the spec when not given.
    """
    t, geo = spec.trajectory, spec.geo
    flow = flow or load_flow(spec.flow.source, **spec.flow.double_gyre_params())
    relative = t.speed_limit == "relative"
    own = t.v_max + (0.0 if relative else flow_max_speed(flow))
    accel = t.a_max + flow_acceleration(flow, t.v_max, relative)
    return {
        "SIM_MAX_SPD": (1 + SPEED_MARGIN) * own * geo.speed_scale,
        "SIM_MAX_ACC": accel * geo.length_scale / geo.time_scale**2,
    }


def flow_max_speed(flow: FlowField) -> float:
    """Largest flow speed over the flow's grid at 41 times (domain velocity units)."""
    return float(np.nanmax(np.hypot(*_grid_velocity(flow, 0.0, 0.0, 0.0))))


def flow_acceleration(flow: FlowField, v_max: float, relative: bool = True) -> float:
    """Bound of the flow's acceleration ``|du/dt + (v . grad) u|`` seen by a vehicle of
    ground speed ``|v| <= v_max (+ |u| if relative)``: the largest ``|du/dt| + ||grad u||_2
    |v|`` over the flow's grid at 41 times (central differences; domain units)."""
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
    """``(u, v)`` at the flow's grid nodes, nudged by ``dx, dy`` inward, at 41 times + ``dt``.

    Nodes on the domain's edge are moved inward by the nudge first, so that central
    differences stay inside the domain.
    """
    g, b = flow.grid(), flow.bounds
    x = np.clip(g.x, b.xmin + abs(dx), b.xmax - abs(dx)) + dx
    y = np.clip(g.y, b.ymin + abs(dy), b.ymax - abs(dy)) + dy
    times = np.linspace(g.t[0], g.t[-1], 41) + dt
    return flow.velocity(x[None, None, :], y[None, :, None], times[:, None, None])


def sitl_arguments(
    spec: MissionSpec,
    plan: Plan | None = None,
    *,
    speedup: float = 1.0,
    noise: float = SENSOR_NOISE,
    flow: FlowField | None = None,
) -> tuple[list[str], dict[str, float]]:
    """``dcs-sitl`` options (without ``--connect``) and the parameters among them.

    The spec gives the flow, geography, autopilot, start, start time and the vehicle's
    limits (:func:`vehicle_limits`: the plan is made to fit the vehicle, not the other way
    round). With a plan, the vehicle starts where the trajectory does and measures the flow
    with Gaussian noise of ``noise`` times the flow's RMS speed (``flow`` is loaded from
    the spec when not given).
    """
    if spec.flow.double_gyre_params():
        raise DcsError("the SITL flies the default double gyre or a flow file only")
    geo = spec.geo
    start, t0 = spec.trajectory.start, spec.trajectory.t0
    params = vehicle_limits(spec, flow)
    if plan is not None:
        traj = plan.trajectory
        start, t0 = traj.xy[0], traj.t[0]
        flow = flow or load_flow(spec.flow.source)
        params["SIM_FLOW_NOISE"] = noise * flow_rms(flow) * geo.speed_scale
    argv = [
        *("--flow", spec.flow.source, "--autopilot", spec.mission.autopilot),
        *("--lat", repr(geo.lat), "--lon", repr(geo.lon), "--alt", repr(geo.alt)),
        *("--length-scale", repr(geo.length_scale), "--time-scale", repr(geo.time_scale)),
        *("--start", repr(float(start[0])), repr(float(start[1]))),
        *("--t0", repr(float(t0)), "--speedup", f"{speedup:g}", "--seed", "0"),
    ]
    for name, value in params.items():
        argv += ["--param", f"{name}={value:.6g}"]
    return argv, params
