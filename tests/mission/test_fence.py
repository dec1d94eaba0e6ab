"""The plan's geofence: polygons from the domain, keep-outs and land; items, files, checks."""

import json

import numpy as np
import pytest
import shapely
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.flow import DoubleGyre, GriddedFlow
from dcs_gcs.mission import (
    Fence,
    FenceViolation,
    build_fence,
    check_mission,
    plan_to_mission,
    read_plan,
    write_fence_wpl,
    write_plan,
)
from dcs_gcs.mission.fence import land_polygons, prepare_mission
from dcs_gcs.spec import MissionSpec
from tests.mission.conftest import make_plan

M = mavlink


def land_flow(mask_fn) -> GriddedFlow:
    """The double gyre on a 51 x 26 grid with NaN (land) where ``mask_fn(X, Y)``."""
    x, y, t = np.linspace(0, 2, 51), np.linspace(0, 1, 26), np.linspace(0, 10, 11)
    X, Y = np.meshgrid(x, y)
    u, v = DoubleGyre().velocity(X[None], Y[None], t[:, None, None])
    land = mask_fn(X, Y)
    return GriddedFlow(x, y, t, np.where(land, np.nan, u), np.where(land, np.nan, v))


def island(X, Y):
    return (X - 1.0) ** 2 / 0.04 + (Y - 0.5) ** 2 / 0.02 < 1


def atoll(X, Y):
    """A ring of land around a lagoon of water, and the island."""
    r2 = (X - 0.5) ** 2 + (Y - 0.6) ** 2
    return ((r2 < 0.04) & (r2 > 0.01)) | island(X, Y)


def as_shapes(fence: Fence, geo) -> list:
    return [p.ned(geo) for p in fence.polygons]


def test_domain_and_keep_outs_are_exact_polygons():
    spec = MissionSpec()
    spec.planner.keep_out = [[0.85, 1.15, 0.3, 0.7], [1.4, 1.6, 0.0, 0.35]]
    spec.mission.fence_margin = 10.0
    fence = build_fence(spec, DoubleGyre())
    assert [(p.name, p.inclusion) for p in fence.polygons] == [
        ("domain", True),
        ("keep-out 1", False),
        ("keep-out 2", False),
    ]
    geo = spec.geo
    domain, box, _ = as_shapes(fence, geo)
    n0, e0 = geo.domain_to_ned(0.0, 0.0)
    n1, e1 = geo.domain_to_ned(2.0, 1.0)
    # the domain rectangle grown by 10 m on every side (200 m x 100 m -> 220 x 120)
    assert domain.area == pytest.approx(220 * 120, rel=1e-4)
    assert domain.contains(shapely.Point(n0 - 9, e0 - 9))
    assert not domain.contains(shapely.Point(n1 + 11, e1))
    assert box.area == pytest.approx(30 * 40, rel=1e-4)
    assert fence.land is None


