"""The vehicle's safety behaviour on the wire (lockstep, real UDP): geofence, RTL checks,
battery, GPS, ground-station link loss."""

import pytest
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.geo import GeoFrame
from sitl.mission_server import Item
from tests.sitl.helpers import item

M = mavlink
FENCE = M.MAV_MISSION_TYPE_FENCE
INCLUSION = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
EXCLUSION = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
PX4_HOLD, PX4_MISSION, PX4_RTL = 0x03040000, 0x04040000, 0x05040000
GEOFENCE = M.MAV_SYS_STATUS_GEOFENCE
#: The double gyre's domain and a keep-out box between the start (0.1, 0.1) and (0.9, 0.1).
DOMAIN = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (0.0, 1.0)]
BOX = [(0.4, 0.0), (0.6, 0.0), (0.6, 0.3), (0.4, 0.3)]


def fence_items(*polygons: tuple[int, list[tuple[float, float]]]) -> list[Item]:
    """Fence items for ``(command, [(x, y), ...])`` polygons in domain units."""
    frame, out = GeoFrame(), []
    for command, corners in polygons:
        for x, y in corners:
            lat, lon = frame.domain_to_geodetic(x, y)
            out.append(
                Item(
                    len(out), M.MAV_FRAME_GLOBAL_INT, command, 0, 1, float(len(corners)), 0.0,
                    0.0, 0.0, round(float(lat) * 1e7), round(float(lon) * 1e7), 0.0, FENCE,
                )
            )  # fmt: skip
    return out


def modes(bench, steps: int) -> set[int]:
    """custom_mode values of the heartbeats seen over ``steps`` steps."""
    seen = set()
    for _ in range(steps):
        bench.vehicle.step()
        bench.gcs.poll()
        seen |= {hb.custom_mode for hb in bench.gcs.take("HEARTBEAT")}
    return seen


def texts(bench) -> list[str]:
    return [t.text for t in bench.gcs.take("STATUSTEXT")]


def fresh(bench, kind: str, where=None):
    """The next ``kind`` message sent from now on."""
    bench.gcs.clear()
    return bench.expect(kind, where=where)


def set_param(bench, name: str, value: float) -> None:
    bench.gcs.send(M.MAVLink_param_set_message(1, 1, name.encode(), value, 9))
    got = bench.expect("PARAM_VALUE", where=lambda m: m.param_id == name)
    assert got.param_value == pytest.approx(value)


def fly_mission_through_the_box(bench) -> None:
    """Upload a fence with the box and a mission straight through it; arm and start."""
    fence = fence_items((INCLUSION, DOMAIN), (EXCLUSION, BOX))
    assert bench.upload(fence, FENCE) == M.MAV_MISSION_ACCEPTED
    mission = [item(0, xy=(0.1, 0.1)), item(1, xy=(0.9, 0.1))]
    assert bench.upload(mission) == M.MAV_MISSION_ACCEPTED
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert bench.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED


def in_box(bench) -> bool:
    x, y = bench.vehicle.position_domain
    return 0.4 < x < 0.6 and y < 0.3


# --------------------------------------------------------------------------- geofence
def test_no_fence_is_healthy_and_sends_no_fence_status(bench):
    status = bench.expect("SYS_STATUS")
    assert not status.onboard_control_sensors_present & GEOFENCE
    assert status.onboard_control_sensors_health & GEOFENCE  # MAVProxy: no "fence breach"
    bench.none("FENCE_STATUS", 100)


def test_a_mission_through_an_exclusion_breaches_and_holds_outside_it(bench):
    fly_mission_through_the_box(bench)
    status = fresh(bench, "SYS_STATUS")
    assert status.onboard_control_sensors_present & GEOFENCE
    assert status.onboard_control_sensors_enabled & GEOFENCE
    assert status.onboard_control_sensors_health & GEOFENCE
    for i in range(40 * 50):  # up to 40 s: 30 m to the box at 3 m/s
        bench.vehicle.step()
        if i % 10 == 0:
            bench.gcs.poll()
        if bench.vehicle.fence_state.breached:
            break
    assert bench.vehicle.fence_state.breached, "the vehicle never reached the box"
    assert "Geofence breach: exclusion items 4-7: Hold" in texts(bench)
    assert bench.vehicle.mode.name == "HOLD"
    fence = bench.expect("FENCE_STATUS", where=lambda m: m.breach_status == 1)
    assert fence.breach_count == 1 and fence.breach_type == M.FENCE_BREACH_BOUNDARY
    status = fresh(bench, "SYS_STATUS")
    assert not status.onboard_control_sensors_health & GEOFENCE
    bench.run(20.0)  # it goes back to the last point outside the box and stays there
    assert not in_box(bench) and not bench.vehicle.fence_state.breached
    assert bench.vehicle.mode.name == "HOLD"
    assert fresh(bench, "FENCE_STATUS").breach_status == 0


