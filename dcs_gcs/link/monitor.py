"""Live vehicle status from a link: heartbeat, mode, armed state, position, link quality.

:class:`LinkMonitor` is fed the messages of a link one by one (:meth:`LinkMonitor.add`) and
summarises them on demand as a :class:`VehicleStatus`: the last HEARTBEAT (mode decoded by
pymavlink, armed flag), the position (GLOBAL_POSITION_INT, in WGS84 and, through the
:class:`~dcs_gcs.geo.GeoFrame`, in domain units), the current mission item, and link
quality: messages per second from the vehicle over a sliding window and packet loss
counted from the gaps in the MAVLink sequence numbers of each of its components.
:class:`MonitorThread` feeds a monitor from a live :class:`~dcs_gcs.link.connection.MavConnection`.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from dcs_gcs.geo import GeoFrame
from dcs_gcs.link.pump import MessagePump

#: Sequence gaps at least this large are taken as reordered or repeated packets, not loss.
_REORDER_GAP = 128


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
        self.received = 0
        self.lost = 0

    def add(self, msg: Any, now: float | None = None) -> None:
        """Take one received message (others than the vehicle's are ignored)."""
        if msg.get_srcSystem() != self.system or msg.get_type() == "BAD_DATA":
            return
        now = self.clock() if now is None else now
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

    def status(self, now: float | None = None) -> VehicleStatus:
        """The vehicle's status as of ``now``."""
        from pymavlink import mavutil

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
        mode, armed, state = "-", False, None
        if hb is not None:
            mode = mavutil.mode_string_v10(hb)
            armed = bool(hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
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
            entry = mavutil.mavlink.enums["MISSION_STATE"].get(getattr(mission, "mission_state", 0))
            if entry is not None and getattr(mission, "mission_state", 0):
                state_name = entry.name.removeprefix("MISSION_STATE_")
        return VehicleStatus(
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


class MonitorThread(MessagePump):
    """Feed a :class:`LinkMonitor` from a live connection on a daemon thread.

    Use as a context manager or call :meth:`start` / :meth:`stop`.
    """

    def __init__(self, conn: Any, monitor: LinkMonitor):
        super().__init__(conn, None, monitor.add, "link monitor")
        self.monitor = monitor
