"""Plan -> mission items: layout, exact sensing waypoints, spacing, timing, home, reverse."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.errors import SpecError
from dcs_gcs.mission import first_difference, items_to_domain, items_to_geodetic, plan_to_mission
from dcs_gcs.mission.items import MissionItem

WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED


def nav(mission):
    return [it for it in mission.items if it.command == WAYPOINT]


def test_px4_layout_frames_and_params(plan):
    mission = plan_to_mission(plan)
    spec = plan.spec.mission
    assert [it.seq for it in mission.items] == list(range(len(mission)))
    assert mission.items[0].command == WAYPOINT and mission.items[0].current == 1
    assert all(it.current == 0 for it in mission.items[1:])
    for it in nav(mission):
        assert it.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        assert isinstance(it.x, int) and isinstance(it.y, int)
        assert it.z == spec.altitude and it.param2 == spec.acceptance_radius
        assert it.param3 == 0 and math.isnan(it.param4)
    speeds = [it for it in mission.items if it.command == SPEED]
    assert speeds and mission.items[1].command == SPEED
    for it in speeds:
        assert it.frame == mavlink.MAV_FRAME_MISSION and it.param1 == 1.0 and it.param2 > 0
    assert {it.command for it in mission.items} == {WAYPOINT, SPEED}


def test_sensing_waypoints_are_kept_exactly(plan_factory):
    plan = plan_factory(hold_time=3.0)
    mission = plan_to_mission(plan)
    geo, alt = plan.spec.geo, plan.spec.mission.altitude
    assert len(mission.sensing_seq) == len(plan.order)
    wp = plan.ordered_waypoints
    lat, lon = geo.domain_to_geodetic(wp[:, 0], wp[:, 1], alt)
    for k, seq in enumerate(mission.sensing_seq):
        it = mission.items[seq]
        assert it.x == round(lat[k] * 1e7) and it.y == round(lon[k] * 1e7)
        assert it.param1 == 3.0
    others = [it for it in nav(mission) if it.seq not in mission.sensing_seq]
    assert all(it.param1 == 0.0 for it in others)
    back = items_to_domain([mission.items[s] for s in mission.sensing_seq], geo)
    assert np.abs(back - plan.ordered_waypoints).max() < 2e-4  # 1e-7 deg is about 1 cm


def test_start_and_goal_are_the_trajectory_ends(plan):
    mission = plan_to_mission(plan)
    ends = items_to_domain([nav(mission)[0], nav(mission)[-1]], plan.spec.geo)
    traj = plan.trajectory
    assert np.abs(ends - traj.xy[[0, -1]]).max() < 2e-4


@pytest.mark.parametrize("spacing", [5.0, 10.0, 25.0])
def test_items_are_about_spacing_apart_and_on_the_path(plan_factory, spacing):
    plan = plan_factory(spacing=spacing)
    mission = plan_to_mission(plan)
    geo = plan.spec.geo
    pts = mission.domain(geo) * geo.length_scale  # metres
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert 0.6 * spacing < np.median(gaps) <= 1.1 * spacing
    assert gaps.max() < 1.6 * spacing
    # every item lies on the spline (within centimetres)
    _, dense, _ = plan.trajectory.sample(1e-3)
    dist = np.linalg.norm(pts[:, None, :] - dense[None, :, :] * geo.length_scale, axis=2)
    assert dist.min(axis=1).max() < 0.05


def test_speeds_keep_the_planned_timing(plan_factory):
    plan = plan_factory(spacing=8.0)
    geo = plan.spec.geo
    for tolerance in (0.0, 0.05):
        mission = plan_to_mission(plan, speed_tolerance=tolerance)
        speed, elapsed, last = None, 0.0, None
        flown = []
        for it in mission.items:
            if it.command == SPEED:
                speed = float(np.float32(it.param2))
                continue
            p = items_to_domain([it], geo)[0] * geo.length_scale
            if last is not None:
                elapsed += np.linalg.norm(p - last) / speed
            flown.append(elapsed)
            last = p
        planned = geo.to_seconds(mission.arrival[~np.isnan(mission.arrival)] - plan.trajectory.t[0])
        err = np.abs(np.array(flown) - planned)
        assert err.max() <= max(0.02, tolerance * planned.max())  # 1 cm rounding, float32
        n_speed = sum(it.command == SPEED for it in mission.items)
        if tolerance == 0.0:
            assert n_speed == len(nav(mission)) - 1
        else:
            assert n_speed < len(nav(mission)) - 1


def test_ardupilot_has_a_home_item_zero(ardupilot_plan):
    mission = plan_to_mission(ardupilot_plan)
    home = mission.items[0]
    geo = ardupilot_plan.spec.geo
    assert mission.has_home_item and home.current == 1
    assert home.frame == mavlink.MAV_FRAME_GLOBAL and home.command == WAYPOINT
    assert home.z == geo.alt
    start = nav(mission)[1]
    assert (home.x, home.y) == (start.x, start.y)
    assert mission.home == (home.lat, home.lon, geo.alt)
    assert len(mission.path_items) == len(nav(mission)) - 1
    ardupilot_plan.spec.mission.autopilot = "px4"
    px4 = plan_to_mission(ardupilot_plan)
    assert len(px4) == len(mission) - 1
    pairs = zip(px4.items, mission.items[1:], strict=True)
    assert all(first_difference(a, b) is None for a, b in pairs)


def test_geo_frame_scales_the_mission(plan_factory):
    plan = plan_factory()
    small = plan_to_mission(plan)
    plan.spec.geo = type(plan.spec.geo)(length_scale=200.0, time_scale=10.0)
    big = plan_to_mission(plan)
    assert len(nav(big)) > 1.7 * len(nav(small))
    v_small = max(it.param2 for it in small.items if it.command == SPEED)
    v_big = max(it.param2 for it in big.items if it.command == SPEED)
    assert v_big == pytest.approx(2 * v_small, rel=0.1)


def test_reverse_conversion(plan):
    mission = plan_to_mission(plan)
    geo = plan.spec.geo
    lla = items_to_geodetic(mission.items)
    assert lla.shape == (len(nav(mission)), 3)
    assert np.all(lla[:, 2] == plan.spec.mission.altitude)
    xy = items_to_domain(mission.items, geo)
    lat, lon = geo.domain_to_geodetic(xy[:, 0], xy[:, 1], plan.spec.mission.altitude)
    assert np.abs(lat - lla[:, 0]).max() < 1e-9 and np.abs(lon - lla[:, 1]).max() < 1e-9


def test_inconsistent_plan_is_a_spec_error(plan):
    plan.waypoints = plan.waypoints + 0.01
    with pytest.raises(SpecError, match="misses its waypoints"):
        plan_to_mission(plan)


def test_first_difference_compares_as_the_wire_does():
    a = MissionItem(0, 6, 16, param1=0.1, param4=math.nan, x=1, y=2, z=10.0)
    b = MissionItem(0, 6, 16, param1=float(np.float32(0.1)), param4=math.nan, x=1, y=2, z=10.0)
    assert first_difference(a, b) is None
    b.current = 1
    assert first_difference(a, b) is None  # current is the vehicle's business
    b.y = 3
    assert first_difference(a, b) == "y"
