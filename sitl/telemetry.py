"""Telemetry: message streams at settable rates, and the messages built from a state snapshot.

Rates are in simulation time and can be changed with SET_MESSAGE_INTERVAL (interval in
microseconds; 0 restores the default, -1 stops the stream) and read with
GET_MESSAGE_INTERVAL. A stream cannot run faster than the physics step. Streams that fall
due in the same step are built from the same snapshot, so e.g. WIND_COV and
LOCAL_POSITION_NED of equal rates carry the same time stamp.

The flow sensor is WIND_COV (no MAVLink message carries water current): ``wind_x`` north and
``wind_y`` east flow in m/s at the vehicle's position, with Gaussian noise of standard
deviation ``SIM_FLOW_NOISE``; ``wind_z`` 0 (the flow is 2-D); ``var_horiz`` and
``horiz_accuracy`` both carry that 1-STD noise level in m/s (the message's fields are 1-STD
despite their names; its variance is their square); ``var_vert`` and ``vert_accuracy`` 0;
``wind_alt`` the vehicle's altitude (AMSL); ``time_usec`` the simulation time in microseconds.

Health in SYS_STATUS: GPS unhealthy without a 3D fix; battery (MAV_SYS_STATUS_SENSOR_BATTERY)
unhealthy at CRITICAL charge or worse, with ``voltage_battery``, ``current_battery`` and
``battery_remaining`` filled in; the geofence present once a fence is stored, enabled unless
DO_FENCE_ENABLE turned it off, and healthy unless breached (MAVProxy says "fence breach"
when that bit clears). BATTERY_STATUS carries the pack (4 cells, energy and charge used,
time remaining, charge state); FENCE_STATUS the breach count, time and state, sent only
while a fence is stored.

The flow clock (:mod:`dcs_gcs.flow.clock`): the NAMED_VALUE_FLOAT stream is the pair
``FLOW_T`` (flow time) and ``FLOW_RATE`` (flow-time units per vehicle second, 0 while the
clock is held), followed by NAMED_VALUE_INT ``FLOW_EPOCH`` (UTC of flow time 0, Unix
seconds) when the vehicle knows it; SYSTEM_TIME carries the vehicle's UTC.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.flow.clock import FLOW_EPOCH, FLOW_RATE, FLOW_TIME
from sitl.battery import CELLS, BatteryReading

M = mavlink

#: Default stream rates in Hz (simulation time).
DEFAULT_RATES: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_WIND_COV: 10.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_FENCE_STATUS: 1.0,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 1.0,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 0.0,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: 0.0,
}

#: Onboard sensors reported present, enabled and healthy in SYS_STATUS.
SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_PREARM_CHECK
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
)

#: AUTOPILOT_VERSION capabilities.
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)


class Streams:
    """Which messages are due when (simulation seconds)."""

    def __init__(self, rates: dict[int, float] | None = None):
        self.defaults = {k: _interval(v) for k, v in (rates or DEFAULT_RATES).items()}
        self.intervals: dict[int, float | None] = dict(self.defaults)
        self._next: dict[int, float] = {k: 0.0 for k in self.intervals}

    def available(self, msg_id: int) -> bool:
        return msg_id in self.defaults

    def set_interval(self, msg_id: int, interval_us: float, now: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics; False if the message cannot be streamed."""
        if msg_id not in self.defaults:
            return False
        if interval_us == 0:
            self.intervals[msg_id] = self.defaults[msg_id]
        elif interval_us < 0:
            self.intervals[msg_id] = None
        else:
            self.intervals[msg_id] = interval_us * 1e-6
        self._next[msg_id] = now
        return True

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL value: microseconds, -1 stopped, 0 not available."""
        if msg_id not in self.defaults:
            return 0
        interval = self.intervals[msg_id]
        return -1 if interval is None else round(interval * 1e6)

    def due(self, now: float) -> list[int]:
        """The messages to send at ``now``, in id order; schedules their next time."""
        out = []
        for msg_id, interval in self.intervals.items():
            if interval is None or now < self._next[msg_id] - 1e-9:
                continue
            out.append(msg_id)
            nxt = self._next[msg_id] + interval
            self._next[msg_id] = nxt if nxt > now else now + interval
        return sorted(out)


def _interval(rate_hz: float) -> float | None:
    return 1.0 / rate_hz if rate_hz > 0 else None


@dataclass(frozen=True)
class FenceState:
    """Breach bookkeeping: ``breached`` now, ``count`` breaches since boot, ``time_ms``
    (time_boot_ms) of the last one began."""

    breached: bool = False
    count: int = 0
    time_ms: int = 0

    def breach(self, time_ms: int) -> FenceState:
        return FenceState(True, self.count + 1, time_ms)

    def cleared(self) -> FenceState:
        return FenceState(False, self.count, self.time_ms)


_NO_BATTERY = BatteryReading(1.0, 16.8, 0.0, 0.0, 0.0, 0.0, None, 1)


@dataclass(frozen=True)
class Snapshot:
    """The vehicle's state at one instant, in the units telemetry needs."""

    time_usec: int
    position: np.ndarray  #: NED metres about the local origin
    velocity: np.ndarray  #: ground velocity NED m/s
    yaw: float
    yaw_rate: float
    lat: float
    lon: float
    alt: float  #: AMSL metres
    relative_alt: float  #: metres above home
    home_lat: float
    home_lon: float
    home_alt: float
    home_position: np.ndarray
    origin: tuple[float, float, float]  #: lat, lon, alt of the local origin
    time_unix_usec: int  #: simulated UTC: wall clock at start plus simulation time
    sysid: int
    mav_type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    armed: bool
    landed_state: int
    mission_seq: int
    mission_total: int
    mission_state: int
    flow: tuple[float, float]  #: measured flow NED (north, east) m/s, noise included
    flow_sigma: float
    load: float  #: fraction of wall time the loop is busy
    battery: BatteryReading = _NO_BATTERY
    gps_fix: int = M.GPS_FIX_TYPE_3D_FIX
    gps_sats: int = 12
    fence_present: bool = False
    fence_enabled: bool = True
    fence: FenceState = FenceState()
    flow_time: float = 0.0  #: the flow clock's time now
    flow_rate: float = 0.0  #: flow-time units per second (0: held)
    flow_epoch: float | None = None  #: UTC (Unix seconds) of flow time 0

    @property
    def time_boot_ms(self) -> int:
        return self.time_usec // 1000


