"""External setpoints: SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT and the offboard rules.

``type_mask`` bits are *ignore* flags (bit 0 x, 1 y, 2 z, 3 vx, 4 vy, 5 vz, 6-8 acceleration,
9 force, 10 yaw, 11 yaw rate). Used fields select the control: position (e.g. 3576),
velocity (3527), or position with velocity feed-forward (3520). Acceleration and force
setpoints are refused and acceleration alongside position or velocity is ignored (the vehicle
is kinematic); the yaw rate is not followed. With z / vz
ignored the altitude is left alone. Local frames: LOCAL_NED (position about the local origin),
LOCAL_OFFSET_NED (position relative to the vehicle), BODY_NED (velocity along the vehicle's
heading), BODY_OFFSET_NED and BODY_FRD (both relative to the vehicle and its heading).

PX4 rules (:class:`OffboardInput`): setpoints are taken in any mode; OFFBOARD can be entered
only while they arrive (the last within the loss timeout); if they stop for longer than the
timeout in OFFBOARD the vehicle switches to HOLD. ArduPilot GUIDED takes setpoints only in
GUIDED; a velocity setpoint expires after its timeout (3 s) and the vehicle stops and holds.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.geo import GeoFrame
from sitl.mission_server import AMSL_FRAMES
from sitl.model import Setpoint

IGNORE_X, IGNORE_Y, IGNORE_Z = 1, 2, 4
IGNORE_VX, IGNORE_VY, IGNORE_VZ = 8, 16, 32
IGNORE_ACCEL = 64 | 128 | 256
FORCE = 512
IGNORE_YAW, IGNORE_YAW_RATE = 1024, 2048

POSITION_ONLY = 3576  # 0b110111111000
VELOCITY_ONLY = 3527  # 0b110111000111
POSITION_VELOCITY = 3520  # 0b110111000000

_OFFSET_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_FRD,
    }
)
_BODY_FRAMES = frozenset(
    {mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED, mavlink.MAV_FRAME_BODY_FRD}
)
LOCAL_FRAMES = frozenset({mavlink.MAV_FRAME_LOCAL_NED}) | _OFFSET_FRAMES | _BODY_FRAMES
GLOBAL_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)


class SetpointError(ValueError):
    """A setpoint the vehicle cannot follow (the message says why)."""


def _parts(mask: int) -> tuple[bool, bool]:
    """(position used, velocity used), refusing partial and acceleration-only masks."""
    pos_bits = [not mask & b for b in (IGNORE_X, IGNORE_Y)]
    vel_bits = [not mask & b for b in (IGNORE_VX, IGNORE_VY)]
    if pos_bits[0] != pos_bits[1] or vel_bits[0] != vel_bits[1]:
        raise SetpointError(f"type_mask {mask}: x/y (or vx/vy) must be used together")
    use_pos, use_vel = pos_bits[0], vel_bits[0]
    accel_used = (mask & IGNORE_ACCEL) != IGNORE_ACCEL
    if mask & FORCE or (accel_used and not (use_pos or use_vel)):
        raise SetpointError(f"type_mask {mask}: acceleration/force setpoints are not supported")
    if not (use_pos or use_vel):
        raise SetpointError(f"type_mask {mask}: neither position nor velocity is used")
    return use_pos, use_vel


def _yaw(msg, mask: int) -> float | None:
    if mask & IGNORE_YAW or not math.isfinite(msg.yaw):
        return None
    return float(msg.yaw)


def _rotate(x: float, y: float, yaw: float) -> tuple[float, float]:
    """Body (forward, right) -> NED (north, east) for heading ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return x * c - y * s, x * s + y * c


def _finite(*values: float) -> None:
    if not all(math.isfinite(v) for v in values):
        raise SetpointError("setpoint has a NaN or infinite value in a used field")


def from_local_ned(msg, position: np.ndarray, yaw: float) -> Setpoint:
    """Setpoint from SET_POSITION_TARGET_LOCAL_NED, given the vehicle's position and yaw."""
    frame = int(msg.coordinate_frame)
    if frame not in LOCAL_FRAMES:
        raise SetpointError(f"coordinate_frame {frame} is not supported for local setpoints")
    mask = int(msg.type_mask)
    use_pos, use_vel = _parts(mask)
    target = None
    velocity = None
    if use_pos:
        _finite(msg.x, msg.y)
        n, e = float(msg.x), float(msg.y)
        if frame in (mavlink.MAV_FRAME_BODY_OFFSET_NED, mavlink.MAV_FRAME_BODY_FRD):
            n, e = _rotate(n, e, yaw)
        down = math.nan
        if not mask & IGNORE_Z:
            _finite(msg.z)
            down = float(msg.z)
        if frame in _OFFSET_FRAMES:
            n, e = n + float(position[0]), e + float(position[1])
            if math.isfinite(down):
                down += float(position[2])
        target = np.array([n, e, down])
    if use_vel:
        _finite(msg.vx, msg.vy)
        vn, ve = float(msg.vx), float(msg.vy)
        if frame in _BODY_FRAMES:
            vn, ve = _rotate(vn, ve, yaw)
        vd = math.nan
        if not mask & IGNORE_VZ:
            _finite(msg.vz)
            vd = float(msg.vz)
        velocity = np.array([vn, ve, vd])
    return Setpoint(position=target, velocity=velocity, yaw=_yaw(msg, mask))


def from_global_int(msg, frame: GeoFrame, home_alt: float) -> Setpoint:
    """Setpoint from SET_POSITION_TARGET_GLOBAL_INT (``home_alt`` AMSL metres)."""
    mav_frame = int(msg.coordinate_frame)
    if mav_frame not in GLOBAL_FRAMES:
        raise SetpointError(f"coordinate_frame {mav_frame} is not supported for global setpoints")
    mask = int(msg.type_mask)
    use_pos, use_vel = _parts(mask)
    target = None
    velocity = None
    if use_pos:
        lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise SetpointError(f"setpoint lat/lon ({lat}, {lon}) is not valid")
        use_z = not mask & IGNORE_Z and math.isfinite(msg.alt)
        alt = float(msg.alt) if mav_frame in AMSL_FRAMES else home_alt + float(msg.alt)
        north, east, down = frame.geodetic_to_ned(lat, lon, alt if use_z else frame.alt)
        target = np.array([float(north), float(east), float(down) if use_z else math.nan])
    if use_vel:
        _finite(msg.vx, msg.vy)
        vd = float(msg.vz) if not mask & IGNORE_VZ and math.isfinite(msg.vz) else math.nan
        velocity = np.array([float(msg.vx), float(msg.vy), vd])
    return Setpoint(position=target, velocity=velocity, yaw=_yaw(msg, mask))


class OffboardInput:
    """The latest external setpoint and when it arrived (simulation seconds)."""

    def __init__(self) -> None:
        self.setpoint: Setpoint | None = None
        self.received_at = -math.inf
        self.count = 0

    def accept(self, setpoint: Setpoint, now: float) -> None:
        self.setpoint = setpoint
        self.received_at = now
        self.count += 1

    def fresh(self, now: float, timeout: float) -> bool:
        """True if a setpoint arrived within the last ``timeout`` seconds."""
        return self.setpoint is not None and now - self.received_at <= timeout

    def clear(self) -> None:
        self.setpoint = None
        self.received_at = -math.inf