def test_fence_action_rtl_returns_home_when_the_way_is_clear(bench_factory):
    b = bench_factory(params={"SIM_FENCE_ACT": 3})
    fly_mission_through_the_box(b)
    assert PX4_RTL in modes(b, 40 * 50)
    assert b.vehicle.fence_state.count == 1


def test_fence_action_warn_only_reports(bench_factory):
    b = bench_factory(params={"SIM_FENCE_ACT": 1})
    fly_mission_through_the_box(b)
    entered, said = False, []
    for i in range(40 * 50):
        b.vehicle.step()
        entered = entered or in_box(b)
        if i % 10 == 0:
            said += texts(b)
    assert entered and b.vehicle.mode.name == "MISSION"
    assert any(t.startswith("Geofence breach") for t in said), said


def test_fence_disabled_by_command_is_not_enforced(bench):
    assert bench.command(M.MAV_CMD_DO_FENCE_ENABLE, 0) == M.MAV_RESULT_ACCEPTED
    fly_mission_through_the_box(bench)
    status = fresh(bench, "SYS_STATUS")
    assert status.onboard_control_sensors_present & GEOFENCE
    assert not status.onboard_control_sensors_enabled & GEOFENCE
    bench.run(40.0)
    assert bench.vehicle.mode.name == "MISSION" and bench.vehicle.fence_state.count == 0


def home_beyond_the_box(bench) -> None:
    """Fence with the box; home set to (0.1, 0.1) while the vehicle is at (0.8, 0.1)."""
    fence = fence_items((INCLUSION, DOMAIN), (EXCLUSION, BOX))
    assert bench.upload(fence, FENCE) == M.MAV_MISSION_ACCEPTED
    lat, lon = GeoFrame().domain_to_geodetic(0.1, 0.1)
    assert bench.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, lon, 0.0) == 0


def test_rtl_is_denied_when_the_way_home_crosses_an_exclusion(bench_factory):
    b = bench_factory(start=(0.8, 0.1))
    home_beyond_the_box(b)
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    b.gcs.clear()
    assert b.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_DENIED
    assert "RTL denied: exclusion items 4-7 in the way" in texts(b)
    assert b.vehicle.mode.name == "HOLD"
    b.gcs.send(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_RTL))
    b.run(0.5)
    assert b.vehicle.mode.name == "HOLD"  # the mode switch is refused the same way
    assert b.command(M.MAV_CMD_DO_FENCE_ENABLE, 0) == M.MAV_RESULT_ACCEPTED
    assert b.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED


def test_a_failsafe_rtl_across_an_exclusion_holds_instead(bench_factory):
    b = bench_factory(start=(0.8, 0.1), params={"SIM_DLL_T": 2.0, "SIM_DLL_ACT": 3})
    home_beyond_the_box(b)
    b.gcs.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    b.gcs.clear()
    b.run(3.0)
    said = texts(b)
    assert "RTL blocked: exclusion items 4-7 in the way" in said
    assert "GCS link lost: Hold" in said
    assert b.vehicle.mode.name == "HOLD"


# --------------------------------------------------------------------------- link loss
def test_lost_ground_station_link_triggers_rtl_and_regained_is_reported(bench_factory):
    b = bench_factory(params={"SIM_DLL_T": 2.0})
    b.gcs.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert PX4_RTL not in modes(b, 50)  # 1 s of silence: not yet
    seen = modes(b, 2 * 50)
    assert PX4_RTL in seen and b.vehicle.mode.name == "RTL"
    assert "GCS link lost: RTL" in texts(b)
    b.gcs.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    b.run(0.2)
    assert "GCS link regained" in texts(b)
    assert b.vehicle.mode.name == "RTL"  # not switched back


def test_no_link_loss_failsafe_before_a_ground_station_is_heard_or_when_disarmed(bench_factory):
    b = bench_factory(params={"SIM_DLL_T": 1.0})
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert modes(b, 3 * 50) <= {PX4_HOLD}  # the bench's GCS sends no heartbeat
    b = bench_factory(params={"SIM_DLL_T": 1.0})
    b.gcs.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    assert modes(b, 3 * 50) <= {PX4_HOLD}