def test_items_are_fence_vertices_with_their_counts_and_read_back():
    spec = MissionSpec()
    spec.planner.keep_out = [[0.85, 1.15, 0.3, 0.7]]
    fence = build_fence(spec, DoubleGyre())
    items = fence.items()
    assert [it.seq for it in items] == list(range(8))
    assert {it.mission_type for it in items} == {M.MAV_MISSION_TYPE_FENCE}
    assert [it.command for it in items] == [M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 4 + [
        M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    ] * 4
    assert {it.param1 for it in items} == {4.0}
    back = Fence.from_items(items)
    assert [p.inclusion for p in back.polygons] == [True, False]
    for a, b in zip(fence.polygons, back.polygons, strict=True):
        assert np.abs(a.vertices - b.vertices).max() < 1e-7


def test_land_becomes_exclusions_inside_the_mask_within_the_vertex_budget():
    flow = land_flow(atoll)
    spec = MissionSpec()
    geo = spec.geo
    land = shapely.union_all(
        [shapely.box(x0, y0, x1, y1) for x0, x1, y0, y1 in _boxes(flow)]
    )  # the cells the planner avoids
    for budget in (200, 40, 12):
        shapes, summary = land_polygons(flow, budget, geo)
        assert summary.vertices == sum(len(s.exterior.coords) - 1 for s in shapes) <= budget
        assert all(not s.interiors for s in shapes)  # MAVLink polygons have no holes
        assert all(land.buffer(1e-9).contains(s) for s in shapes)  # inside the mask
        covered = shapely.union_all(shapes).area / land.area
        assert summary.coverage == pytest.approx(covered, rel=1e-6)
    # with room enough, the fence is the mask itself, lagoon cut open (no hole, no water lost)
    shapes, summary = land_polygons(flow, 200, geo)
    assert summary.coverage == pytest.approx(1.0) and summary.inset == 0.0
    lagoon = shapely.Point(0.5, 0.6)
    assert not any(s.contains(lagoon) for s in shapes)


def _boxes(flow):
    from dcs_gcs.flow import masked_boxes

    return masked_boxes(flow)


def test_a_small_budget_warns_that_the_land_fence_covers_little():
    spec = MissionSpec()
    spec.mission.fence_vertices = 8
    fence = build_fence(spec, land_flow(atoll))
    assert fence.land.vertices <= 8 and fence.land.coverage < 0.9
    assert "raise mission.fence_vertices" in fence.land.warning


def test_a_mission_through_a_keep_out_is_refused_naming_the_legs():
    plan = make_plan()  # passes (0.5, 0.8) and (1.0, 0.3)
    plan.spec.planner.keep_out = [[0.7, 0.8, 0.0, 1.0]]  # a band across the path
    mission = plan_to_mission(plan)
    fence = build_fence(plan.spec, DoubleGyre())
    with pytest.raises(FenceViolation) as err:
        check_mission(mission, fence, plan.spec.geo, 2.0)
    text = str(err.value)
    assert "enters keep-out 1 by " in text and "nothing was uploaded" in text
    assert err.value.exit_code == 4


def test_a_mission_outside_the_domain_is_refused_and_a_near_miss_warned():
    plan = make_plan()
    mission = plan_to_mission(plan)
    spec = MissionSpec()
    spec.mission.fence_margin = 0.0
    small = build_fence(spec, land_flow(lambda X, Y: X > 10))  # no land
    shrunk = GriddedFlow(
        np.linspace(0, 1.2, 13), np.linspace(0, 1, 11), np.linspace(0, 1, 3),
        np.zeros((3, 11, 13)), np.zeros((3, 11, 13)),
    )  # fmt: skip
    with pytest.raises(FenceViolation, match="leaves domain"):
        check_mission(mission, build_fence(spec, shrunk), spec.geo, 2.0)
    assert check_mission(mission, small, spec.geo, 2.0) == []
    path = mission.domain(spec.geo)
    low = path[(path[:, 0] > 1.2) & (path[:, 0] < 1.3), 1].min()  # the path's lowest there
    spec.planner.keep_out = [[1.2, 1.3, 0.0, low - 0.05]]  # 5 m below it
    warned = check_mission(mission, build_fence(spec, DoubleGyre()), spec.geo, 20.0)
    assert len(warned) == 1 and "m from keep-out 1, within the acceptance radius" in warned[0]
    assert check_mission(mission, build_fence(spec, DoubleGyre()), spec.geo, 0.5) == []


def test_prepare_mission_attaches_the_fence_unless_told_not_to():
    plan = make_plan()
    mission, warnings = prepare_mission(plan)
    assert mission.fence is not None and len(mission.fence) == 1 and warnings == []
    plan.spec.mission.fence = False
    assert prepare_mission(plan)[0].fence is None
    assert prepare_mission(plan, fence=True)[0].fence is not None


def test_plan_file_geofence_round_trip(tmp_path):
    plan = make_plan()
    plan.spec.planner.keep_out = [[1.6, 1.8, 0.1, 0.3]]
    mission, _ = prepare_mission(plan)
    path = write_plan(tmp_path / "m.plan", mission)
    doc = json.loads(path.read_text())
    polygons = doc["geoFence"]["polygons"]
    assert [p["inclusion"] for p in polygons] == [True, False]
    assert all(len(p["polygon"]) == 4 for p in polygons)
    back = read_plan(path)
    for a, b in zip(mission.fence.polygons, back.fence.polygons, strict=True):
        assert a.inclusion == b.inclusion and np.abs(a.vertices - b.vertices).max() < 1e-9


def test_plan_file_geofence_errors_name_the_field(tmp_path):
    mission, _ = prepare_mission(make_plan())
    path = write_plan(tmp_path / "m.plan", mission)
    doc = json.loads(path.read_text())
    doc["geoFence"]["polygons"][0]["polygon"][2] = [91.0, 0.0]
    path.write_text(json.dumps(doc, indent=2))
    from dcs_gcs.mission import MissionFileError

    with pytest.raises(MissionFileError, match=r"geoFence\.polygons\[0\]\.polygon\[2\]"):
        read_plan(path)


@pytest.mark.parametrize("pymavlink_mode", ["mavlink2"], indirect=True)  # as MAVProxy runs it
def test_fence_wpl_is_what_mavproxy_fence_load_reads(tmp_path, pymavlink_mode):
    from pymavlink import mavwp

    spec = MissionSpec()
    spec.planner.keep_out = [[0.85, 1.15, 0.3, 0.7]]
    fence = build_fence(spec, DoubleGyre())
    path = write_fence_wpl(tmp_path / "f.waypoints", fence)
    loader = mavwp.MissionItemProtocol_Fence(1, 1)
    loader.load(str(path))
    assert loader.count() == 8
    items = fence.items()
    for k in range(8):
        w = loader.item(k)
        assert (w.seq, w.command, w.param1) == (k, items[k].command, 4.0)
        assert abs(w.x * 1e7 - items[k].x) < 1 and abs(w.y * 1e7 - items[k].y) < 1


def test_copters_get_a_takeoff_at_the_mission_altitude():
    plan = make_plan()
    boat = plan_to_mission(plan)
    copter = plan_to_mission(plan, vehicle="copter")
    assert len(copter) == len(boat) + 1 and copter.start_seq == 1 and boat.start_seq == 0
    takeoff = copter.items[0]
    assert takeoff.command == M.MAV_CMD_NAV_TAKEOFF and takeoff.z == plan.spec.mission.altitude
    assert (takeoff.x, takeoff.y) == (boat.items[0].x, boat.items[0].y)
    assert copter.sensing_seq == [s + 1 for s in boat.sensing_seq]
    ardu = make_plan(autopilot="ardupilot")
    ardu.spec.mission.vehicle = "copter"  # the spec decides when no vehicle is given
    mission = plan_to_mission(ardu)
    assert mission.items[1].command == M.MAV_CMD_NAV_TAKEOFF and mission.start_seq == 2
