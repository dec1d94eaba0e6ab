"""A planned mission past a keep-out box, flown by ``dcs-sitl`` with its geofence enforced:
the path keeps the keep-out margin between its nodes too, the fence's exclusion is the box
itself, and the vehicle, switching to the next item within its acceptance radius, never
enters the box."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from dcs_gcs.link.fly import fly
from dcs_gcs.mission.fence import prepare_mission
from dcs_gcs.planner import plan_mission
from dcs_gcs.spec import MissionSpec
from sitl.launcher import SitlProcess

#: A box across the straight way from the start to the goal.
BOX = [0.5, 0.7, 0.3, 0.7]
START, GOAL = [0.2, 0.5], [1.0, 0.5]


def box_distance(x: np.ndarray, y: np.ndarray, geo) -> np.ndarray:
    """Metres from domain points to the box (shapely, in local metres; 0 inside)."""
    north, east = geo.domain_to_ned(np.asarray(x), np.asarray(y))
    b_n, b_e = geo.domain_to_ned(np.array(BOX[2:]), np.array(BOX[:2]))
    box = shapely.box(b_n[0], b_e[0], b_n[1], b_e[1])
    return shapely.distance(shapely.points(np.column_stack([north, east])), box)


@pytest.fixture(scope="module")
def plan(gyre_reference):
    spec = MissionSpec(name="keep-out across the way")
    spec.planner.m, spec.planner.c2, spec.planner.ordering = 1, 1, "shuffle"
    spec.planner.keep_out = [BOX]
    spec.trajectory.start, spec.trajectory.goal = START, GOAL
    spec.trajectory.nodes = 6
    spec.trajectory.weights = [1.0, 0.0, 1.0]  # the shortest mission: no E
    return plan_mission(spec, context=gyre_reference)


def test_the_planned_path_keeps_the_margin_between_its_nodes(plan):
    geo, traj = plan.spec.geo, plan.trajectory
    margin = plan.spec.keep_out_margin()
    assert margin == 2 * plan.spec.mission.acceptance_radius  # the default
    pos, _ = traj.at(np.linspace(traj.t[0], traj.t[-1], 100 * traj.t.size))
    passes = box_distance(pos[:, 0], pos[:, 1], geo)
    assert passes.min() >= margin
    # the plan's figure, in metres: a lower bound of that, at least the margin
    assert margin <= plan.solver["min_clearance"] <= passes.min()
    assert plan.solver["keep_out_margin"] == margin
    # the fence the vehicle gets: the box itself, not grown by the margin
    mission, warnings = prepare_mission(plan)
    (keep_out,) = [p for p in mission.fence.polygons if p.name == "keep-out 1"]
    x, y = geo.geodetic_to_domain(keep_out.vertices[:, 0], keep_out.vertices[:, 1])
    np.testing.assert_allclose([x.min(), x.max(), y.min(), y.max()], BOX, atol=1e-7)
    assert warnings == []  # no leg within the acceptance radius of the box


def test_the_vehicle_flies_it_past_the_box_without_a_fence_breach(plan):
    args = ["--connect", "udpin:127.0.0.1:0", "--speedup", "20", "--param", "SIM_MAX_SPD=10"]
    with SitlProcess([*args, "--start", *map(str, START)]) as sitl:
        # a breach puts the vehicle in HOLD (SIM_FENCE_ACT) and fly raises MissionInterrupted
        result = fly(plan, sitl.gcs_url, timeout=10.0)
    assert result.fence["verified"] and result.fence["polygons"] == 2  # domain and box
    assert result.aborted is None and result.reached == result.items
    track = result.track
    assert len(track) > 20 and box_distance(track.x, track.y, plan.spec.geo).min() > 0
