"""Live vehicle status from a link: heartbeat, mode, armed state, position, link quality.

:class:`LinkMonitor` is fed the messages of a link one by one (:meth:`LinkMonitor.add`) and
summarises them on demand as a :class:`VehicleStatus`: the last HEARTBEAT (mode decoded by
pymavlink, armed flag), the position (GLOBAL_POSITION_INT, in WGS84 and, through the
:class:`~dcs_gcs.geo.GeoFrame`, in domain units), the current mission item, and link
quality: messages per second from the vehicle over a sliding window and packet loss
counted from the gaps in the MAVLink sequence numbers of each of its components.
:class:`MonitorThread` feeds a monitor from a live :class:`~dcs_gcs.link.connection.MavConnection`.

What an operator watches is there too: ground speed and heading (GLOBAL_POSITION_INT),
battery (SYS_STATUS, BATTERY_STATUS), GPS fix (GPS_RAW_INT), geofence (SYS_STATUS's
MAV_SYS_STATUS_GEOFENCE bits, FENCE_STATUS), the latest STATUSTEXT, home (HOME_POSITION,
where an RTL goes), and, once the mission
is known (:meth:`LinkMonitor.set_mission`), the distance to the current item and the time
to reach it at the speed the vehicle closes on it now; and the flow clock
(:class:`~dcs_gcs.link.flow_clock.FlightClock`, :attr:`VehicleStatus.clock`): the vehicle's
flow time, the plan's window (:meth:`LinkMonitor.set_plan`) and how far ahead or behind
schedule it was at the last sensing waypoint reached.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dcs_gcs.geo import GeoFrame
from dcs_gcs.link.flow_clock import FlightClock, FlowClockStatus
from dcs_gcs.link.pump import MessagePump

#: Sequence gaps at least this large are taken as reordered or repeated packets, not loss.
_REORDER_GAP = 128
#: Closing speeds (m/s) below which no time to the mission item is given.
ETA_MIN_SPEED = 0.1


@dataclass(frozen=True)
class VehicleStatus:
    """A snapshot of what the link says about the vehicle.

    ``alive`` is True while heartbeats keep arriving (age below the monitor's timeout);
    ``mode`` is pymavlink's name of the flight mode (``MISSION``, ``LOITER``, ``RTL``,
    ``OFFBOARD``, ...); ``lat``/``lon`` degrees, ``alt`` metres above home, ``x``/``y`` the
    domain position (None before the first fix); ``mission_seq`` the current mission item,
    ``mission_total`` the item count and ``mission_state`` the MISSION_STATE name without
    its prefix (``NOT_STARTED``, ``ACTIVE``, ``PAUSED``, ``COMPLETE``, ...), when reported;
    ``rate`` messages per second from the vehicle; ``lost`` packets missing from its
    sequence numbers out of ``received + lost``.
    """

    alive: bool
    heartbeat_age: float
    mode: str
    armed: bool
    system_status: int | None
    lat: float | None
    lon: float | None
    alt: float | None
    x: float | None
    y: float | None
    mission_seq: int | None
    mission_total: int | None
    mission_state: str | None
    rate: float
    received: int
    lost: int
    ground_speed: float | None = None  #: m/s over ground
    heading: float | None = None  #: degrees from north, the vehicle's yaw
    battery_remaining: float | None = None  #: fraction, None if not reported
    battery_voltage: float | None = None  #: V
    battery_current: float | None = None  #: A
    battery_time_remaining: float | None = None  #: s, the vehicle's estimate
    battery_state: str | None = None  #: OK, LOW, CRITICAL, EMERGENCY, ... (BATTERY_STATUS)
    gps_fix: str | None = None  #: NO_FIX, 2D_FIX, 3D_FIX, RTK_FIXED, ...
    gps_satellites: int | None = None
    fence_present: bool = False
    fence_enabled: bool = False
    fence_breached: bool = False  #: breached now (unhealthy in SYS_STATUS, or FENCE_STATUS)
    fence_breaches: int | None = None  #: since the vehicle's boot (FENCE_STATUS)
    distance_to_item: float | None = None  #: m, straight line to the current mission item
    eta_to_item: float | None = None  #: s, distance over the speed closing on it (None: not)
    statustext: str | None = None  #: the latest STATUSTEXT, with its severity
    #: flow time, plan window, schedule
    clock: FlowClockStatus = field(default_factory=FlowClockStatus)
    home: tuple[float, float] | None = None  #: lat, lon degrees of HOME_POSITION

    @property
    def loss(self) -> float:
        """Fraction of the vehicle's packets lost (0 before any arrive)."""
        total = self.received + self.lost
        return self.lost / total if total else 0.0