def build(msg_id: int, s: Snapshot):
    """The telemetry message ``msg_id`` for snapshot ``s`` (KeyError if not a stream; None
    if the vehicle has nothing to say, e.g. FENCE_STATUS without a fence; a tuple of
    messages for the flow clock's NAMED_VALUE_FLOAT stream)."""
    return _BUILDERS[msg_id](s)


def _heartbeat(s: Snapshot):
    status = M.MAV_STATE_ACTIVE if s.armed else M.MAV_STATE_STANDBY
    return M.MAVLink_heartbeat_message(
        s.mav_type, s.autopilot, s.base_mode, s.custom_mode, status, 3
    )


def _sys_status(s: Snapshot):
    load = min(1000, round(s.load * 1000))
    fence = M.MAV_SYS_STATUS_GEOFENCE
    present = enabled = SENSORS
    health = SENSORS | fence  # no fence, or one not breached, is a healthy one
    if s.fence_present:
        present |= fence
        if s.fence_enabled:
            enabled |= fence
    if s.fence.breached:
        health &= ~fence
    if s.gps_fix < M.GPS_FIX_TYPE_3D_FIX:
        health &= ~M.MAV_SYS_STATUS_SENSOR_GPS
    b = s.battery
    if b.charge_state >= M.MAV_BATTERY_CHARGE_STATE_CRITICAL:
        health &= ~M.MAV_SYS_STATUS_SENSOR_BATTERY
    return M.MAVLink_sys_status_message(
        present, enabled, health, load, round(b.voltage * 1000),
        min(round(b.current * 100), 32767), round(b.remaining * 100), 0, 0, 0, 0, 0, 0,
    )  # fmt: skip


def _battery_status(s: Snapshot):
    b = s.battery
    cell = min(round(b.voltage / CELLS * 1000), 65534)
    left = 0 if b.time_remaining is None else min(round(b.time_remaining), 2**31 - 1)
    return M.MAVLink_battery_status_message(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767,
        [cell] * CELLS + [65535] * (10 - CELLS), min(round(b.current * 100), 32767),
        round(b.consumed_mah), round(b.consumed_wh * 36), round(b.remaining * 100), left,
        b.charge_state, [0] * 4, 0, 0,
    )  # fmt: skip


def _fence_status(s: Snapshot):
    if not s.fence_present:
        return None
    f = s.fence
    kind = M.FENCE_BREACH_BOUNDARY if f.breached else M.FENCE_BREACH_NONE
    return M.MAVLink_fence_status_message(
        int(f.breached), min(f.count, 65535), kind, f.time_ms, M.FENCE_MITIGATE_NONE
    )


