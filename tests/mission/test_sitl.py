"""The SITL vehicle of a mission: its limits come from the spec (v_max, a_max through the geo
frame's scales), not from what a plan needs."""

from dataclasses import replace

import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre
from dcs_gcs.flow.statistics import flow_acceleration
from dcs_gcs.mission.sitl import sitl_arguments, vehicle_limits
from dcs_gcs.plan import Plan, Trajectory
from dcs_gcs.spec import MissionSpec


def spec_with(**trajectory) -> MissionSpec:
    spec = MissionSpec()
    spec.geo = replace(spec.geo, length_scale=50.0, time_scale=5.0)  # 10 m/s, 2 m/s^2 per unit
    for key, value in trajectory.items():
        setattr(spec.trajectory, key, value)
    return spec


def test_limits_from_the_spec_through_the_geo_scales():
    flow = DoubleGyre()
    spec = spec_with(v_max=0.5, a_max=1.5)
    limits = vehicle_limits(spec, flow)
    # own speed: v_max (0.5 units = 5 m/s) + 10 %; acceleration: (a_max + the flow's) * 2
    assert limits["SIM_MAX_SPD"] == pytest.approx(1.1 * 0.5 * 10.0)
    assert limits["SIM_MAX_ACC"] == pytest.approx((1.5 + flow_acceleration(flow, 0.5)) * 2.0)
    ground = vehicle_limits(spec_with(v_max=0.5, a_max=1.5, speed_limit="ground"), flow)
    assert ground["SIM_MAX_SPD"] == pytest.approx(1.1 * (0.5 + 0.1 * np.pi * 1.5) * 10, rel=1e-3)


def test_sitl_arguments_do_not_depend_on_what_the_plan_needs():
    """A plan that accelerates far beyond a_max does not make the vehicle stronger."""
    spec = spec_with(a_max=1.0)
    t = np.linspace(0.0, 2.0, 9)
    xy = np.column_stack([0.2 + 0.1 * np.sin(5 * t), 0.5 + 0.1 * np.cos(5 * t)])
    vel = 0.5 * np.column_stack([np.cos(5 * t), -np.sin(5 * t)])  # |a| = 2.5 >> a_max
    plan = Plan(spec, xy[[4]], [0], [0], Trajectory(t, xy, vel, [0, 4, 8]), {"D": 2.0})
    flow = DoubleGyre()
    argv, params = sitl_arguments(spec, plan, flow=flow)
    assert params["SIM_MAX_ACC"] == pytest.approx(vehicle_limits(spec, flow)["SIM_MAX_ACC"])
    assert params["SIM_MAX_SPD"] == pytest.approx(vehicle_limits(spec, flow)["SIM_MAX_SPD"])
    assert f"SIM_MAX_ACC={params['SIM_MAX_ACC']:.6g}" in argv
    assert argv[argv.index("--start") + 1 : argv.index("--start") + 3] == ["0.2", "0.6"]
    assert params["SIM_FLOW_NOISE"] > 0
    # without a plan: the same vehicle, no sensor noise set
    _, bare = sitl_arguments(spec, flow=flow)
    assert bare == {k: params[k] for k in ("SIM_MAX_SPD", "SIM_MAX_ACC")}
