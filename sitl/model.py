"""Kinematic vehicle in a flow field, with a position / velocity controller.

The vehicle's ground velocity is the flow at its position and time plus its own velocity
through the water, which the controller commands and which is limited in speed and
acceleration. Positions are local NED metres about the geographic origin (the domain point
(0, 0)); all conversions to domain units go through :class:`dcs_gcs.geo.GeoFrame`. Flow
time is the flow clock's (:class:`sitl.clock.FlowClock`; by default ``t0 + sim_seconds /
time_scale``).

Each step holds the own velocity constant and integrates the position with classical RK4
over the flow, so an unpropelled vehicle follows the flow's trajectories to RK4 accuracy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dcs_gcs.flow import FlowField
from dcs_gcs.geo import GeoFrame
from sitl.clock import FlowClock

#: Yaw slew rate when tracking a yaw setpoint, rad/s.
YAW_RATE_MAX = math.radians(90.0)
#: Own speed below which the heading is left alone, m/s.
HEADING_MIN_SPEED = 0.1


@dataclass
class Limits:
    """Controller gains and vehicle limits (the PARAM protocol edits these)."""

    cruise_speed: float = 3.0  #: ground speed for position tracking, m/s
    max_speed: float = 6.0  #: own speed through the water, m/s
    max_accel: float = 2.0  #: own acceleration, m/s^2
    pos_gain: float = 0.5  #: position error to velocity, 1/s
    max_climb: float = 1.0  #: vertical speed, m/s (copter and sub)


@dataclass(frozen=True)
class Setpoint:
    """What the controller tracks during a step (earth frame, NED).

    ``position`` (3,) metres: horizontal target, and a depth target in ``position[2]`` unless
    it is NaN. ``velocity`` (3,) m/s: ground velocity, alone or as feed-forward to a position.
    ``speed`` caps the ground speed toward ``position`` (default: cruise speed); with
    ``through`` the vehicle keeps that speed up to ``position`` instead of slowing to stop there.
    ``yaw`` in radians, or None to face the direction of travel.
    """

    position: np.ndarray | None = None
    velocity: np.ndarray | None = None
    speed: float | None = None
    yaw: float | None = None
    through: bool = False


class VehicleModel:
    """State and dynamics of one vehicle.

    Parameters
    ----------
    flow : the flow field (domain units).
    frame : geographic origin and scales.
    position : (3,) initial NED position, metres.
    t0 : flow time at simulation time 0 (a free-running clock; see ``clock``).
    limits : controller limits (shared, edited in place by parameters).
    vertical : ``"surface"`` (z stays 0), ``"air"`` (z <= 0, above ground) or ``"water"``
        (z >= 0, below the surface).
    clock : the flow clock (default: free-running from ``t0``).
    """

    def __init__(
        self,
        flow: FlowField,
        frame: GeoFrame,
        position: np.ndarray,
        t0: float = 0.0,
        limits: Limits | None = None,
        vertical: str = "surface",
        clock: FlowClock | None = None,
    ):
        if vertical not in ("surface", "air", "water"):
            raise ValueError(f"vertical must be surface, air or water, got {vertical!r}")
        self.flow = flow
        self.frame = frame
        self.clock = clock or FlowClock(t0, frame.time_scale, "free")
        self.t0 = self.clock.t0
        self.limits = limits or Limits()
        self.vertical = vertical
        self.position = np.array(position, dtype=float).reshape(3)
        if vertical == "surface":
            self.position[2] = 0.0
        self.own_velocity = np.zeros(3)
        self.ground_velocity = np.zeros(3)
        self.yaw = 0.0
        self.yaw_rate = 0.0

    # flow --------------------------------------------------------------------------
    def flow_time(self, sim_t: float) -> float:
        """Flow time at simulation time ``sim_t`` seconds."""
        return self.clock.flow_time(sim_t)

    def flow_ned(self, north: float, east: float, sim_t: float) -> tuple[float, float]:
        """Flow at a NED position and simulation time, as NED ``(v_north, v_east)`` m/s."""
        x, y = self.frame.ned_to_domain(north, east)
        u, v = self.flow.velocity(x, y, self.flow_time(sim_t))
        vn, ve = self.frame.flow_to_ned(u, v)
        return float(vn), float(ve)

    # dynamics ----------------------------------------------------------------------
    def step(
        self, sim_t: float, dt: float, setpoint: Setpoint | None, moored: bool = False
    ) -> None:
        """Advance from ``sim_t`` by ``dt`` seconds tracking ``setpoint`` (None: no thrust);
        ``moored``: the flow does not carry it (it keeps station while the flow waits)."""
        flow_ned = _still if moored else self.flow_ned
        n, e = float(self.position[0]), float(self.position[1])
        f1 = flow_ned(n, e, sim_t)
        desired = self._desired_own_velocity(setpoint, f1)
        change = desired - self.own_velocity
        limit = self.limits.max_accel * dt
        size = float(np.linalg.norm(change))
        if size > limit:
            change *= limit / size
        self.own_velocity = self.own_velocity + change
        on, oe, od = (float(c) for c in self.own_velocity)

        half = 0.5 * dt
        k1 = (f1[0] + on, f1[1] + oe)
        f2 = flow_ned(n + half * k1[0], e + half * k1[1], sim_t + half)
        k2 = (f2[0] + on, f2[1] + oe)
        f3 = flow_ned(n + half * k2[0], e + half * k2[1], sim_t + half)
        k3 = (f3[0] + on, f3[1] + oe)
        f4 = flow_ned(n + dt * k3[0], e + dt * k3[1], sim_t + dt)
        k4 = (f4[0] + on, f4[1] + oe)
        dn = dt / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        de = dt / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        z = float(self.position[2]) + od * dt
        if self.vertical == "surface":
            z = 0.0
        elif self.vertical == "air":
            z = min(z, 0.0)
        else:
            z = max(z, 0.0)
        dz = z - float(self.position[2])
        self.position = np.array([n + dn, e + de, z])
        self.ground_velocity = np.array([dn / dt, de / dt, dz / dt])
        self._update_yaw(setpoint, dt)

    def _desired_own_velocity(
        self, setpoint: Setpoint | None, flow: tuple[float, float]
    ) -> np.ndarray:
        """Own velocity that makes the ground velocity follow ``setpoint``, within limits.

        Without a setpoint there is no thrust: no own horizontal velocity, and an aerial
        vehicle sinks to the ground at the vertical speed limit.
        """
        if setpoint is None:
            sink = self.limits.max_climb if self.vertical == "air" else 0.0
            return np.array([0.0, 0.0, sink])
        lim = self.limits
        ground = np.zeros(2)
        vz = 0.0
        if setpoint.position is not None:
            error = np.asarray(setpoint.position[:2], dtype=float) - self.position[:2]
            dist = float(np.hypot(*error))
            if dist > 1e-9:
                cap = lim.cruise_speed if setpoint.speed is None else setpoint.speed
                speed = cap
                if not setpoint.through:
                    speed = min(cap, lim.pos_gain * dist, math.sqrt(2.0 * lim.max_accel * dist))
                ground = error / dist * speed
            if math.isfinite(setpoint.position[2]):
                vz = lim.pos_gain * (float(setpoint.position[2]) - float(self.position[2]))
        if setpoint.velocity is not None:
            ground = ground + np.asarray(setpoint.velocity[:2], dtype=float)
            if math.isfinite(setpoint.velocity[2]):
                vz += float(setpoint.velocity[2])
        own = ground - np.asarray(flow)
        speed = float(np.hypot(*own))
        if speed > lim.max_speed:
            own *= lim.max_speed / speed
        if self.vertical == "surface":
            vz = 0.0
        vz = max(-lim.max_climb, min(lim.max_climb, vz))
        return np.array([own[0], own[1], vz])

    def _update_yaw(self, setpoint: Setpoint | None, dt: float) -> None:
        target = None
        if setpoint is not None and setpoint.yaw is not None and math.isfinite(setpoint.yaw):
            target = setpoint.yaw
        elif math.hypot(self.own_velocity[0], self.own_velocity[1]) > HEADING_MIN_SPEED:
            target = math.atan2(self.own_velocity[1], self.own_velocity[0])
        if target is None:
            self.yaw_rate = 0.0
            return
        delta = math.remainder(target - self.yaw, 2 * math.pi)
        turn = max(-YAW_RATE_MAX * dt, min(YAW_RATE_MAX * dt, delta))
        self.yaw = math.remainder(self.yaw + turn, 2 * math.pi)
        self.yaw_rate = turn / dt


def _still(north: float, east: float, sim_t: float) -> tuple[float, float]:
    """No flow (a moored vehicle)."""
    return 0.0, 0.0
