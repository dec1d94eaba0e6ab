"""A mission's vehicle in the built-in SITL: ``dcs-gcs demo`` and the TUI start ``dcs-sitl``
with these options, so that it flies the spec's geography, flow and timing.

The vehicle's side (limits from the flow, sensor noise, the command line) is
:mod:`sitl.options`, which may not know the ground station's spec and plan; this module reads
them for it.
"""

from __future__ import annotations

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import FlowField
from dcs_gcs.flow.defaults import fitted
from dcs_gcs.plan import Plan
from dcs_gcs.spec import MissionSpec
from sitl.options import SENSOR_NOISE, sensor_noise, vehicle_arguments, vehicle_params


def vehicle_limits(spec: MissionSpec, flow: FlowField | None = None) -> dict[str, float]:
    """The spec's vehicle (``v_max``, ``a_max``, ``speed_limit``, geo scales) as SITL
    parameters ``SIM_MAX_SPD`` and ``SIM_MAX_ACC`` (:func:`sitl.options.vehicle_params`).
    Neither depends on the plan. ``flow`` is loaded from the spec when not given."""
    flow = flow or spec.flow.open()
    spec = fitted(spec, flow)  # unset limits: the flow's defaults, as a plan on it has them
    t = spec.trajectory
    return vehicle_params(flow, spec.geo, t.v_max, t.a_max, t.speed_limit)


def sitl_arguments(
    spec: MissionSpec,
    plan: Plan | None = None,
    *,
    speedup: float = 1.0,
    noise: float = SENSOR_NOISE,
    flow: FlowField | None = None,
) -> tuple[list[str], dict[str, float]]:
    """``dcs-sitl`` options (without ``--connect``) and the parameters among them.

    The spec gives the flow (a file's options passed on), geography, autopilot, vehicle kind,
    start, the flow time its flow clock is held at until the flight starts (``--flow-t0``;
    with a plan, the plan's ``t0`` and its epoch) and the vehicle's limits, fitted to the
    flow where unset (:func:`vehicle_limits`: the plan is made to fit the vehicle, not the
    other way round). With a plan, the vehicle starts where the trajectory does and
    measures the flow with Gaussian noise of ``noise`` times the flow's RMS speed (``flow``
    is loaded from the spec when not given).
    """
    if spec.flow.double_gyre_params():
        raise DcsError("the SITL flies the default double gyre or a flow file only")
    flow = flow or spec.flow.open()
    spec = fitted(spec, flow)  # a flow file's geography, start and limits
    start, t0, epoch = spec.trajectory.start, spec.trajectory.t0, None
    params = vehicle_limits(spec, flow)
    if plan is not None:
        traj = plan.trajectory
        start, t0, epoch = traj.xy[0], traj.t[0], plan.clock.epoch
        params["SIM_FLOW_NOISE"] = sensor_noise(flow, spec.geo, noise)
    argv = vehicle_arguments(
        spec.flow.source,
        spec.geo,
        autopilot=spec.mission.autopilot,
        vehicle=spec.mission.vehicle,
        start=start,
        t0=t0,
        params=params,
        speedup=speedup,
        flow_options=spec.flow.file_options(),
        epoch=epoch,
    )
    return argv, params
