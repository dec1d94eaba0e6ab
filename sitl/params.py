"""The vehicle's parameters and the MAVLink PARAM protocol that reads and sets them.

All parameters are REAL32. PARAM_REQUEST_LIST sends every PARAM_VALUE; PARAM_REQUEST_READ
(by name, or by index when ``param_index >= 0``) sends one; PARAM_SET stores a value within
its range and answers with PARAM_VALUE. A value out of range is refused: the answer carries
the unchanged value (as the protocol specifies) and a STATUSTEXT says why. Unknown names get
no PARAM_VALUE, only a STATUSTEXT.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    minimum: float
    maximum: float
    description: str
    integer: bool = False  #: only whole numbers (actions, counts)


#: Every parameter, in index order.
PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("SIM_CRUISE_SPD", 3.0, 0.01, 50.0, "ground speed for waypoints and holds, m/s"),
    ParamSpec("SIM_MAX_SPD", 6.0, 0.01, 100.0, "own speed through the water, m/s"),
    ParamSpec("SIM_MAX_ACC", 2.0, 0.01, 100.0, "own acceleration, m/s^2"),
    ParamSpec("SIM_POS_P", 0.5, 0.01, 10.0, "position controller gain, 1/s"),
    ParamSpec("SIM_MAX_VZ", 1.0, 0.01, 20.0, "vertical speed (copter, sub), m/s"),
    ParamSpec("SIM_ACC_RAD", 2.0, 0.01, 1000.0, "default waypoint acceptance radius, m"),
    ParamSpec("SIM_FLOW_NOISE", 0.0, 0.0, 100.0, "flow sensor (WIND_COV) noise, 1-STD m/s"),
    ParamSpec("SIM_OFF_LOSS_T", 1.0, 0.01, 60.0, "offboard stream-loss timeout (COM_OF_LOSS_T), s"),
    ParamSpec("SIM_GUID_VEL_T", 3.0, 0.01, 60.0, "GUIDED velocity-command timeout (APM), s"),
    # failsafes: actions are 0 none, 1 warn (STATUSTEXT), 2 hold, 3 return to launch
    ParamSpec("SIM_FENCE_ACT", 2.0, 0.0, 3.0, "geofence breach action (PX4 GF_ACTION)", True),
    ParamSpec("SIM_DLL_T", 10.0, 0.1, 600.0, "GCS heartbeat loss timeout (COM_DL_LOSS_T), s"),
    ParamSpec("SIM_DLL_ACT", 3.0, 0.0, 3.0, "GCS link-loss action (PX4 NAV_DLL_ACT)", True),
    ParamSpec("SIM_BAT_CAP", 100.0, 0.001, 1e6, "battery capacity (read at boot), Wh"),
    ParamSpec("SIM_BAT_START", 1.0, 0.0, 1.0, "battery charge at boot, fraction of capacity"),
    ParamSpec("SIM_BAT_IDLE", 5.0, 0.0, 1e5, "electronics power, always drawn, W"),
    ParamSpec("SIM_BAT_DRAG", 4.0, 0.0, 1e5, "propulsion power per (m/s)^3 through the water, W"),
    ParamSpec("SIM_BAT_HOVER", 150.0, 0.0, 1e5, "power to stay airborne (copter), W"),
    ParamSpec("SIM_BAT_LOW", 0.15, 0.0, 1.0, "low-battery threshold, fraction (BAT_LOW_THR)"),
    ParamSpec("SIM_BAT_ACT", 3.0, 0.0, 3.0, "low-battery action (PX4 COM_LOW_BAT_ACT)", True),
    ParamSpec("SIM_GPS_FIX", 3.0, 0.0, 6.0, "GPS fix type (GPS_FIX_TYPE; < 3: no arming)", True),
    ParamSpec("SIM_GPS_SATS", 12.0, 0.0, 50.0, "GPS satellites visible", True),
)

#: Failsafe action values (SIM_FENCE_ACT, SIM_DLL_ACT, SIM_BAT_ACT).
ACTION_NONE, ACTION_WARN, ACTION_HOLD, ACTION_RTL = 0, 1, 2, 3

_SPECS = {p.name: p for p in PARAMS}
_INDEX = {p.name: i for i, p in enumerate(PARAMS)}


class Parameters:
    """Current parameter values, with ``overrides`` applied over the defaults.

    ``on_change(name, value)`` is called after every accepted change.
    """

    def __init__(
        self,
        overrides: dict[str, float] | None = None,
        on_change: Callable[[str, float], None] | None = None,
    ):
        self.values = {p.name: p.default for p in PARAMS}
        self.on_change = on_change
        for name, value in (overrides or {}).items():
            problem = self.check(name, value)
            if problem:
                raise ValueError(problem)
            self.values[name.upper()] = float(value)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    @staticmethod
    def check(name: str, value: float) -> str | None:
        """Why ``name = value`` is not acceptable, or None if it is."""
        spec = _SPECS.get(name.upper())
        if spec is None:
            return f"unknown parameter {name!r} (known: {', '.join(_SPECS)})"
        if not (math.isfinite(value) and spec.minimum <= value <= spec.maximum):
            return f"{spec.name} = {value:g} is outside [{spec.minimum:g}, {spec.maximum:g}]"
        if spec.integer and value != int(value):
            return f"{spec.name} = {value:g} must be a whole number"
        return None

    def set(self, name: str, value: float) -> str | None:
        """Store a value; returns the reason if it was refused."""
        problem = self.check(name, value)
        if problem is None:
            self.values[name.upper()] = float(value)
            if self.on_change is not None:
                self.on_change(name.upper(), float(value))
        return problem

    # protocol ----------------------------------------------------------------------
    def handle(
        self,
        msg,
        send: Callable[[object], None],
        statustext: Callable[[int, str], None],
    ) -> bool:
        """Serve one PARAM_* message; True if it was one."""
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for name in _SPECS:
                send(self._value_msg(name))
            return True
        if kind == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                if msg.param_index < len(PARAMS):
                    send(self._value_msg(PARAMS[msg.param_index].name))
                else:
                    statustext(mavlink.MAV_SEVERITY_WARNING, "param index out of range")
                return True
            name = _param_name(msg.param_id)
            if name in _SPECS:
                send(self._value_msg(name))
            else:
                statustext(mavlink.MAV_SEVERITY_WARNING, f"unknown param {name}"[:50])
            return True
        if kind == "PARAM_SET":
            name = _param_name(msg.param_id)
            if name not in _SPECS:
                statustext(mavlink.MAV_SEVERITY_WARNING, f"unknown param {name}"[:50])
                return True
            problem = self.set(name, float(msg.param_value))
            if problem:
                statustext(mavlink.MAV_SEVERITY_WARNING, problem[:50])
            send(self._value_msg(name))
            return True
        return False

    def _value_msg(self, name: str):
        return mavlink.MAVLink_param_value_message(
            name.encode(),
            self.values[name],
            mavlink.MAV_PARAM_TYPE_REAL32,
            len(PARAMS),
            _INDEX[name],
        )


def _param_name(raw) -> str:
    """A PARAM_ID field as text (pymavlink gives str or bytes, NUL-padded to 16)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0].strip().upper()
