"""Offboard setpoints: type_mask handling, frames, and PX4's stream rules on the wire."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.geo import GeoFrame
from sitl.offboard import (
    POSITION_ONLY,
    POSITION_VELOCITY,
    VELOCITY_ONLY,
    SetpointError,
    from_global_int,
    from_local_ned,
)

M = mavlink
CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
HERE = np.array([10.0, 20.0, -3.0])


def _local(mask, frame=M.MAV_FRAME_LOCAL_NED, pos=(1.0, 2.0, -4.0), vel=(0.5, -0.5, 0.1), yaw=0.3):
    return M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, *pos, *vel, 0, 0, 0, yaw, 0
    )


def test_type_mask_position_velocity_and_feed_forward():
    pos = from_local_ned(_local(POSITION_ONLY), HERE, 0.0)
    assert pos.velocity is None and pos.position == pytest.approx([1.0, 2.0, -4.0])
    vel = from_local_ned(_local(VELOCITY_ONLY), HERE, 0.0)
    assert vel.position is None and vel.velocity == pytest.approx([0.5, -0.5, 0.1])
    both = from_local_ned(_local(POSITION_VELOCITY), HERE, 0.0)
    assert both.position is not None and both.velocity is not None
    assert both.yaw is None  # 3576 / 3527 / 3520 ignore yaw and yaw rate
    with_yaw = from_local_ned(_local(POSITION_ONLY & ~1024), HERE, 0.0)
    assert with_yaw.yaw == pytest.approx(0.3)
    no_z = from_local_ned(_local(POSITION_ONLY | 4), HERE, 0.0)
    assert math.isnan(no_z.position[2])


@pytest.mark.parametrize(
    ("mask", "match"),
    [
        (0b110111111110, "together"),  # x used, y ignored
        (0b110000111111, "acceleration"),  # acceleration only
        (0b110111111111, "neither"),
        (POSITION_ONLY & ~512 | 512, "force"),
    ],
)
def test_unusable_type_masks_are_refused(mask, match):
    with pytest.raises(SetpointError, match=match):
        from_local_ned(_local(mask), HERE, 0.0)


def test_offset_and_body_frames():
    offset = from_local_ned(_local(POSITION_ONLY, M.MAV_FRAME_LOCAL_OFFSET_NED), HERE, 0.0)
    assert offset.position == pytest.approx([11.0, 22.0, -7.0])
    body = from_local_ned(_local(VELOCITY_ONLY, M.MAV_FRAME_BODY_NED), HERE, math.pi / 2)
    assert body.velocity[:2] == pytest.approx([0.5, 0.5])  # forward 0.5 -> east when yaw 90
    fwd = from_local_ned(_local(POSITION_ONLY, M.MAV_FRAME_BODY_OFFSET_NED), HERE, math.pi)
    assert fwd.position[:2] == pytest.approx([9.0, 18.0])
    with pytest.raises(SetpointError, match="coordinate_frame"):
        from_local_ned(_local(POSITION_ONLY, M.MAV_FRAME_GLOBAL), HERE, 0.0)
    with pytest.raises(SetpointError, match="NaN"):
        from_local_ned(_local(POSITION_ONLY, pos=(math.nan, 0, 0)), HERE, 0.0)


def test_global_int_setpoint_converts_through_the_geo_frame():
    frame = GeoFrame()
    lat, lon = frame.domain_to_geodetic(0.3, 0.2)
    msg = M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY,
        round(float(lat) * 1e7), round(float(lon) * 1e7), 5.0, 0, 0, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip
    sp = from_global_int(msg, frame, home_alt=0.0)
    assert sp.position == pytest.approx([20.0, 30.0, -5.0], abs=0.02)


def _stream(b, vn, ve, n=1):
    for _ in range(n):
        b.gcs.send(_local(VELOCITY_ONLY, pos=(0, 0, 0), vel=(vn, ve, 0), yaw=0.0))
        b.steps(1)


def test_px4_offboard_needs_a_stream_and_falls_back_to_hold(bench):
    v = bench.vehicle
    assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, 6) == M.MAV_RESULT_DENIED
    texts = [t.text for t in bench.gcs.take("STATUSTEXT")]
    assert any("Offboard denied" in t for t in texts)
    _stream(bench, 0.0, 1.5, n=5)  # setpoints before the switch are accepted
    assert bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, 6) == M.MAV_RESULT_ACCEPTED
    _stream(bench, 0.0, 1.5, n=150)  # 3 s at 50 Hz
    assert v.model.ground_velocity[:2] == pytest.approx([0.0, 1.5], abs=0.01)
    bench.gcs.clear()
    bench.steps(round(0.95 / v.clock.dt))
    assert v.mode.name == "OFFBOARD"  # still within the 1 s loss timeout (PX4's default)
    bench.steps(round(0.1 / v.clock.dt))
    assert v.mode.name == "HOLD"
    texts = [t.text for t in bench.gcs.take("STATUSTEXT")]
    assert "Offboard signal lost, switching to Hold" in texts
    bench.expect("HEARTBEAT", where=lambda m: m.custom_mode == 0x03040000)  # HOLD (Loiter)


def test_loss_timeout_is_a_parameter(bench_factory):
    b = bench_factory(params={"SIM_OFF_LOSS_T": 2.0})
    b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    _stream(b, 1.0, 0.0, n=3)
    assert b.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, 6) == 0
    b.run(1.5)
    assert b.vehicle.mode.name == "OFFBOARD"
    b.run(1.0)
    assert b.vehicle.mode.name == "HOLD"


def test_position_setpoint_with_feed_forward(bench):
    v = bench.vehicle
    bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    target = (25.0, 40.0, 0.0)
    mask = POSITION_VELOCITY & ~1024  # position, velocity feed-forward and yaw
    for _ in range(3):
        bench.gcs.send(_local(mask, pos=target, vel=(0, 0, 0), yaw=0.5))
        bench.steps(1)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, 6) == 0
    for i in range(40 * 50):  # a target moving north at 0.2 m/s, fed forward
        moving = (target[0] + 0.2 * i * v.clock.dt, target[1], 0.0)
        bench.gcs.send(_local(mask, pos=moving, vel=(0.2, 0, 0), yaw=0.5))
        bench.steps(1)
    assert v.model.position[:2] == pytest.approx(moving[:2], abs=0.05)
    assert v.model.ground_velocity[:2] == pytest.approx([0.2, 0.0], abs=0.01)
    assert v.model.yaw == pytest.approx(0.5, abs=1e-6)


def test_unusable_setpoints_are_reported_once(bench):
    for _ in range(3):
        bench.gcs.send(_local(0b110000111111))
        bench.steps(1)
    texts = [t.text for t in bench.gcs.take("STATUSTEXT")]
    assert len([t for t in texts if "acceleration" in t]) == 1
    assert bench.vehicle.offboard.setpoint is None


def test_global_int_setpoints_drive_the_vehicle_in_offboard(bench):
    v, frame = bench.vehicle, GeoFrame()
    lat, lon = frame.domain_to_geodetic(0.3, 0.2)
    msg = M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, M.MAV_FRAME_GLOBAL_INT, POSITION_ONLY,
        round(float(lat) * 1e7), round(float(lon) * 1e7), 0.0, 0, 0, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip
    bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    bench.gcs.send(msg)
    bench.steps(1)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, 6) == M.MAV_RESULT_ACCEPTED
    for _ in range(30 * 10):  # 30 s, setpoints at 10 Hz
        bench.gcs.send(msg)
        bench.steps(5)
    assert v.mode.name == "OFFBOARD"
    assert v.position_domain == pytest.approx((0.3, 0.2), abs=1e-3)
