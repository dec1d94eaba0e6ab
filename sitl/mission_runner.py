"""Execution of a stored mission: which item is current, where to go, when it is done.

Supported items: NAV_WAYPOINT (param1 hold time in seconds, param2 acceptance radius, 0 for
the default), NAV_LOITER_TIME (param1 seconds), NAV_LOITER_UNLIM, NAV_TAKEOFF (copter: climb;
others: done at once), NAV_LAND (copter: descend and disarm; sub: surface; surface vehicles:
stop), NAV_RETURN_TO_LAUNCH (to home or the nearest rally point, then as NAV_LAND for a copter),
NAV_DELAY (keep station for param1 seconds; the time-of-day form is not supported and waits 0),
DO_CHANGE_SPEED (param2 ground speed in m/s; -1 unchanged, -2 back to the cruise speed),
DO_JUMP (param1 target, param2 repeats, -1 for ever), and camera / gimbal items, which are
done at once (the vehicle has no payload). Items in global frames give latitude and
longitude as ``x``, ``y`` in 1e-7 degrees whether the frame is an ``_INT`` one or not;
altitude is relative to home except in the AMSL frames (terrain frames assume flat terrain at
home). ``x = y = 0`` on LAND, LOITER and TAKEOFF means "here". When the last item is done the
vehicle keeps station at the last target and the mission is COMPLETE.

Every completed item is reported as reached (MISSION_ITEM_REACHED), which is how MAVSDK
counts progress; a DO_JUMP that jumps is not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.geo import GeoFrame
from sitl.mission_server import AMSL_FRAMES, PAYLOAD_COMMANDS, Item

#: Vertical tolerance for reaching a target's altitude, metres.
ALT_TOLERANCE = 0.5


class MissionState(IntEnum):
    """MISSION_CURRENT.mission_state (MAVLink MISSION_STATE)."""

    UNKNOWN = 0
    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


@dataclass(frozen=True)
class Guidance:
    """Where the mission sends the vehicle this step.

    ``position`` (3,) NED metres (``position[2]`` NaN keeps the altitude); ``speed`` ground
    speed cap (None: cruise); ``land``: the vehicle is to touch down / surface here;
    ``through``: a waypoint flown through at speed, not stopped at (no hold time and another
    waypoint next, as PX4 and ArduPilot fly them).
    """

    position: np.ndarray
    speed: float | None = None
    land: bool = False
    through: bool = False


@dataclass(frozen=True)
class Events:
    """What happened during one update, for the vehicle to report."""

    reached: tuple[int, ...] = ()
    current_changed: bool = False
    landed: bool = False
    messages: tuple[str, ...] = ()


class MissionRunner:
    """Runs the items of a mission plan.

    Parameters
    ----------
    frame : geographic frame (item lat/lon -> NED).
    vertical : ``"surface"``, ``"air"`` or ``"water"`` (as :class:`sitl.model.VehicleModel`).
    first_index : first item to execute (1 on ArduPilot, whose item 0 is home).
    """

    def __init__(self, frame: GeoFrame, vertical: str = "surface", first_index: int = 0):
        self.frame = frame
        self.vertical = vertical
        self.first_index = first_index
        self.speed: float | None = None
        self.load([])

    # plan and state ----------------------------------------------------------------
    def load(self, items: list[Item]) -> None:
        """Take a new plan; it starts from its first item."""
        self.items = list(items)
        self.speed = None
        self._jumps: dict[int, int] = {}
        self._target: np.ndarray | None = None
        self._end_point: np.ndarray | None = None
        self.current = min(self.first_index, max(len(self.items) - 1, 0))
        self._reset_phase()
        self.state = MissionState.NOT_STARTED if self._runnable else MissionState.NO_MISSION

    @property
    def _runnable(self) -> bool:
        return len(self.items) > self.first_index

    @property
    def total(self) -> int:
        return len(self.items)

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` the current item (a COMPLETE mission becomes startable again)."""
        if not (self.first_index <= seq < len(self.items) or (seq == 0 and self._runnable)):
            return False
        self.current = max(seq, self.first_index)
        self._reset_phase()
        if self.state is MissionState.COMPLETE:
            self.state = MissionState.NOT_STARTED
        return True

    def pause(self) -> None:
        if self.state is MissionState.ACTIVE:
            self.state = MissionState.PAUSED

    def _reset_phase(self) -> None:
        self._target = None
        self._reached_at: float | None = None
        self._landing = False

    # execution ---------------------------------------------------------------------
    def update(
        self,
        now: float,
        position: np.ndarray,
        home: np.ndarray,
        acceptance_radius: float,
        rally: tuple[np.ndarray, ...] = (),
    ) -> tuple[Guidance, Events]:
        """One step of mission execution (vehicle armed in mission mode).

        ``position``, ``home`` and ``rally`` points are (3,) NED metres; ``now`` in seconds.
        """
        reached: list[int] = []
        messages: list[str] = []
        start_current = self.current
        landed = False
        if self.state in (MissionState.NOT_STARTED, MissionState.PAUSED):
            self.state = MissionState.ACTIVE
        if self.state is not MissionState.ACTIVE:
            hold = self._end_point if self._end_point is not None else position.copy()
            return Guidance(hold), Events()
        # Instant items (DO_*) run back to back; a bounded loop guards against jump cycles.
        for _ in range(len(self.items) + 1):
            item = self.items[self.current]
            if item.command in PAYLOAD_COMMANDS:
                reached.append(item.seq)
                if not self._advance(messages):
                    break
                continue
            if item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
                if item.param2 > 0:
                    self.speed = float(item.param2)
                elif item.param2 == -2:
                    self.speed = None
                reached.append(item.seq)
                if not self._advance(messages):
                    break
                continue
            if item.command == mavlink.MAV_CMD_DO_JUMP:
                if self._jump(item):
                    continue
                reached.append(item.seq)
                if not self._advance(messages):
                    break
                continue
            guidance, done, touched = self._nav(item, now, position, home, acceptance_radius, rally)
            landed = landed or touched
            if done:
                reached.append(item.seq)
                self._end_point = guidance.position.copy()
                if self._advance(messages):
                    continue
                guidance = Guidance(self._end_point.copy())
            events = Events(tuple(reached), self.current != start_current, landed, tuple(messages))
            return guidance, events
        hold = self._end_point if self._end_point is not None else position.copy()
        events = Events(tuple(reached), self.current != start_current, landed, tuple(messages))
        return Guidance(hold), events

    def _advance(self, messages: list[str]) -> bool:
        """Move to the next item; False (and COMPLETE) after the last."""
        self._reset_phase()
        if self.current + 1 < len(self.items):
            self.current += 1
            return True
        self.state = MissionState.COMPLETE
        messages.append("Mission finished")
        return False

    def _jump(self, item: Item) -> bool:
        """Take a DO_JUMP if it has repeats left."""
        remaining = self._jumps.get(item.seq, int(item.param2))
        if remaining == 0:
            self._jumps[item.seq] = int(item.param2)  # re-armed for an outer loop
            return False
        self._jumps[item.seq] = remaining - 1 if remaining > 0 else remaining
        self.current = int(item.param1)
        self._reset_phase()
        return True

    def _nav(self, item, now, position, home, acceptance_radius, rally):
        """Guidance for a NAV item -> (guidance, done, touched_down)."""
        cmd = item.command
        if self._target is None:
            self._target = self._item_target(item, position, home, rally)
        target = self._target
        radius = acceptance_radius
        hold = 0.0
        if cmd == mavlink.MAV_CMD_NAV_WAYPOINT:
            radius = item.param2 if item.param2 > 0 else acceptance_radius
            hold = max(item.param1, 0.0) if math.isfinite(item.param1) else 0.0
        elif cmd in (mavlink.MAV_CMD_NAV_LOITER_TIME, mavlink.MAV_CMD_NAV_DELAY):
            hold = max(item.param1, 0.0) if math.isfinite(item.param1) else 0.0
        elif cmd == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            hold = math.inf
        elif cmd == mavlink.MAV_CMD_NAV_TAKEOFF and self.vertical != "air":
            return Guidance(position.copy()), True, False
        through = cmd == mavlink.MAV_CMD_NAV_WAYPOINT and hold == 0.0 and self._waypoint_next()
        guidance = Guidance(target, self.speed, through=through)
        landing_cmd = cmd in (mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        if self._landing:
            return self._land(target, position)
        if not _arrived(position, target, radius):
            return guidance, False, False
        if self._reached_at is None:
            self._reached_at = now
        lands = cmd == mavlink.MAV_CMD_NAV_LAND or self.vertical == "air"
        if landing_cmd and self.vertical != "surface" and lands:
            self._landing = True
            return self._land(target, position)
        return guidance, now - self._reached_at >= hold, False

    def _waypoint_next(self) -> bool:
        """Whether the next NAV item after the current one is a NAV_WAYPOINT."""
        for item in self.items[self.current + 1 :]:
            if item.command in PAYLOAD_COMMANDS or item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
                continue
            return item.command == mavlink.MAV_CMD_NAV_WAYPOINT
        return False

    def _land(self, target, position):
        """Descend (air) or surface (water) at the target: done when down / up."""
        touchdown = np.array([target[0], target[1], 0.0])
        done = abs(float(position[2])) < 0.05
        return Guidance(touchdown, self.speed, land=True), done, done and self.vertical == "air"

    def _item_target(self, item: Item, position, home, rally) -> np.ndarray:
        """NED target of a NAV item (NaN altitude: keep the current one)."""
        cmd = item.command
        if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            target = nearest(position, home, rally)
            target[2] = math.nan  # travel at the current altitude
            return target
        if cmd == mavlink.MAV_CMD_NAV_DELAY:
            return np.array(position, dtype=float)
        here = item.x == 0 and item.y == 0
        if here and cmd in (
            mavlink.MAV_CMD_NAV_LAND,
            mavlink.MAV_CMD_NAV_LOITER_UNLIM,
            mavlink.MAV_CMD_NAV_LOITER_TIME,
            mavlink.MAV_CMD_NAV_TAKEOFF,
        ):
            north, east = float(position[0]), float(position[1])
        else:
            north, east, _ = self.frame.geodetic_to_ned(item.lat, item.lon, self.frame.alt)
        down = math.nan
        if self.vertical != "surface":
            height = item.z if item.frame not in AMSL_FRAMES else item.z - self.frame.alt
            down = float(home[2]) - height
        return np.array([float(north), float(east), down])


def nearest(position: np.ndarray, home: np.ndarray, rally: tuple[np.ndarray, ...]) -> np.ndarray:
    """Home or the rally point nearest to ``position`` (horizontally)."""
    candidates = [home, *rally]
    dists = [math.hypot(*(c[:2] - position[:2])) for c in candidates]
    return np.array(candidates[int(np.argmin(dists))], dtype=float)


def _arrived(position: np.ndarray, target: np.ndarray, radius: float) -> bool:
    if math.hypot(target[0] - position[0], target[1] - position[1]) > radius:
        return False
    return not math.isfinite(target[2]) or abs(target[2] - position[2]) <= ALT_TOLERANCE
