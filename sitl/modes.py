"""Flight modes: what the vehicle does (:class:`Behaviour`) and how autopilots encode it.

A :class:`ModeTable` maps the ``custom_mode`` number an autopilot reports in HEARTBEAT to a
mode name and the vehicle's behaviour in it, and decodes DO_SET_MODE requests.

PX4 packs ``custom_mode = main_mode << 16 | sub_mode << 24``: MANUAL (1, 0), AUTO.LOITER
(4, 3) which MAVSDK calls HOLD, AUTO.MISSION (4, 4), AUTO.RTL (4, 5), AUTO.LAND (4, 6),
OFFBOARD (6, 0). DO_SET_MODE carries main mode in param2 and sub mode in param3.

ArduPilot numbers its modes per vehicle type and carries the number in param2:

========  ===========================================================================
Rover     MANUAL 0, HOLD 4, LOITER 5, AUTO 10, RTL 11, GUIDED 15 (also used for boats)
Copter    STABILIZE 0, AUTO 3, GUIDED 4, LOITER 5, RTL 6, LAND 9, POSHOLD 16, BRAKE 17
Sub       STABILIZE 0, ALT_HOLD 2, AUTO 3, GUIDED 4, SURFACE 9, POSHOLD 16, MANUAL 19
========  ===========================================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from pymavlink.dialects.v20 import common as mavlink


class Behaviour(Enum):
    """What the vehicle does in a mode (when armed; disarmed it always drifts)."""

    MANUAL = "manual"  #: no propulsion: the vehicle drifts with the flow
    HOLD = "hold"  #: keep station at the hold point
    MISSION = "mission"  #: run the stored mission
    OFFBOARD = "offboard"  #: follow external setpoints (PX4 OFFBOARD, ArduPilot GUIDED)
    RTL = "rtl"  #: return to home (or the nearest rally point)
    LAND = "land"  #: stop (surface vehicles), descend and disarm (copter), surface (sub)


@dataclass(frozen=True)
class Mode:
    """One entry of a mode table: the reported number, its name and the behaviour."""

    custom_mode: int
    name: str
    behaviour: Behaviour


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's ``custom_mode`` for ``(main_mode, sub_mode)``."""
    return (main << 16) | (sub << 24)


_PX4 = [
    Mode(px4_custom_mode(1), "MANUAL", Behaviour.MANUAL),
    Mode(px4_custom_mode(4, 3), "HOLD", Behaviour.HOLD),
    Mode(px4_custom_mode(4, 4), "MISSION", Behaviour.MISSION),
    Mode(px4_custom_mode(4, 5), "RTL", Behaviour.RTL),
    Mode(px4_custom_mode(4, 6), "LAND", Behaviour.LAND),
    Mode(px4_custom_mode(6), "OFFBOARD", Behaviour.OFFBOARD),
]

_ARDU_ROVER = [
    Mode(0, "MANUAL", Behaviour.MANUAL),
    Mode(4, "HOLD", Behaviour.HOLD),
    Mode(5, "LOITER", Behaviour.HOLD),
    Mode(10, "AUTO", Behaviour.MISSION),
    Mode(11, "RTL", Behaviour.RTL),
    Mode(15, "GUIDED", Behaviour.OFFBOARD),
]

_ARDU_COPTER = [
    Mode(0, "STABILIZE", Behaviour.MANUAL),
    Mode(3, "AUTO", Behaviour.MISSION),
    Mode(4, "GUIDED", Behaviour.OFFBOARD),
    Mode(5, "LOITER", Behaviour.HOLD),
    Mode(6, "RTL", Behaviour.RTL),
    Mode(9, "LAND", Behaviour.LAND),
    Mode(16, "POSHOLD", Behaviour.HOLD),
    Mode(17, "BRAKE", Behaviour.HOLD),
]

