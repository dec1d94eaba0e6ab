"""Synthetic plans for the mission tests (the planner is not needed to test the mission)."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from dcs_gcs.plan import Plan, Trajectory
from dcs_gcs.spec import MissionSpec

#: start, three sensing waypoints in visiting order, goal (double-gyre domain [0,2]x[0,1]).
POINTS = np.array([[0.1, 0.1], [0.5, 0.8], [1.0, 0.3], [1.5, 0.7], [1.9, 0.9]])


def make_plan(
    autopilot: str = "px4",
    spacing: float = 10.0,
    hold_time: float = 0.0,
    nodes_per_leg: int = 10,
    points: np.ndarray = POINTS,
) -> Plan:
    """A plan whose trajectory is a natural cubic spline through ``points`` at 0.3 units/time.

    The waypoints are stored shuffled with an ``order`` that puts them back in visiting
    order, as the planner does.
    """
    spec = MissionSpec()
    spec.mission.autopilot = autopilot
    spec.mission.spacing = spacing
    spec.mission.hold_time = hold_time
    spec.validate()
    legs = np.linalg.norm(np.diff(points, axis=0), axis=1)
    t_points = spec.trajectory.t0 + np.concatenate([[0.0], np.cumsum(legs / 0.3)])
    curve = CubicSpline(t_points, points, bc_type="natural")
    legs_t = [np.linspace(a, b, nodes_per_leg, endpoint=False) for a, b in pairwise(t_points)]
    t = np.concatenate([*legs_t, t_points[-1:]])
    xy = curve(t)
    xy[::nodes_per_leg] = points  # exact at the waypoint nodes
    trajectory = Trajectory(t, xy, curve(t, 1), np.arange(points.shape[0]) * nodes_per_leg)
    sensing = points[1:-1]
    shuffle = np.roll(np.arange(sensing.shape[0]), 1)
    order = np.argsort(shuffle).tolist()
    plan = Plan(
        spec=spec,
        waypoints=sensing[shuffle],
        indices=np.arange(sensing.shape[0]),
        order=order,
        trajectory=trajectory,
        costs={"D": 1.0, "E": 1.0, "F": 1.0, "J": 3.0},
    )
    assert np.allclose(plan.ordered_waypoints, sensing)
    return plan


@pytest.fixture
def plan() -> Plan:
    return make_plan()


@pytest.fixture
def ardupilot_plan() -> Plan:
    return make_plan(autopilot="ardupilot", hold_time=2.0)


@pytest.fixture
def plan_factory():
    """``make_plan`` as a fixture, for tests that need several plans."""
    return make_plan


@pytest.fixture(params=["mavlink1", "mavlink2"])
def pymavlink_mode(request, monkeypatch):
    """pymavlink's process-wide protocol as its tools run it: MAVLink 1 or 2 (restored after).

    ``mavwp`` builds items by ``MAVLINK20`` and ``mavutil.mavlink``; both are set together, as
    ``mavutil.set_dialect`` does, so no test sees the other's leftovers.
    """
    from pymavlink import mavutil
    from pymavlink.dialects.v10 import common as v10
    from pymavlink.dialects.v20 import common as v20

    if request.param == "mavlink2":
        monkeypatch.setenv("MAVLINK20", "1")
        monkeypatch.setattr(mavutil, "mavlink", v20)
    else:
        monkeypatch.delenv("MAVLINK20", raising=False)
        monkeypatch.setattr(mavutil, "mavlink", v10)
    return request.param