class LinkMonitor:
    """Summarise a vehicle's messages (see the module docstring).

    ``source`` is the vehicle's system id (all its components count for link quality; the
    heartbeat must come from ``component``); ``window`` seconds of the message-rate average;
    ``heartbeat_timeout`` seconds after which the vehicle is no longer ``alive``; ``clock``
    a monotonic clock in seconds.
    """

    def __init__(
        self,
        geo: GeoFrame | None = None,
        *,
        system: int = 1,
        component: int = 1,
        window: float = 2.0,
        heartbeat_timeout: float = 3.0,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.geo = geo or GeoFrame()
        self.system = system
        self.component = component
        self.window = float(window)
        self.heartbeat_timeout = float(heartbeat_timeout)
        self.clock = clock
        self._lock = threading.Lock()
        self._times: collections.deque[float] = collections.deque()
        self._last_seq: dict[int, int] = {}
        self._heartbeat: Any = None
        self._heartbeat_time = -float("inf")
        self._position: Any = None
        self._mission: Any = None
        self._latest: dict[str, Any] = {}
        self._items: dict[int, tuple[float, float]] = {}
        self.received = 0
        self.lost = 0
        self.flight = FlightClock(source=(system, component))

    def set_plan(self, plan: Any, mission: Any = None) -> None:
        """The plan flown (and its mission when flown as one), for the flow clock's window
        and schedule (:class:`~dcs_gcs.link.flow_clock.FlightClock`); arrivals start afresh."""
        self.flight.set_plan(plan, mission)

    def add(self, msg: Any, now: float | None = None) -> None:
        """Take one received message (others than the vehicle's are ignored)."""
        if msg.get_srcSystem() != self.system or msg.get_type() == "BAD_DATA":
            return
        now = self.clock() if now is None else now
        self.flight.add(msg)
        with self._lock:
            self.received += 1
            self._times.append(now)
            comp, seq = msg.get_srcComponent(), msg.get_seq()
            last = self._last_seq.get(comp)
            if last is not None:
                gap = (seq - last - 1) % 256
                if gap < _REORDER_GAP:
                    self.lost += gap
            self._last_seq[comp] = seq
            kind = msg.get_type()
            if comp == self.component:
                if kind == "HEARTBEAT":
                    self._heartbeat, self._heartbeat_time = msg, now
                elif kind == "GLOBAL_POSITION_INT":
                    self._position = msg
                elif kind == "MISSION_CURRENT":
                    self._mission = msg
                elif kind in _WATCHED:
                    self._latest[kind] = msg

    def set_mission(self, items: list[Any]) -> None:
        """The mission the vehicle flies (:class:`~dcs_gcs.mission.items.MissionItem`s), for
        the distance and time to the current item."""
        with self._lock:
            self._items = {it.seq: (it.lat, it.lon) for it in items if it.has_position}

    def status(self, now: float | None = None) -> VehicleStatus:
        """The vehicle's status as of ``now``."""
        from pymavlink import mavutil
        from pymavlink.dialects.v20 import common as mavlink

        now = self.clock() if now is None else now
        with self._lock:
            while self._times and self._times[0] < now - self.window:
                self._times.popleft()
            span = self.window
            if self._times and self.received == len(self._times):  # started within the window
                span = max(now - self._times[0], 1e-3)
            rate = len(self._times) / span
            hb, pos, mission = self._heartbeat, self._position, self._mission
            age = now - self._heartbeat_time
            received, lost = self.received, self.lost
            latest, items = dict(self._latest), dict(self._items)
        mode, armed, state = "-", False, None
        if hb is not None:
            mode = mavutil.mode_string_v10(hb)
            armed = bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            state = int(hb.system_status)
        lat = lon = alt = x = y = None
        if pos is not None:
            lat, lon, alt = pos.lat * 1e-7, pos.lon * 1e-7, pos.relative_alt * 1e-3
            dx, dy = self.geo.geodetic_to_domain(lat, lon, alt)
            x, y = float(dx), float(dy)
        seq = total = state_name = None
        if mission is not None:
            seq = int(mission.seq)
            total = int(getattr(mission, "total", 0) or 0) or None
            entry = mavlink.enums["MISSION_STATE"].get(getattr(mission, "mission_state", 0))
            if entry is not None and getattr(mission, "mission_state", 0):
                state_name = entry.name.removeprefix("MISSION_STATE_")
        extra = _operator_view(latest, pos, seq, items, self.geo)
        return VehicleStatus(
            **extra,
            clock=self.flight.status(),
            alive=hb is not None and age <= self.heartbeat_timeout,
            heartbeat_age=age if hb is not None else float("inf"),
            mode=mode,
            armed=armed,
            system_status=state,
            lat=lat,
            lon=lon,
            alt=alt,
            x=x,
            y=y,
            mission_seq=seq,
            mission_total=total,
            mission_state=state_name,
            rate=rate,
            received=received,
            lost=lost,
        )


#: Messages kept (latest of each) for the operator's view.
_WATCHED = frozenset(
    {"SYS_STATUS", "BATTERY_STATUS", "GPS_RAW_INT", "FENCE_STATUS", "STATUSTEXT", "HOME_POSITION"}
)


def _enum_name(enum: str, value: int, prefix: str) -> str | None:
    from pymavlink import mavutil

    entry = mavutil.mavlink.enums[enum].get(value)
    return None if entry is None else entry.name.removeprefix(prefix)


def _operator_view(latest: dict[str, Any], pos: Any, seq, items, geo: GeoFrame) -> dict:
    """The VehicleStatus fields of battery, GPS, fence, speed and the way to the item."""
    from pymavlink import mavutil

    m = mavutil.mavlink
    out: dict[str, Any] = {}
    sys_status = latest.get("SYS_STATUS")
    if sys_status is not None:
        if sys_status.battery_remaining >= 0:
            out["battery_remaining"] = sys_status.battery_remaining / 100
        if sys_status.voltage_battery != 65535:
            out["battery_voltage"] = sys_status.voltage_battery / 1000
        if sys_status.current_battery >= 0:
            out["battery_current"] = sys_status.current_battery / 100
        bit = m.MAV_SYS_STATUS_GEOFENCE
        out["fence_present"] = bool(sys_status.onboard_control_sensors_present & bit)
        out["fence_enabled"] = bool(sys_status.onboard_control_sensors_enabled & bit)
        healthy = bool(sys_status.onboard_control_sensors_health & bit)
        out["fence_breached"] = out["fence_present"] and out["fence_enabled"] and not healthy
    battery = latest.get("BATTERY_STATUS")
    if battery is not None:
        if battery.time_remaining > 0:
            out["battery_time_remaining"] = float(battery.time_remaining)
        state = _enum_name("MAV_BATTERY_CHARGE_STATE", battery.charge_state, "MAV_BATTERY_")
        out["battery_state"] = None if state is None else state.removeprefix("CHARGE_STATE_")
    gps = latest.get("GPS_RAW_INT")
    if gps is not None:
        out["gps_fix"] = _enum_name("GPS_FIX_TYPE", gps.fix_type, "GPS_FIX_TYPE_")
        if gps.satellites_visible != 255:
            out["gps_satellites"] = int(gps.satellites_visible)
    fence = latest.get("FENCE_STATUS")
    if fence is not None:
        out["fence_breaches"] = int(fence.breach_count)
        out["fence_breached"] = out.get("fence_breached", False) or bool(fence.breach_status)
    home = latest.get("HOME_POSITION")
    if home is not None:
        out["home"] = (home.latitude * 1e-7, home.longitude * 1e-7)
    text = latest.get("STATUSTEXT")
    if text is not None:
        severity = _enum_name("MAV_SEVERITY", text.severity, "MAV_SEVERITY_") or "?"
        out["statustext"] = f"{severity}: {text.text}"
    if pos is not None:
        vn, ve = pos.vx / 100, pos.vy / 100
        out["ground_speed"] = float(np.hypot(vn, ve))
        if pos.hdg != 65535:
            out["heading"] = pos.hdg / 100
        target = items.get(seq)
        if target is not None:
            north, east, _ = geo.geodetic_to_ned(
                np.array([pos.lat * 1e-7, target[0]]),
                np.array([pos.lon * 1e-7, target[1]]),
                geo.alt,
            )
            dn, de = float(north[1] - north[0]), float(east[1] - east[0])
            dist = float(np.hypot(dn, de))
            out["distance_to_item"] = dist
            closing = (vn * dn + ve * de) / dist if dist > 1e-6 else 0.0
            if closing > ETA_MIN_SPEED:
                out["eta_to_item"] = dist / closing
    return out


class MonitorThread(MessagePump):
    """Feed a :class:`LinkMonitor` from a live connection on a daemon thread.

    Use as a context manager or call :meth:`start` / :meth:`stop`.
    """

    def __init__(self, conn: Any, monitor: LinkMonitor):
        super().__init__(conn, None, monitor.add, "link monitor")
        self.monitor = monitor
