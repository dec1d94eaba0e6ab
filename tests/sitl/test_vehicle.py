"""The vehicle on the wire (lockstep, real UDP): commands, modes, drift, ArduPilot variant."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.flow import DoubleGyre, GriddedFlow
from dcs_gcs.geo import GeoFrame
from sitl.vehicle import resolve_frame
from tests.sitl.helpers import item

M = mavlink
CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
PX4_HOLD = 0x03040000
PX4_MISSION = 0x04040000


def _rk4_track(flow, start, t0, t1, dt=1e-3):
    """Independent RK4 integration of dx/dt = flow(x, t) in domain units."""

    def f(p, t):
        u, v = flow.velocity(p[0], p[1], t)
        return np.array([float(u), float(v)])

    p, t = np.array(start, dtype=float), t0
    for _ in range(round((t1 - t0) / dt)):
        k1 = f(p, t)
        k2 = f(p + dt / 2 * k1, t + dt / 2)
        k3 = f(p + dt / 2 * k2, t + dt / 2)
        k4 = f(p + dt * k3, t + dt)
        p = p + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += dt
    return p


def test_drift_matches_independent_rk4_after_five_flow_time_units(bench_factory):
    b = bench_factory(t0=1.5, flow_clock="free")
    frame = GeoFrame()
    b.run(5 * frame.time_scale)
    b.gcs.clear()
    b.steps(1)  # telemetry of this step
    last = b.expect("LOCAL_POSITION_NED")
    t_flow = 1.5 + frame.to_flow_time(last.time_boot_ms / 1000.0)
    x, y = frame.ned_to_domain(last.x, last.y)
    expected = _rk4_track(DoubleGyre(), (0.1, 0.1), 1.5, float(t_flow))
    moved = np.hypot(expected[0] - 0.1, expected[1] - 0.1)
    assert moved > 0.05  # the flow really carried it
    assert np.hypot(x - expected[0], y - expected[1]) < 1e-3


def test_heartbeat_identifies_a_px4_boat(bench):
    hb = bench.expect("HEARTBEAT")
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_SURFACE_BOAT, M.MAV_AUTOPILOT_PX4)
    assert hb.base_mode & CUSTOM and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == PX4_HOLD
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)


def test_arm_disarm_acks_and_repeats_are_idempotent(bench):
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, confirmation=1) == 0
    texts = [t.text for t in bench.gcs.take("STATUSTEXT")]
    assert texts.count("Armed by external command") == 1
    hb = bench.expect("HEARTBEAT", where=lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.system_status == M.MAV_STATE_ACTIVE
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_ACCEPTED
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_ACCEPTED
    assert not bench.vehicle.armed


def test_unsupported_commands_get_unsupported(bench):
    assert bench.command(M.MAV_CMD_DO_PARACHUTE, 1) == M.MAV_RESULT_UNSUPPORTED
    assert bench.command(31999) == M.MAV_RESULT_UNSUPPORTED
    bench.gcs.send(
        M.MAVLink_command_int_message(1, 1, 0, M.MAV_CMD_DO_SET_ROI_NONE, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    )
    ack = bench.expect("COMMAND_ACK")
    assert (ack.command, ack.result) == (M.MAV_CMD_DO_SET_ROI_NONE, M.MAV_RESULT_UNSUPPORTED)
    assert (ack.target_system, ack.target_component) == (255, 190)


def test_set_mode_accepts_repeats_and_denies_unknown(bench):
    assert bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, 4, 4) == M.MAV_RESULT_ACCEPTED
    assert bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, 4, 4) == M.MAV_RESULT_ACCEPTED
    assert bench.expect("HEARTBEAT").custom_mode == PX4_MISSION
    assert bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, 7, 0) == M.MAV_RESULT_DENIED
    assert bench.vehicle.mode.name == "MISSION"
    bench.gcs.send(M.MAVLink_set_mode_message(1, CUSTOM, PX4_HOLD))  # legacy SET_MODE
    bench.steps(2)
    assert bench.vehicle.mode.name == "HOLD"


def test_messages_for_other_systems_are_ignored(bench):
    bench.gcs.send(M.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    bench.none("COMMAND_ACK", 5)
    assert not bench.vehicle.armed


def test_request_message_autopilot_version_and_home(bench):
    assert bench.command(M.MAV_CMD_REQUEST_MESSAGE, 148) == M.MAV_RESULT_ACCEPTED
    version = bench.expect("AUTOPILOT_VERSION")
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    bench.gcs.clear()
    assert bench.command(M.MAV_CMD_REQUEST_MESSAGE, 242) == M.MAV_RESULT_ACCEPTED
    home = bench.expect("HOME_POSITION")
    lat, lon = GeoFrame().domain_to_geodetic(0.1, 0.1)
    assert home.latitude == round(float(lat) * 1e7) and home.longitude == round(float(lon) * 1e7)
    assert (home.x, home.y) == pytest.approx((10.0, 10.0))
    assert bench.command(M.MAV_CMD_REQUEST_MESSAGE, 9999) == M.MAV_RESULT_DENIED
    assert bench.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == M.MAV_RESULT_ACCEPTED
    assert bench.expect("AUTOPILOT_VERSION")


def test_timesync_and_gps_global_origin(bench):
    bench.run(1.0)
    bench.gcs.send(M.MAVLink_timesync_message(0, 123456))
    reply = bench.expect("TIMESYNC")
    v = bench.vehicle
    assert reply.ts1 == 123456
    assert (v.sim_time - v.clock.dt) * 1e9 <= reply.tc1 <= v.sim_time * 1e9  # simulation ns
    assert bench.command(M.MAV_CMD_REQUEST_MESSAGE, 49) == M.MAV_RESULT_ACCEPTED
    origin = bench.expect("GPS_GLOBAL_ORIGIN")
    assert (origin.latitude, origin.longitude) == (212850000, -1578400000)


def test_system_time_is_the_simulation_clock(bench):
    bench.run(3.0)
    bench.gcs.clear()
    st = bench.expect("SYSTEM_TIME", max_steps=60)
    assert st.time_boot_ms == round(bench.vehicle.sim_time * 1000)
    assert st.time_unix_usec > 1.6e15


def test_hold_keeps_station_against_the_flow(bench_factory):
    bench = bench_factory(flow_clock="free")
    v = bench.vehicle
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    start = v.model.position.copy()
    bench.run(60.0)
    assert np.hypot(*(v.model.position[:2] - start[:2])) < 0.2
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == 0
    bench.run(20.0)
    assert np.hypot(*(v.model.position[:2] - start[:2])) > 5.0  # disarmed: it drifts


def test_reposition_and_change_speed(bench):
    v = bench.vehicle
    bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    lat, lon = GeoFrame().domain_to_geodetic(0.4, 0.1)
    bench.gcs.send(
        M.MAVLink_command_int_message(
            1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_REPOSITION, 0, 0,
            -1, 1, 0, math.nan, round(float(lat) * 1e7), round(float(lon) * 1e7), 0.0,
        )
    )  # fmt: skip
    assert bench.expect("COMMAND_ACK").result == M.MAV_RESULT_ACCEPTED
    assert bench.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 1.0) == M.MAV_RESULT_ACCEPTED
    bench.run(5.0)
    assert np.linalg.norm(v.model.ground_velocity[:2]) == pytest.approx(1.0, rel=0.02)
    assert bench.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, -2) == M.MAV_RESULT_ACCEPTED
    bench.run(40.0)
    assert v.mode.name == "HOLD"
    assert v.position_domain == pytest.approx((0.4, 0.1), abs=2e-3)
    assert bench.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 0.0) == M.MAV_RESULT_DENIED


def test_rtl_returns_home(bench):
    v = bench.vehicle
    v.model.position[:2] = [30.0, 50.0]
    bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert bench.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
    assert v.mode.name == "RTL"
    bench.run(60.0)
    assert np.hypot(*(v.model.position[:2] - v.home[:2])) < 2.0


def test_copter_takeoff_and_land(bench_factory):
    b = bench_factory(vehicle="copter")
    v = b.vehicle
    assert b.expect("HEARTBEAT").type == M.MAV_TYPE_QUADROTOR
    assert b.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 8.0) == M.MAV_RESULT_DENIED
    b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert b.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 8.0) == 0
    b.run(20.0)
    assert v.model.position[2] == pytest.approx(-8.0, abs=0.05)
    b.gcs.clear()
    ext = b.expect("EXTENDED_SYS_STATE", max_steps=60)
    assert ext.landed_state == M.MAV_LANDED_STATE_IN_AIR
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_DENIED  # in the air
    assert b.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    b.run(15.0)
    assert v.model.position[2] == 0.0 and not v.armed
    boat = bench_factory()
    assert boat.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_UNSUPPORTED


def test_multiple_vehicles_with_their_own_system_ids(bench_factory):
    a, b = bench_factory(sysid=1), bench_factory(sysid=2)
    assert a.expect("HEARTBEAT").get_srcSystem() == 1
    assert b.expect("HEARTBEAT").get_srcSystem() == 2
    b.gcs.send(M.MAVLink_command_long_message(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    assert b.expect("COMMAND_ACK").result == 0
    assert b.vehicle.armed and not a.vehicle.armed


# ArduPilot -----------------------------------------------------------------------------
def test_ardupilot_rover_modes_and_guided(bench_factory):
    b = bench_factory(autopilot="ardupilot", vehicle="rover")
    v = b.vehicle
    hb = b.expect("HEARTBEAT")
    assert (hb.autopilot, hb.type, hb.custom_mode) == (M.MAV_AUTOPILOT_ARDUPILOTMEGA, 10, 0)
    b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    # GUIDED takes setpoints only in GUIDED: this one is ignored
    b.gcs.send(_velocity_setpoint(2.0, 0.0))
    b.steps(2)
    assert v.offboard.setpoint is None
    assert b.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, 15) == M.MAV_RESULT_ACCEPTED
    assert b.expect("HEARTBEAT", where=lambda m: m.custom_mode == 15)
    b.gcs.send(_velocity_setpoint(2.0, 0.0))
    b.run(2.0)
    assert v.model.ground_velocity[0] == pytest.approx(2.0, abs=0.01)
    b.run(3.0)  # velocity commands expire after SIM_GUID_VEL_T = 3 s: stop and hold
    stop = v.model.position.copy()
    b.run(10.0)
    assert np.hypot(*(v.model.position[:2] - stop[:2])) < 3.0
    assert v.mode.name == "GUIDED"  # ArduPilot stays in GUIDED (no PX4-style HOLD switch)


def test_ardupilot_item_zero_is_home(bench_factory):
    b = bench_factory(autopilot="ardupilot", vehicle="boat")
    v = b.vehicle
    frame = GeoFrame()
    items = [item(0, xy=(0.0, 0.0))] + [item(i, xy=(0.1 + 0.05 * i, 0.1)) for i in (1, 2)]
    assert b.upload(items) == M.MAV_MISSION_ACCEPTED
    b.gcs.send(M.MAVLink_mission_request_int_message(1, 1, 0, 0))
    home = b.expect("MISSION_ITEM_INT")
    lat, lon = frame.domain_to_geodetic(0.1, 0.1)
    assert (home.x, home.y) == (round(float(lat) * 1e7), round(float(lon) * 1e7))
    assert home.frame == M.MAV_FRAME_GLOBAL
    assert v.runner.current == 1  # execution starts after home
    b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert b.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    assert v.mode.custom_mode == 10  # AUTO
    reached = b.expect("MISSION_ITEM_REACHED", max_steps=5000)
    assert reached.seq == 1


def _velocity_setpoint(vn: float, ve: float):
    return M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 3527, 0, 0, 0, vn, ve, 0, 0, 0, 0, 0, 0
    )


def test_mission_start_is_idempotent_and_missions_progress(bench):
    v = bench.vehicle
    items = [item(i, xy=(0.1 + 0.03 * (i + 1), 0.1), params=(2.0, 1.0, 0, 0)) for i in range(3)]
    assert bench.upload(items) == M.MAV_MISSION_ACCEPTED
    assert bench.command(M.MAV_CMD_MISSION_START) == M.MAV_RESULT_ACCEPTED
    bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert bench.expect("MISSION_ITEM_REACHED", max_steps=5000).seq == 0
    bench.run(3.0)
    assert v.runner.current == 1
    assert bench.command(M.MAV_CMD_MISSION_START) == M.MAV_RESULT_ACCEPTED  # a retry
    assert v.runner.current == 1  # not restarted
    seqs = [bench.expect("MISSION_ITEM_REACHED", max_steps=5000).seq for _ in range(2)]
    assert seqs == [1, 2]
    cur = bench.expect("MISSION_CURRENT", where=lambda m: m.mission_state == 5)
    assert (cur.seq, cur.total) == (2, 3)
    assert v.position_domain == pytest.approx((0.19, 0.1), abs=0.011)


def test_a_gridded_flow_with_an_origin_sets_the_geo_frame():
    x, y, t = np.linspace(0, 500, 6), np.linspace(0, 400, 5), np.linspace(0, 3600, 3)
    u = np.full((3, 5, 6), 0.2)
    flow = GriddedFlow(x, y, t, u, 0 * u, origin=(43.1, 5.9), units="m")
    frame = resolve_frame(flow, None)
    assert (frame.lat, frame.lon, frame.length_scale, frame.time_scale) == (43.1, 5.9, 1, 1)
    assert resolve_frame(DoubleGyre(), None) == GeoFrame()
    given = GeoFrame(lat=1.0)
    assert resolve_frame(flow, given) is given
