"""Vehicle commands over pymavlink: arm, flight modes, mission start, offboard setpoints.

:class:`PymavlinkControl` drives one vehicle through a
:class:`~dcs_gcs.link.connection.MavConnection` with the MAVLink command protocol
(https://mavlink.io/en/services/command.html): a COMMAND_LONG is sent again with an
incremented ``confirmation`` until its COMMAND_ACK arrives (``timeout`` seconds each,
``retries`` resends), and a result other than ACCEPTED is an error naming the command and
the MAV_RESULT. Flight modes are named by what the vehicle is to do (``"mission"``,
``"hold"``, ``"offboard"``) and encoded per autopilot from the vehicle's HEARTBEAT with
pymavlink's mode tables: PX4 AUTO.MISSION / AUTO.LOITER / OFFBOARD, ArduPilot AUTO / HOLD
(rover, boat), LOITER (copter), POSHOLD (sub) / GUIDED.

The same five operations (``arm``, ``hold``, ``start_mission``, ``start_offboard``,
``send_setpoint``) are offered by :class:`dcs_gcs.link.mavsdk_backend.MavsdkLink`, so the
offboard streamer and ``fly`` run on either backend.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

from dcs_gcs.errors import LinkError
from dcs_gcs.link.connection import MavConnection, mavlink

#: SET_POSITION_TARGET_LOCAL_NED type_mask: position and velocity used, acceleration, yaw
#: and yaw rate ignored (the bits are *ignore* flags).
POSITION_VELOCITY_MASK = 3520
COMMAND_TIMEOUT = 1.0
COMMAND_RETRIES = 3
#: Seconds of the single try of a ``quick`` command.
QUICK_TIMEOUT = 0.3

#: Mode names (pymavlink's) for what the vehicle is to do, per autopilot family.
_PX4_MODES = {"mission": "MISSION", "hold": "LOITER", "offboard": "OFFBOARD"}
_ARDUPILOT_MODES = {
    "rover": {"mission": "AUTO", "hold": "HOLD", "offboard": "GUIDED"},
    "copter": {"mission": "AUTO", "hold": "LOITER", "offboard": "GUIDED"},
    "sub": {"mission": "AUTO", "hold": "POSHOLD", "offboard": "GUIDED"},
}
_SUB_TYPES = {mavlink.MAV_TYPE_SUBMARINE}
_ROVER_TYPES = {mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_TYPE_SURFACE_BOAT}


class CommandError(LinkError):
    """A vehicle command that failed; ``command`` is its MAV_CMD name."""

    def __init__(self, message: str, command: str):
        super().__init__(message)
        self.command = command


class CommandDenied(CommandError):
    """The vehicle answered a command with a result other than ACCEPTED (``result``)."""

    def __init__(self, message: str, command: str, result: str):
        super().__init__(message, command)
        self.result = result


class CommandTimeout(CommandError):
    """No COMMAND_ACK after all resends."""


class ModeUnavailable(LinkError):
    """The vehicle's autopilot has no mode for what was asked (or never said what it is)."""


@dataclass(frozen=True)
class Setpoint:
    """One offboard setpoint in the vehicle's local NED frame: position (m) and velocity
    feed-forward (m/s), and ``time_boot_ms``, the vehicle time it is meant for."""

    north: float
    east: float
    down: float
    v_north: float
    v_east: float
    v_down: float = 0.0
    time_boot_ms: int = 0

    @property
    def yaw_deg(self) -> float:
        """Heading along the velocity (degrees, 0 north), 0 when standing still."""
        if math.hypot(self.v_north, self.v_east) < 1e-3:
            return 0.0
        return math.degrees(math.atan2(self.v_east, self.v_north))


def command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD_{command}"


def result_name(result: int) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT_{result}"


def mode_name(kind: str, heartbeat: Any) -> str:
    """pymavlink's name of the mode for ``kind`` ("mission", "hold", "offboard") on the
    vehicle that sent ``heartbeat``."""
    if heartbeat is None:
        raise ModeUnavailable("the vehicle has sent no HEARTBEAT: its autopilot is unknown")
    if heartbeat.autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return _PX4_MODES[kind]
    if heartbeat.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        family = (
            "rover"
            if heartbeat.type in _ROVER_TYPES
            else "sub"
            if heartbeat.type in _SUB_TYPES
            else "copter"
        )
        return _ARDUPILOT_MODES[family][kind]
    raise ModeUnavailable(
        f"autopilot {heartbeat.autopilot} is neither PX4 nor ArduPilot: no {kind} mode known"
    )