_ARDU_SUB = [
    Mode(19, "MANUAL", Behaviour.MANUAL),
    Mode(0, "STABILIZE", Behaviour.MANUAL),
    Mode(2, "ALT_HOLD", Behaviour.MANUAL),
    Mode(3, "AUTO", Behaviour.MISSION),
    Mode(4, "GUIDED", Behaviour.OFFBOARD),
    Mode(9, "SURFACE", Behaviour.LAND),
    Mode(16, "POSHOLD", Behaviour.HOLD),
]

#: MAV_TYPE for each ``--vehicle`` choice.
MAV_TYPES = {
    "rover": mavlink.MAV_TYPE_GROUND_ROVER,
    "boat": mavlink.MAV_TYPE_SURFACE_BOAT,
    "copter": mavlink.MAV_TYPE_QUADROTOR,
    "sub": mavlink.MAV_TYPE_SUBMARINE,
}

AUTOPILOTS = ("px4", "ardupilot")


class ModeTable:
    """The modes of one autopilot on one vehicle type.

    ``modes`` lists every mode the vehicle accepts; the first mode of each behaviour is the
    one the vehicle switches to by itself (e.g. HOLD after offboard loss).
    """

    def __init__(self, autopilot: str, vehicle: str):
        if autopilot not in AUTOPILOTS:
            raise ValueError(f"unknown autopilot {autopilot!r} (expected one of {AUTOPILOTS})")
        if vehicle not in MAV_TYPES:
            raise ValueError(f"unknown vehicle {vehicle!r} (expected one of {tuple(MAV_TYPES)})")
        self.autopilot = autopilot
        self.vehicle = vehicle
        if autopilot == "px4":
            self.modes = list(_PX4)
        elif vehicle in ("rover", "boat"):
            self.modes = list(_ARDU_ROVER)
        elif vehicle == "copter":
            self.modes = list(_ARDU_COPTER)
        else:
            self.modes = list(_ARDU_SUB)
        self._by_number = {m.custom_mode: m for m in self.modes}
        self._by_name = {m.name: m for m in self.modes}

    @property
    def mav_autopilot(self) -> int:
        """MAV_AUTOPILOT value for HEARTBEAT."""
        if self.autopilot == "px4":
            return mavlink.MAV_AUTOPILOT_PX4
        return mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA

    @property
    def mav_type(self) -> int:
        return MAV_TYPES[self.vehicle]

    @property
    def boot_mode(self) -> Mode:
        """Mode after start: HOLD on PX4, MANUAL (or STABILIZE) on ArduPilot."""
        return self.for_behaviour(Behaviour.HOLD if self.autopilot == "px4" else Behaviour.MANUAL)

    def by_name(self, name: str) -> Mode:
        """The mode called ``name`` (KeyError if this table has none)."""
        return self._by_name[name.upper()]

    def by_number(self, custom_mode: int) -> Mode | None:
        return self._by_number.get(custom_mode)

    def for_behaviour(self, behaviour: Behaviour) -> Mode | None:
        """The canonical mode with ``behaviour``, or None if this vehicle has none."""
        return next((m for m in self.modes if m.behaviour is behaviour), None)

    def from_command(self, param1: float, param2: float, param3: float) -> Mode | None:
        """The mode a DO_SET_MODE requests, or None if it is not one of this table."""
        if not int(param1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        if self.autopilot == "px4":
            return self.by_number(px4_custom_mode(int(param2), int(param3)))
        return self.by_number(int(param2))

    def base_mode(self, mode: Mode, armed: bool) -> int:
        """HEARTBEAT base_mode: CUSTOM_MODE_ENABLED, SAFETY_ARMED when armed, and the
        AUTO / GUIDED flags for automatic modes."""
        flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if armed:
            flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if mode.behaviour is Behaviour.MANUAL:
            flags |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        else:
            flags |= (
                mavlink.MAV_MODE_FLAG_AUTO_ENABLED
                | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
                | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
            )
        return flags
