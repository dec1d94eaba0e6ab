"""``dcs-sitl`` options for a vehicle that can fly a given flow: its speed and acceleration
limits, its flow sensor's noise, and the command line that starts it so.

This is the vehicle's side of a mission (what a simulated vehicle must be able to do in a
flow, from the flow, the geography and the vehicle's own limits); it knows nothing of the
ground station. :func:`dcs_gcs.mission.sitl.sitl_arguments` reads those inputs from a mission
spec and a plan.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from dcs_gcs.flow import FlowField
from dcs_gcs.flow.statistics import flow_acceleration, flow_max_speed, flow_rms
from dcs_gcs.geo import GeoFrame

#: Flow-sensor noise of the simulated vehicle, as a fraction of the flow's RMS speed.
SENSOR_NOISE = 0.01
#: Own-speed headroom of the simulated vehicle over v_max, for position corrections.
SPEED_MARGIN = 0.1


def vehicle_params(
    flow: FlowField, geo: GeoFrame, v_max: float, a_max: float, speed_limit: str = "relative"
) -> dict[str, float]:
    """A vehicle of speed ``v_max`` and acceleration ``a_max`` (domain units) as SITL
    parameters ``SIM_MAX_SPD`` and ``SIM_MAX_ACC`` (m/s, m/s^2).

    The SITL limits the vehicle's *own* velocity through the water (ground velocity minus
    flow) and its rate of change. ``v_max`` (relative to the flow) is such an own speed:
    ``SIM_MAX_SPD`` is ``v_max`` in m/s plus ``SPEED_MARGIN`` for the controller's position
    corrections on top of the plan's feed-forward velocity (with ``speed_limit = "ground"``
    the flow's largest speed is added first: the vehicle must also stem the flow).
    ``a_max`` bounds the acceleration over ground, which is the own acceleration plus the
    flow's acceleration along the path (``Du/Dt = du/dt + (v . grad) u``, ``v`` the ground
    velocity). So that the vehicle can give ``a_max`` over ground in any state of the flow,
    ``SIM_MAX_ACC`` is ``a_max`` plus the largest such flow acceleration at the speeds the
    vehicle may fly (:func:`~dcs_gcs.flow.statistics.flow_acceleration`), converted with
    ``a[m/s^2] = a * length_scale / time_scale**2``.
    """
    relative = speed_limit == "relative"
    own = v_max + (0.0 if relative else flow_max_speed(flow))
    accel = a_max + flow_acceleration(flow, v_max, relative)
    return {
        "SIM_MAX_SPD": (1 + SPEED_MARGIN) * own * geo.speed_scale,
        "SIM_MAX_ACC": accel * geo.length_scale / geo.time_scale**2,
    }


def sensor_noise(flow: FlowField, geo: GeoFrame, fraction: float = SENSOR_NOISE) -> float:
    """``SIM_FLOW_NOISE`` (m/s, 1-STD) of a sensor with ``fraction`` of the flow's RMS speed."""
    return fraction * flow_rms(flow) * geo.speed_scale


def vehicle_arguments(
    flow_source: str,
    geo: GeoFrame,
    *,
    autopilot: str,
    start: Sequence[float],
    t0: float,
    params: Mapping[str, float],
    speedup: float = 1.0,
    seed: int = 0,
    flow_options: Mapping[str, Any] | None = None,
    vehicle: str = "boat",
    epoch: str | None = None,
) -> list[str]:
    """``dcs-sitl`` options (without ``--connect``): the flow (with ``--flow-option KEY=JSON``
    for each of a flow file's ``flow_options``: depth, time window, ...), geography,
    autopilot, vehicle, start point, the flow clock (held at ``t0``; ``epoch`` the UTC of
    flow time 0, if known), clock, seed and ``--param NAME=VALUE`` for each of ``params``."""
    options = [
        arg
        for key, value in (flow_options or {}).items()
        for arg in ("--flow-option", f"{key}={json.dumps(_plain(value))}")
    ]
    argv = [
        *("--flow", flow_source, *options, "--autopilot", autopilot, "--vehicle", vehicle),
        *("--lat", repr(geo.lat), "--lon", repr(geo.lon), "--alt", repr(geo.alt)),
        *("--length-scale", repr(geo.length_scale), "--time-scale", repr(geo.time_scale)),
        *("--start", repr(float(start[0])), repr(float(start[1]))),
        *("--flow-t0", repr(float(t0)), "--speedup", f"{speedup:g}", "--seed", str(seed)),
    ]
    if epoch is not None:
        argv += ["--epoch", epoch]
    for name, value in params.items():
        argv += ["--param", f"{name}={value:.6g}"]
    return argv


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value