def is_mode(heartbeat: Any, kind: str) -> bool:
    """Whether ``heartbeat`` reports the mode for ``kind``."""
    try:
        return mavutil.mode_string_v10(heartbeat) == mode_name(kind, heartbeat)
    except ModeUnavailable:
        return False


def is_armed(heartbeat: Any) -> bool:
    return bool(heartbeat is not None and heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


class PymavlinkControl:
    """Commands and setpoints for the vehicle at ``conn.target`` (see the module docstring).

    ``timeout`` seconds per COMMAND_ACK wait, ``retries`` resends.
    """

    name = "pymavlink"

    def __init__(
        self,
        conn: MavConnection,
        *,
        timeout: float = COMMAND_TIMEOUT,
        retries: int = COMMAND_RETRIES,
    ):
        self.conn = conn
        self.timeout = float(timeout)
        self.retries = int(retries)

    # ------------------------------------------------------------------ commands
    def command(self, command: int, *params: float, quick: bool = False) -> None:
        """Send COMMAND_LONG ``command`` with up to 7 params; raise unless ACCEPTED.
        ``quick``: one try with a short wait (for a vehicle that may be gone)."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        name = command_name(command)
        t_sys, t_comp = self.conn.target
        own = (self.conn.source_system, self.conn.source_component)
        tries, timeout = (1, QUICK_TIMEOUT) if quick else (self.retries + 1, self.timeout)
        with self.conn.subscribe(["COMMAND_ACK"]) as sub:
            for confirmation in range(tries):
                self.conn.mav.command_long_send(t_sys, t_comp, command, confirmation, *p)
                deadline = time.monotonic() + timeout
                while (left := deadline - time.monotonic()) > 0:
                    ack = sub.get(left)
                    if ack is None or ack.command != command:
                        continue
                    if getattr(ack, "target_system", 0) not in (0, own[0]):
                        continue  # another ground station's
                    if ack.result == mavlink.MAV_RESULT_IN_PROGRESS:
                        deadline = time.monotonic() + timeout
                        continue
                    if ack.result != mavlink.MAV_RESULT_ACCEPTED:
                        raise CommandDenied(
                            f"vehicle {t_sys}:{t_comp} refused {name} ({result_name(ack.result)})",
                            name,
                            result_name(ack.result),
                        )
                    return
        problem = self.conn.signing_problem()
        raise CommandTimeout(
            f"vehicle {t_sys}:{t_comp} did not acknowledge {name} "
            f"({tries} tries, {timeout:g} s each)" + (f": {problem}" if problem else ""),
            name,
        )

    def set_mode(self, kind: str, *, quick: bool = False) -> None:
        """Switch to the mode for ``kind`` ("mission", "hold", "offboard") by DO_SET_MODE."""
        hb = self.conn.last_heartbeat
        name = mode_name(kind, hb)
        if hb.autopilot == mavlink.MAV_AUTOPILOT_PX4:
            base, main, sub = mavutil.px4_map[name]
            params = (base, main, sub)
        else:
            number = mavutil.mode_mapping_byname(hb.type)[name]
            params = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
        self.command(mavlink.MAV_CMD_DO_SET_MODE, *params, quick=quick)

    def arm(self) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def hold(self, quick: bool = False) -> None:
        """Switch to HOLD (``quick``: one short try, for a vehicle that may be gone)."""
        self.set_mode("hold", quick=quick)

    def return_to_launch(self) -> None:
        """NAV_RETURN_TO_LAUNCH (the vehicle switches to its RTL mode)."""
        self.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)

    def start_mission(self) -> None:
        """MISSION_START from the first item (the vehicle switches to its mission mode)."""
        self.command(mavlink.MAV_CMD_MISSION_START, 0, 0)

    def start_offboard(self) -> None:
        """Request the offboard mode (PX4 OFFBOARD, ArduPilot GUIDED); setpoints must be
        streaming already."""
        self.set_mode("offboard")

    def send_setpoint(self, sp: Setpoint) -> None:
        """SET_POSITION_TARGET_LOCAL_NED with position and velocity feed-forward."""
        t_sys, t_comp = self.conn.target
        self.conn.mav.set_position_target_local_ned_send(
            sp.time_boot_ms & 0xFFFFFFFF,
            t_sys,
            t_comp,
            mavlink.MAV_FRAME_LOCAL_NED,
            POSITION_VELOCITY_MASK,
            sp.north,
            sp.east,
            sp.down,
            sp.v_north,
            sp.v_east,
            sp.v_down,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        )

    def close(self) -> None:
        """Nothing to release: the connection belongs to the caller."""
