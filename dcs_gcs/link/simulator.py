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


def flow_rms(flow: FlowField) -> float:
    """RMS of u and v over the flow's grid at 41 times (domain velocity units)."""
    g = flow.grid()
    times = np.linspace(g.t[0], g.t[-1], 41)
    u, v = flow.velocity(g.x[None, None, :], g.y[None, :, None], times[:, None, None])
    return float(np.sqrt(np.nanmean(np.concatenate([np.ravel(u) ** 2, np.ravel(v) ** 2]))))


def sitl_arguments(
    spec: MissionSpec,
    plan: Plan | None = None,
    *,
    speedup: float = 1.0,
    noise: float = SENSOR_NOISE,
    flow: FlowField | None = None,
) -> tuple[list[str], dict[str, float]]:
    """``dcs-sitl`` options (without ``--connect``) and the parameters among them.

    The spec gives the flow, geography, autopilot, start and start time. With a plan, the
    vehicle starts where the trajectory does, can fly it (the own speed and acceleration it
    needs, with a 25 % margin) and measures the flow with Gaussian noise of ``noise`` times
    the flow's RMS speed (``flow`` is loaded from the spec when not given).
    """
    if spec.flow.double_gyre_params():
        raise DcsError("the SITL flies the default double gyre or a flow file only")
    geo = spec.geo
    start, t0 = spec.trajectory.start, spec.trajectory.t0
    params: dict[str, float] = {}
    if plan is not None:
        traj = plan.trajectory
        start, t0 = traj.xy[0], traj.t[0]
        flow = flow or load_flow(spec.flow.source)
        t, pos, vel = traj.sample(0.01)
        u, v = flow.velocity(pos[:, 0], pos[:, 1], t)
        own = np.hypot(vel[:, 0] - u, vel[:, 1] - v).max() * geo.speed_scale
        accel = np.hypot(*np.gradient(vel, t, axis=0).T).max() * geo.speed_scale / geo.time_scale
        params = {
            "SIM_MAX_SPD": max(6.0, 1.25 * float(own)),
            "SIM_MAX_ACC": max(2.0, 1.25 * float(accel)),
            "SIM_FLOW_NOISE": noise * flow_rms(flow) * geo.speed_scale,
        }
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
