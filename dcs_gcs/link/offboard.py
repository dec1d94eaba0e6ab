"""The offboard streamer: a plan's time-stamped trajectory as position + velocity setpoints.

:class:`OffboardStreamer` follows ``plan.trajectory`` with SET_POSITION_TARGET_LOCAL_NED
(position with velocity feed-forward, ``type_mask`` 3520) at ``rate`` setpoints per second
of *vehicle* time, through either backend (:class:`~dcs_gcs.link.commands.PymavlinkControl`
or :class:`~dcs_gcs.link.mavsdk_backend.MavsdkLink`). Domain positions and velocities become
local NED through :class:`~dcs_gcs.geo.GeoFrame` only (the vehicle's local origin is taken
to be the plan's geographic origin, as for the built-in SITL; pass ``frame`` otherwise).

Pacing: :class:`VehicleClock` estimates the vehicle's clock from the ``time_boot_ms`` of its
telemetry (its rate against the wall clock and its offset), so the stream runs at ``rate``
Hz of vehicle time whatever the simulation speed-up; setpoint ``k`` is sent when the vehicle
clock reads ``k / rate`` and carries that time in ``time_boot_ms``.

The machine (:class:`OffboardState`)::

    SYNC -> PRESTREAM -> [ARMING] -> REQUEST_OFFBOARD -> TO_START -> FOLLOWING -> HOLDING
         -> DONE;  operator stop: -> ABORTING -> ABORTED;  lost: -> ABORTING -> FAILED

SYNC waits for the vehicle clock; PRESTREAM streams the start point for ``prestream``
vehicle seconds (PX4 refuses OFFBOARD without a live stream); ARMING arms if asked;
REQUEST_OFFBOARD switches mode and waits for the HEARTBEAT to report it; TO_START keeps
streaming the start point until the vehicle is within a quarter of the spec's acceptance
radius of it (a disarmed vehicle drifts with the flow); FOLLOWING streams the trajectory
from its first to its last time; HOLDING switches to HOLD at the goal. An operator stop
(``stop_event``, a progress callback raising
:class:`~dcs_gcs.errors.Cancelled`, Ctrl-C) ends in HOLD and ABORTED; a heartbeat silent
for ``heartbeat_timeout`` wall seconds, or the vehicle leaving the offboard mode by itself,
tries HOLD and raises :class:`VehicleLost` / :class:`OffboardLost`.

While setpoints are streamed the objects alive when the stream began are frozen out of the
cyclic garbage collector's scans (:func:`gc.freeze`): a full collection of a large heap (a
ground station with the UI, the solvers and a flow loaded) otherwise stops every thread,
the setpoint sender with them, for 100-250 ms, a quarter of PX4's stream-loss timeout.
"""

from __future__ import annotations

import collections
import enum
import gc
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dcs_gcs.errors import Cancelled, LinkError
from dcs_gcs.geo import GeoFrame
from dcs_gcs.link.commands import PymavlinkControl, Setpoint, is_armed, is_mode
from dcs_gcs.link.connection import MavConnection, mavutil
from dcs_gcs.plan import Plan
from dcs_gcs.progress import ProgressFn, report

