"""Mission execution: acceptance radius, hold time, speed changes, jumps, RTL, land, end."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.geo import GeoFrame
from sitl.mission_runner import MissionState
from tests.sitl.helpers import item

M = mavlink
CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def _start(b):
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert b.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, 4, 4) == 0


def _distance_to(b, xy) -> float:
    north, east = GeoFrame().domain_to_ned(*xy)
    return float(np.hypot(b.vehicle.model.position[0] - north, b.vehicle.model.position[1] - east))


def test_acceptance_radius_and_hold_time(bench):
    items = [
        item(0, xy=(0.3, 0.1), params=(4.0, 5.0, 0, 0)),  # hold 4 s, radius 5 m
        item(1, xy=(0.3, 0.3), params=(0.0, 0.0, 0, 0)),  # default radius (SIM_ACC_RAD 2 m)
    ]
    assert bench.upload(items) == M.MAV_MISSION_ACCEPTED
    _start(bench)
    for _ in range(3000):
        bench.steps(1)
        if _distance_to(bench, (0.3, 0.1)) <= 5.0:  # inside the acceptance radius
            break
    t_inside = bench.vehicle.sim_time
    bench.gcs.clear()
    # reached (as PX4 reports it) once the hold time has passed inside the radius
    assert bench.expect("MISSION_ITEM_REACHED", max_steps=1000).seq == 0
    assert bench.vehicle.sim_time - t_inside == pytest.approx(4.0, abs=0.05)
    assert bench.expect("MISSION_CURRENT", max_steps=2, where=lambda m: m.seq == 1)
    assert bench.expect("MISSION_ITEM_REACHED", max_steps=5000).seq == 1
    assert _distance_to(bench, (0.3, 0.3)) <= 2.0
    done = bench.expect("MISSION_CURRENT", where=lambda m: m.mission_state == 5)
    assert (done.seq, done.total) == (1, 2)
    bench.run(30.0)
    assert _distance_to(bench, (0.3, 0.3)) < 2.0  # keeps station at the end


def test_change_speed_and_jump(bench):
    items = [
        item(0, M.MAV_CMD_DO_CHANGE_SPEED, params=(1, 1.0, -1, 0)),
        item(1, xy=(0.3, 0.1), params=(0, 1.0, 0, 0)),
        item(2, xy=(0.1, 0.1), params=(0, 1.0, 0, 0)),
        item(3, M.MAV_CMD_DO_JUMP, params=(1, 1, 0, 0)),  # repeat the legs once more
    ]
    assert bench.upload(items) == M.MAV_MISSION_ACCEPTED
    _start(bench)
    bench.run(10.0)
    assert np.linalg.norm(bench.vehicle.model.ground_velocity[:2]) == pytest.approx(1.0, rel=0.01)
    seqs = [bench.expect("MISSION_ITEM_REACHED", max_steps=20000).seq for _ in range(6)]
    assert seqs == [0, 1, 2, 1, 2, 3]
    assert bench.vehicle.runner.state is MissionState.COMPLETE


def test_loiter_unlimited_never_finishes(bench):
    items = [item(0, xy=(0.2, 0.1)), item(1, M.MAV_CMD_NAV_LOITER_UNLIM, xy=(0.2, 0.2))]
    bench.upload(items)
    _start(bench)
    bench.run(120.0)
    assert bench.vehicle.runner.current == 1
    assert bench.vehicle.runner.state is MissionState.ACTIVE
    assert _distance_to(bench, (0.2, 0.2)) < 2.0


def test_return_to_launch_item_and_rally_points(bench):
    rally = item(0, M.MAV_CMD_NAV_RALLY_POINT, xy=(0.35, 0.1))
    rally = rally.__class__(**{**rally.__dict__, "mission_type": M.MAV_MISSION_TYPE_RALLY})
    assert bench.upload([rally], M.MAV_MISSION_TYPE_RALLY) == M.MAV_MISSION_ACCEPTED
    items = [item(0, xy=(0.3, 0.1)), item(1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    bench.upload(items)
    _start(bench)
    bench.expect("MISSION_ITEM_REACHED", max_steps=5000)
    bench.run(40.0)
    assert _distance_to(bench, (0.35, 0.1)) < 2.0  # the rally point is nearer than home
    assert bench.vehicle.runner.state is MissionState.COMPLETE


def test_copter_mission_climbs_and_lands_then_disarms(bench_factory):
    b = bench_factory(vehicle="copter")
    items = [
        item(0, M.MAV_CMD_NAV_TAKEOFF, params=(0, 0, 0, math.nan), z=6.0),
        item(1, xy=(0.2, 0.1), z=6.0, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT),
        item(2, M.MAV_CMD_NAV_LAND, xy=(0.2, 0.15)),
    ]
    assert b.upload(items) == M.MAV_MISSION_ACCEPTED
    _start(b)
    assert b.expect("MISSION_ITEM_REACHED", max_steps=3000).seq == 0
    assert b.vehicle.model.position[2] == pytest.approx(-6.0, abs=0.5)
    assert b.expect("MISSION_ITEM_REACHED", max_steps=5000).seq == 1
    assert b.expect("MISSION_ITEM_REACHED", max_steps=5000).seq == 2
    b.run(2.0)
    assert not b.vehicle.armed and b.vehicle.model.position[2] == 0.0
    assert _distance_to(b, (0.2, 0.15)) < 2.5


def test_mavsdk_style_items_delay_and_payload(bench):
    items = [
        item(0, xy=(0.2, 0.1)),
        item(1, M.MAV_CMD_NAV_DELAY, params=(3.0, -1, -1, -1)),
        item(2, M.MAV_CMD_IMAGE_START_CAPTURE, params=(0, 0, 1, 0)),
        item(3, xy=(0.2, 0.15)),
    ]
    assert bench.upload(items) == M.MAV_MISSION_ACCEPTED
    _start(bench)
    assert bench.expect("MISSION_ITEM_REACHED", max_steps=5000).seq == 0
    t0 = bench.vehicle.sim_time
    assert bench.expect("MISSION_ITEM_REACHED", max_steps=500).seq == 1
    assert bench.vehicle.sim_time - t0 == pytest.approx(3.0, abs=0.05)
    assert bench.expect("MISSION_ITEM_REACHED", max_steps=5).seq == 2


def test_mission_pauses_outside_mission_mode_and_resumes(bench):
    items = [item(0, xy=(0.3, 0.1)), item(1, xy=(0.3, 0.3))]
    bench.upload(items)
    _start(bench)
    bench.run(5.0)
    assert bench.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 0) == M.MAV_RESULT_ACCEPTED
    assert bench.vehicle.mode.name == "HOLD"
    assert bench.vehicle.runner.state is MissionState.PAUSED
    here = bench.vehicle.model.position.copy()
    bench.run(10.0)
    assert np.hypot(*(bench.vehicle.model.position[:2] - here[:2])) < 0.5
    assert bench.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 1) == M.MAV_RESULT_ACCEPTED
    assert bench.expect("MISSION_ITEM_REACHED", max_steps=5000).seq == 0


def test_new_upload_restarts_and_empty_mission_denies_start(bench):
    assert bench.command(M.MAV_CMD_MISSION_START) == M.MAV_RESULT_DENIED
    bench.upload([item(0, xy=(0.2, 0.1)), item(1, xy=(0.2, 0.2))])
    cur = bench.expect("MISSION_CURRENT", where=lambda m: m.total == 2)
    assert (cur.seq, cur.mission_state) == (0, 2)  # NOT_STARTED


def test_pass_through_waypoints_keep_the_commanded_speed(bench_factory):
    # Ten waypoints 10 m apart along y = 0.1 (100 m per domain unit), no hold time: the
    # vehicle flies through them at the DO_CHANGE_SPEED speed and stops only at the last.
    bench = bench_factory(params={"SIM_MAX_SPD": 10.0})  # 5 m/s against a 3 m/s current
    speed = 5.0
    legs = [item(k + 1, xy=(0.2 + 0.1 * k, 0.1), params=(0, 0, 0, 0)) for k in range(10)]
    items = [item(0, M.MAV_CMD_DO_CHANGE_SPEED, params=(1, speed, -1, 0)), *legs]
    assert bench.upload(items) == M.MAV_MISSION_ACCEPTED
    bench.vehicle.model.position[:2] = GeoFrame().domain_to_ned(0.1, 0.1)
    _start(bench)
    assert bench.expect("MISSION_ITEM_REACHED", max_steps=2000, where=lambda m: m.seq == 1)
    t_first = bench.vehicle.sim_time
    assert bench.expect("MISSION_ITEM_REACHED", max_steps=5000, where=lambda m: m.seq == 9)
    flown = bench.vehicle.sim_time - t_first
    # 80 m at 5 m/s is 16 s; slowing down for each waypoint (speed capped by SIM_POS_P times
    # the distance to it) takes about 35 s.
    assert flown == pytest.approx(80.0 / speed, rel=0.1)