def _system_time(s: Snapshot):
    return M.MAVLink_system_time_message(s.time_unix_usec, s.time_boot_ms)


def _extended_sys_state(s: Snapshot):
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, s.landed_state)


def _home_position(s: Snapshot):
    h = s.home_position
    return M.MAVLink_home_position_message(
        round(s.home_lat * 1e7), round(s.home_lon * 1e7), round(s.home_alt * 1000),
        float(h[0]), float(h[1]), float(h[2]), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, s.time_usec,
    )  # fmt: skip


def _gps_global_origin(s: Snapshot):
    lat, lon, alt = s.origin
    return M.MAVLink_gps_global_origin_message(
        round(lat * 1e7), round(lon * 1e7), round(alt * 1000), s.time_usec
    )


def _mission_current(s: Snapshot):
    return M.MAVLink_mission_current_message(s.mission_seq, s.mission_total, s.mission_state, 0)


def _gps_raw_int(s: Snapshot):
    v = s.velocity
    speed = math.hypot(v[0], v[1])
    cog = round(math.degrees(math.atan2(v[1], v[0])) % 360 * 100) if speed > 0.05 else 65535
    fixed = s.gps_fix >= M.GPS_FIX_TYPE_2D_FIX
    eph, epv = (80, 120) if fixed else (65535, 65535)  # HDOP, VDOP * 100
    h_acc, v_acc = (300, 500) if fixed else (0, 0)  # mm; 0: unknown
    return M.MAVLink_gps_raw_int_message(
        s.time_usec, s.gps_fix, round(s.lat * 1e7), round(s.lon * 1e7),
        round(s.alt * 1000), eph, epv, round(speed * 100), cog, s.gps_sats,
        round(s.alt * 1000), h_acc, v_acc, 100, 0, 0,
    )  # fmt: skip


def _global_position_int(s: Snapshot):
    v = s.velocity
    hdg = round(math.degrees(s.yaw) % 360 * 100) % 36000
    return M.MAVLink_global_position_int_message(
        s.time_boot_ms, round(s.lat * 1e7), round(s.lon * 1e7), round(s.alt * 1000),
        round(s.relative_alt * 1000), round(v[0] * 100), round(v[1] * 100), round(v[2] * 100),
        hdg,
    )  # fmt: skip


def _local_position_ned(s: Snapshot):
    p, v = s.position, s.velocity
    return M.MAVLink_local_position_ned_message(
        s.time_boot_ms, float(p[0]), float(p[1]), float(p[2]), float(v[0]), float(v[1]), float(v[2])
    )


def _attitude(s: Snapshot):
    return M.MAVLink_attitude_message(s.time_boot_ms, 0.0, 0.0, s.yaw, 0.0, 0.0, s.yaw_rate)


def _wind_cov(s: Snapshot):
    n, e = s.flow
    return M.MAVLink_wind_cov_message(
        s.time_usec, n, e, 0.0, s.flow_sigma, 0.0, s.alt, s.flow_sigma, 0.0
    )


def _flow_clock(s: Snapshot) -> tuple:
    out = (
        M.MAVLink_named_value_float_message(s.time_boot_ms, FLOW_TIME.encode(), s.flow_time),
        M.MAVLink_named_value_float_message(s.time_boot_ms, FLOW_RATE.encode(), s.flow_rate),
    )
    if s.flow_epoch is not None and abs(s.flow_epoch) < 2**31:
        epoch = M.MAVLink_named_value_int_message(
            s.time_boot_ms, FLOW_EPOCH.encode(), round(s.flow_epoch)
        )
        out += (epoch,)
    return out


def _autopilot_version(s: Snapshot):
    version = (1 << 24) | (15 << 16) | (0 << 8) | 255  # 1.15.0 release, PX4-style packing
    return M.MAVLink_autopilot_version_message(
        CAPABILITIES, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
        0x5D5C_0000_0000 | s.sysid, [0] * 18,
    )  # fmt: skip


_BUILDERS = {
    M.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: _system_time,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: _extended_sys_state,
    M.MAVLINK_MSG_ID_HOME_POSITION: _home_position,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: _gps_global_origin,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: _mission_current,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: _gps_raw_int,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position_int,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position_ned,
    M.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    M.MAVLINK_MSG_ID_WIND_COV: _wind_cov,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: _battery_status,
    M.MAVLINK_MSG_ID_FENCE_STATUS: _fence_status,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: _flow_clock,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: _autopilot_version,
}