DEFAULT_RATE = 20.0
PRESTREAM = 1.0
HEARTBEAT_TIMEOUT = 3.0
MODE_TIMEOUT = 3.0
#: Vehicle seconds allowed to reach the start point.
START_TIMEOUT = 120.0
#: Following begins once the vehicle is this fraction of the acceptance radius from the start.
START_RADIUS = 0.25
#: Messages whose ``time_boot_ms`` stamps the vehicle clock.
STAMPED = frozenset({"SYSTEM_TIME", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE"})


class VehicleLost(LinkError):
    """The vehicle's heartbeat stopped (or its clock never appeared)."""


class OffboardLost(LinkError):
    """The vehicle left the offboard mode by itself (e.g. stream loss on its side)."""


_freeze_lock = threading.Lock()
_freeze_depth = 0


def _freeze_heap() -> None:
    """Freeze the heap out of the collector's scans (nested streams share one freeze)."""
    global _freeze_depth
    with _freeze_lock:
        if _freeze_depth == 0:
            gc.freeze()
        _freeze_depth += 1


def _thaw_heap() -> None:
    global _freeze_depth
    with _freeze_lock:
        _freeze_depth -= 1
        if _freeze_depth == 0:
            gc.unfreeze()


# --------------------------------------------------------------------------- the clock
class VehicleClock:
    """The vehicle's clock (seconds since its boot) estimated from its telemetry stamps.

    ``add(vehicle_seconds, wall)`` takes one stamp and when it arrived (``time.monotonic``);
    the rate (vehicle seconds per wall second) is the slope across the last ``window`` wall
    seconds, and the offset the latest of the stamps seen (arrival delays only make a stamp
    look older). :meth:`attach` feeds it from a connection's reader thread.
    """

    def __init__(self, window: float = 2.0, min_span: float = 0.2):
        self.window = float(window)
        self.min_span = float(min_span)
        self._points: collections.deque[tuple[float, float]] = collections.deque()
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._conn: MavConnection | None = None

    def attach(self, conn: MavConnection) -> VehicleClock:
        """Feed the clock with the target vehicle's stamped messages on ``conn``."""
        target = conn.target

        def listen(msg: Any) -> None:
            if (
                msg.get_type() in STAMPED
                and (msg.get_srcSystem(), msg.get_srcComponent()) == target
            ):
                self.add(msg.time_boot_ms * 1e-3)

        self._listener = listen
        self._conn = conn
        conn.add_listener(listen)
        return self

    def detach(self) -> None:
        if self._conn is not None:
            self._conn.remove_listener(self._listener)
            self._conn = None

    def add(self, vehicle_seconds: float, wall: float | None = None) -> None:
        wall = time.monotonic() if wall is None else wall
        with self._lock:
            pts = self._points
            if pts and vehicle_seconds < pts[-1][1] - 1.0:
                pts.clear()  # the vehicle rebooted
            pts.append((wall, float(vehicle_seconds)))
            while len(pts) > 2 and pts[1][0] < wall - self.window:
                pts.popleft()
            if pts[-1][1] - pts[0][1] >= self.min_span and pts[-1][0] > pts[0][0]:
                self._ready.set()

    @property
    def ready(self) -> bool:
        return self._ready.is_set()

    def wait_ready(self, timeout: float) -> bool:
        return self._ready.wait(timeout)

    def _fit(self) -> tuple[float, float]:
        """(rate, offset): vehicle time = offset + rate * wall."""
        with self._lock:
            pts = list(self._points)
        if not self._ready.is_set():
            raise VehicleLost("the vehicle sends no time-stamped telemetry (time_boot_ms)")
        (w0, v0), (w1, v1) = pts[0], pts[-1]
        rate = (v1 - v0) / (w1 - w0)
        offset = max(v - rate * w for w, v in pts)
        return rate, offset

    @property
    def rate(self) -> float:
        """Vehicle seconds per wall second (the speed-up of a simulation)."""
        return self._fit()[0]

    def now(self, wall: float | None = None) -> float:
        """The vehicle clock at wall time ``wall`` (default: now)."""
        rate, offset = self._fit()
        return offset + rate * (time.monotonic() if wall is None else wall)

    def wall_at(self, vehicle_seconds: float) -> float:
        """The wall time (``time.monotonic``) at which the vehicle clock reads that."""
        rate, offset = self._fit()
        return (vehicle_seconds - offset) / rate


def sleep_until(wall: float, stop: threading.Event | None = None, slice_: float = 0.05) -> None:
    """Sleep until ``time.monotonic() >= wall`` (or ``stop`` is set)."""
    while (left := wall - time.monotonic()) > 0:
        if stop is not None and stop.is_set():
            return
        time.sleep(min(left, slice_))


# --------------------------------------------------------------------------- the streamer
class OffboardState(enum.Enum):
    """States of the streamer (see the module docstring)."""

    IDLE = "Idle"
    SYNC = "Sync"
    PRESTREAM = "Prestream"
    ARMING = "Arming"
    REQUEST_OFFBOARD = "RequestOffboard"
    TO_START = "ToStart"
    FOLLOWING = "Following"
    HOLDING = "Holding"
    DONE = "Done"
    ABORTING = "Aborting"
    ABORTED = "Aborted"
    FAILED = "Failed"


@dataclass
class OffboardResult:
    """Outcome of a stream.

    ``setpoints`` sent in all; ``start_time`` / ``end_time`` the vehicle seconds at the
    trajectory's first and last time (``start_time`` None if following never began);
    ``late`` setpoint slots skipped because the sender fell more than one period behind;
    ``max_gap`` the longest wall-clock gap between two setpoints sent, seconds;
    ``states`` (name, vehicle seconds) in order; ``aborted`` the reason of an abort.
    """

    rate: float
    setpoints: int = 0
    late: int = 0
    max_gap: float = 0.0
    start_time: float | None = None
    end_time: float | None = None
    states: list[tuple[str, float]] = field(default_factory=list)
    aborted: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "rate": self.rate,
            "setpoints": self.setpoints,
            "late": self.late,
            "max_gap": self.max_gap,
            "start_time": self.start_time,
            "end_time": self.end_time,
            "states": [s for s, _ in self.states],
            "aborted": self.aborted,
        }


class OffboardStreamer:
    """Stream ``plan``'s trajectory to the vehicle on ``conn`` (see the module docstring).

    Parameters
    ----------
    conn : the open link (heartbeat watch, vehicle clock; the pymavlink backend sends on it).
    plan : the plan to follow.
    control : the backend (default: :class:`PymavlinkControl` on ``conn``).
    rate : setpoints per vehicle second.
    prestream : vehicle seconds of setpoints before OFFBOARD is requested.
    arm : arm the vehicle if it is not armed.
    heartbeat_timeout : wall seconds without a HEARTBEAT after which the vehicle is lost.
    stop_event : set it to stop (HOLD, ABORTED).
    progress : ``progress(done, total, label)`` while following; may raise Cancelled.
    clock : a :class:`VehicleClock` already fed from ``conn`` (default: a new one).
    frame : domain -> local NED frame (default ``plan.spec.geo``).
    start_timeout : vehicle seconds allowed to reach the start point.
    """

    def __init__(
        self,
        conn: MavConnection,
        plan: Plan,
        control: Any = None,
        *,
        rate: float = DEFAULT_RATE,
        prestream: float = PRESTREAM,
        arm: bool = True,
        heartbeat_timeout: float = HEARTBEAT_TIMEOUT,
        mode_timeout: float = MODE_TIMEOUT,
        stop_event: threading.Event | None = None,
        progress: ProgressFn | None = None,
        clock: VehicleClock | None = None,
        frame: GeoFrame | None = None,
        start_timeout: float = START_TIMEOUT,
    ):
        if not rate > 0:
            raise ValueError(f"rate must be positive, got {rate}")
        self.conn = conn
        self.plan = plan
        self.control = control if control is not None else PymavlinkControl(conn)
        self.rate = float(rate)
        self.prestream = float(prestream)
        self.arm = arm
        self.heartbeat_timeout = float(heartbeat_timeout)
        self.mode_timeout = float(mode_timeout)
        self.stop_event = stop_event or threading.Event()
        self.progress = progress
        self._own_clock = clock is None
        self.clock = clock if clock is not None else VehicleClock()
        self.frame = frame or plan.spec.geo
        self.start_timeout = float(start_timeout)
        self.position: tuple[float, float] | None = None  # the vehicle's (north, east)
        self._local_seen = False
        self.vehicle_text = ""  # the vehicle's last STATUSTEXT
        self.state = OffboardState.IDLE
        self.result = OffboardResult(self.rate)
        traj = plan.trajectory
        self._t_first, self._t_last = float(traj.t[0]), float(traj.t[-1])
        self._down = -float(plan.spec.mission.altitude)
        self._follow_from: float | None = None  # vehicle seconds at trajectory t[0]
        self._pump_stop = threading.Event()
        self._pump: threading.Thread | None = None
        self._pump_error: BaseException | None = None

    # ------------------------------------------------------------------ setpoints
    @property
    def duration(self) -> float:
        """Vehicle seconds from the trajectory's first to its last time."""
        return float(self.frame.to_seconds(self._t_last - self._t_first))

    def setpoint_at(self, vehicle_seconds: float) -> Setpoint:
        """The setpoint for vehicle time ``vehicle_seconds``: the start point before
        following begins, the trajectory while following, the goal (at rest) after it."""
        start = self._follow_from
        if start is None:
            tau, moving = self._t_first, False
        else:
            tau = self._t_first + float(self.frame.to_flow_time(vehicle_seconds - start))
            moving = self._t_first <= tau <= self._t_last
            tau = min(max(tau, self._t_first), self._t_last)
        pos, vel = self.plan.trajectory.at(tau)
        north, east = self.frame.domain_to_ned(pos[0], pos[1])
        vn, ve = self.frame.flow_to_ned(vel[0], vel[1]) if moving else (0.0, 0.0)
        return Setpoint(
            float(north),
            float(east),
            self._down,
            float(vn),
            float(ve),
            0.0,
            round(vehicle_seconds * 1000),
        )

    def _run_pump(self) -> None:
        try:
            period = 1.0 / self.rate
            k = math.ceil(self.clock.now() * self.rate)
            last_sent = None
            while not self._pump_stop.is_set():
                due = k * period
                sleep_until(self.clock.wall_at(due), self._pump_stop, slice_=0.01)
                if self._pump_stop.is_set():
                    return
                self.control.send_setpoint(self.setpoint_at(due))
                sent = time.monotonic()
                if last_sent is not None:
                    self.result.max_gap = max(self.result.max_gap, sent - last_sent)
                last_sent = sent
                self.result.setpoints += 1
                k += 1
                behind = math.floor(self.clock.now() * self.rate) - k
                if behind > 0:  # more than one period late: skip, do not burst
                    self.result.late += behind
                    k += behind
        except BaseException as exc:  # reported by the state machine
            self._pump_error = exc

    def _start_pump(self) -> None:
        self._pump_stop.clear()
        _freeze_heap()
        self._pump = threading.Thread(target=self._run_pump, name="offboard setpoints")
        self._pump.daemon = True
        self._pump.start()

    def _stop_pump(self) -> None:
        self._pump_stop.set()
        if self._pump is not None:
            self._pump.join(timeout=2.0)
            self._pump = None
            _thaw_heap()

    # ------------------------------------------------------------------ the machine
    def _enter(self, state: OffboardState) -> None:
        self.state = state
        stamp = self.clock.now() if self.clock.ready else math.nan
        self.result.states.append((state.value, stamp))

    def _check(self, offboard: bool = False) -> None:
        """Raise for whatever ends the stream early (with ``offboard``: the vehicle must be
        in its offboard mode)."""
        if self._pump_error is not None:
            raise self._pump_error
        if self.stop_event.is_set():
            raise Cancelled("stopped by the operator")
        age = self.conn.heartbeat_age()
        if age > self.heartbeat_timeout:
            t_sys, t_comp = self.conn.target
            raise VehicleLost(
                f"{self.conn.url}: no heartbeat from vehicle {t_sys}:{t_comp} for "
                f"{self.heartbeat_timeout:g} s ({self.state.value})"
            )
        hb = self.conn.last_heartbeat
        if offboard and not is_mode(hb, "offboard"):
            said = f": it said '{self.vehicle_text}'" if self.vehicle_text else ""
            raise OffboardLost(
                f"vehicle left the offboard mode by itself (now {mavutil.mode_string_v10(hb)},"
                f" {self.state.value}){said}; the longest gap between our setpoints was "
                f"{self.result.max_gap:.2f} s (wall clock; a PX4 SITL times its stream-loss "
                "timeout on simulation time, so at a speed-up that much shorter)"
            )

    def _wait_vehicle(self, seconds: float) -> None:
        end = self.clock.now() + seconds
        while self.clock.now() < end:
            self._check()
            time.sleep(0.01)

    def _wait_mode(self) -> None:
        deadline = time.monotonic() + self.mode_timeout
        while not is_mode(self.conn.last_heartbeat, "offboard"):
            self._check()
            if time.monotonic() > deadline:
                raise OffboardLost(
                    f"vehicle accepted the offboard mode but reports "
                    f"{mavutil.mode_string_v10(self.conn.last_heartbeat)} after "
                    f"{self.mode_timeout:g} s"
                )
            time.sleep(0.005)

    def _on_message(self, msg: Any) -> None:
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.conn.target:
            return
        kind = msg.get_type()
        if kind == "STATUSTEXT":
            self.vehicle_text = str(msg.text).rstrip("\x00")
        elif kind == "LOCAL_POSITION_NED":
            self.position = (float(msg.x), float(msg.y))
        elif kind == "GLOBAL_POSITION_INT" and self._local_seen is False:
            north, east, _ = self.frame.geodetic_to_ned(msg.lat * 1e-7, msg.lon * 1e-7)
            self.position = (float(north), float(east))
        self._local_seen = self._local_seen or kind == "LOCAL_POSITION_NED"

    def _to_start(self) -> None:
        goal = self.setpoint_at(0.0)
        radius = START_RADIUS * float(self.plan.spec.mission.acceptance_radius)
        end = self.clock.now() + self.start_timeout
        while True:
            self._check(offboard=True)
            pos = self.position
            if pos is not None and math.hypot(pos[0] - goal.north, pos[1] - goal.east) <= radius:
                return
            if self.clock.now() > end:
                where = (
                    "unknown"
                    if pos is None
                    else f"{math.hypot(pos[0] - goal.north, pos[1] - goal.east):.1f} m away"
                )
                raise OffboardLost(
                    f"vehicle did not reach the start point within {self.start_timeout:g} s "
                    f"of vehicle time ({where})"
                )
            time.sleep(0.01)

    def _follow(self) -> None:
        period = 1.0 / self.rate
        self._follow_from = (math.floor(self.clock.now() * self.rate) + 2) * period
        self.result.start_time = self._follow_from
        end = self._follow_from + self.duration
        self.result.end_time = end
        total = max(1, round(self.duration * self.rate))
        while (now := self.clock.now()) < end:
            self._check(offboard=True)
            done = int(np.clip((now - self._follow_from) * self.rate, 0, total))
            report(self.progress, done, total, f"offboard t={self._tau(now):.2f}")
            time.sleep(0.02)
        report(self.progress, total, total, f"offboard t={self._t_last:.2f}")

    def _tau(self, vehicle_seconds: float) -> float:
        start = self._follow_from or vehicle_seconds
        return self._t_first + float(self.frame.to_flow_time(vehicle_seconds - start))

    def _hold(self, best_effort: bool) -> None:
        try:
            self.control.hold(quick=best_effort)
        except LinkError:
            if not best_effort:
                raise

    def run(self) -> OffboardResult:
        """Run the machine to DONE or ABORTED (returns) or FAILED (raises)."""
        if self._own_clock:
            self.clock.attach(self.conn)
        self.conn.add_listener(self._on_message)
        try:
            self._enter(OffboardState.SYNC)
            if not self.clock.wait_ready(max(self.heartbeat_timeout, 1.0)):
                raise VehicleLost(
                    f"{self.conn.url}: the vehicle sends no time-stamped telemetry "
                    "(SYSTEM_TIME, GLOBAL_POSITION_INT)"
                )
            self._start_pump()
            self._enter(OffboardState.PRESTREAM)
            self._wait_vehicle(self.prestream)
            if self.arm and not is_armed(self.conn.last_heartbeat):
                self._enter(OffboardState.ARMING)
                self.control.arm()
            self._check()
            self._enter(OffboardState.REQUEST_OFFBOARD)
            self.control.start_offboard()
            self._wait_mode()
            self._enter(OffboardState.TO_START)
            self._to_start()
            self._enter(OffboardState.FOLLOWING)
            self._follow()
            self._enter(OffboardState.HOLDING)
            self._hold(best_effort=False)
            self._stop_pump()
            self._enter(OffboardState.DONE)
            return self.result
        except (Cancelled, KeyboardInterrupt) as exc:
            self._enter(OffboardState.ABORTING)
            self.result.aborted = str(exc) or "interrupted"
            self._hold(best_effort=True)
            self._stop_pump()
            self._enter(OffboardState.ABORTED)
            if isinstance(exc, KeyboardInterrupt):
                raise
            return self.result
        except BaseException:
            self._enter(OffboardState.ABORTING)
            self._stop_pump()
            self._hold(best_effort=True)  # the vehicle may still hear us
            self._enter(OffboardState.FAILED)
            raise
        finally:
            self._stop_pump()
            self.conn.remove_listener(self._on_message)
            if self._own_clock:
                self.clock.detach()