def test_link_loss_action_hold(bench_factory):
    b = bench_factory(params={"SIM_DLL_T": 1.0, "SIM_DLL_ACT": 2})
    mission = [item(0, xy=(0.1, 0.1)), item(1, xy=(1.5, 0.5))]
    assert b.upload(mission) == M.MAV_MISSION_ACCEPTED
    b.gcs.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert b.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    assert PX4_HOLD in modes(b, 2 * 50)


# --------------------------------------------------------------------------- battery
def test_battery_in_sys_status_and_battery_status(bench):
    status = bench.expect("SYS_STATUS")
    assert status.battery_remaining == 100 and status.voltage_battery == 16800
    assert status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_BATTERY
    battery = bench.expect("BATTERY_STATUS")
    assert battery.voltages[:4] == [4200] * 4 and battery.voltages[4] == 65535
    assert battery.charge_state == M.MAV_BATTERY_CHARGE_STATE_OK
    assert battery.current_battery == round(5.0 / 16.8 * 100)  # the 5 W electronics


def test_battery_draw_grows_with_speed_through_the_water(bench_factory):
    used = {}
    for speed in (2.0, 4.0):
        b = bench_factory(params={"SIM_CRUISE_SPD": speed, "SIM_MAX_SPD": 10.0})
        mission = [item(0, xy=(0.1, 0.1)), item(1, xy=(1.9, 0.9))]
        assert b.upload(mission) == M.MAV_MISSION_ACCEPTED
        assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert b.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
        b.run(20.0)
        used[speed] = b.vehicle.battery.consumed_wh
    # drag power ~ speed^3 through the water (the flow adds or takes some): far more than 2x
    assert used[4.0] > 3 * used[2.0]


def test_a_battery_that_runs_low_triggers_rtl(bench_factory):
    # 1 Wh at 20 %: 1.6 s at cruise (113 W) before the 15 % threshold, then 4.8 s left
    b = bench_factory(params={"SIM_BAT_CAP": 1.0, "SIM_BAT_START": 0.2})
    mission = [item(0, xy=(0.1, 0.1)), item(1, xy=(1.9, 0.9))]
    assert b.upload(mission) == M.MAV_MISSION_ACCEPTED
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert b.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    assert PX4_MISSION in modes(b, 50)
    assert PX4_RTL in modes(b, 30 * 50)
    said = texts(b)
    assert any(t.startswith("Low battery: 15% left: RTL") for t in said), said
    battery = fresh(b, "BATTERY_STATUS")
    assert battery.charge_state >= M.MAV_BATTERY_CHARGE_STATE_LOW
    assert 1 <= battery.time_remaining < 60  # from the power of the last 10 s


def test_an_empty_battery_gives_no_thrust_and_critical_refuses_arming(bench_factory):
    b = bench_factory(params={"SIM_BAT_CAP": 0.01, "SIM_BAT_START": 0.05, "SIM_BAT_ACT": 0})
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_DENIED
    assert any("Arming denied: battery critical" in t for t in texts(b))
    b = bench_factory(params={"SIM_BAT_CAP": 0.01, "SIM_BAT_START": 0.5, "SIM_BAT_ACT": 0})
    mission = [item(0, xy=(0.1, 0.1)), item(1, xy=(1.9, 0.9))]
    assert b.upload(mission) == M.MAV_MISSION_ACCEPTED
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert b.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    b.run(30.0)
    assert b.vehicle.battery.empty and "Battery empty: no thrust" in texts(b)
    b.run(1.0)
    assert max(abs(v) for v in b.vehicle.model.own_velocity) < 1e-9


# --------------------------------------------------------------------------- GPS
def test_gps_fix_is_reported_and_needed_to_arm(bench_factory):
    b = bench_factory()
    gps = b.expect("GPS_RAW_INT")
    assert (gps.fix_type, gps.satellites_visible) == (M.GPS_FIX_TYPE_3D_FIX, 12)
    b = bench_factory(params={"SIM_GPS_FIX": 1, "SIM_GPS_SATS": 3})
    gps = b.expect("GPS_RAW_INT")
    assert (gps.fix_type, gps.satellites_visible, gps.eph) == (1, 3, 65535)
    assert not fresh(b, "SYS_STATUS").onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_DENIED
    assert "Arming denied: no 3D GPS fix" in texts(b)
    set_param(b, "SIM_GPS_FIX", 3)
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED


def test_failsafe_actions_must_be_whole_numbers(bench):
    bench.gcs.send(M.MAVLink_param_set_message(1, 1, b"SIM_FENCE_ACT", 2.5, 9))
    got = bench.expect("PARAM_VALUE", where=lambda m: m.param_id == "SIM_FENCE_ACT")
    assert got.param_value == 2.0
