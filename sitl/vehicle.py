"""The simulated vehicle: model, modes, commands, mission, offboard and telemetry on one link.

:class:`Vehicle` runs a fixed-step loop on the simulation clock (:mod:`sitl.clock`). It can
run in real time scaled by ``speedup`` (``run()`` blocking, or ``start()`` in a thread, ended by
``stop()``), or be stepped by the caller (``step()``, ``run_for()``) for deterministic tests;
the UDP socket is real either way.

Commands (COMMAND_LONG and COMMAND_INT, each answered by COMMAND_ACK): COMPONENT_ARM_DISARM,
DO_SET_MODE, MISSION_START, DO_CHANGE_SPEED, DO_SET_MISSION_CURRENT, DO_REPOSITION,
DO_PAUSE_CONTINUE, DO_SET_HOME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF (copter),
REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES, SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL;
anything else is MAV_RESULT_UNSUPPORTED. Commands are idempotent: repeating one (as clients do
when an ACK is lost) leaves the vehicle as the first did and gets the same answer.

Link clock: the timeouts that guard the link itself (the mission protocol's 250/1500 ms, the
offboard stream-loss and GUIDED velocity timeouts) measure the link, which runs in real time
whatever the speed-up, so a free-running vehicle (``run()``/``start()``) times them on the
wall clock: a client answering at wall-clock speed works at any ``speedup``. In lockstep, when
stepped by the caller, or with ``link_clock="sim"`` they run on simulation time like everything
else (deterministic tests; fast protocol-timeout tests at a speed-up). Everything else (hold
times, telemetry rates, latency, the physics) is simulation time.

Flow clock (:class:`sitl.clock.FlowClock`): by default *held*: the flow is frozen at its
``t0`` and a disarmed vehicle keeps station at its start (no drift), until the vehicle is
armed in its mission or offboard mode (the mission or the offboard stream starts); then
flow time runs at one unit per ``time_scale`` simulation seconds. ``flow_clock="free"``
runs it from boot (a late start). The vehicle reports it once a second and at the moment
it starts: NAMED_VALUE_FLOAT ``FLOW_T`` (flow time) and ``FLOW_RATE`` (flow-time units per
second of ``time_boot_ms``; 0 while held), NAMED_VALUE_INT ``FLOW_EPOCH`` (the UTC of flow
time 0 in Unix seconds, when known: ``epoch`` or the flow file's own), and SYSTEM_TIME,
whose UTC is then ``epoch + t0 * time_scale`` at boot (else the wall clock at boot) plus
the simulation time (:mod:`dcs_gcs.flow.clock`).

Home is the start position at the origin's altitude (set at boot, moved only by
DO_SET_HOME). The local NED origin is the geographic origin, the domain point (0, 0).

Safety (the failsafe actions are 0 none, 1 warn, 2 hold, 3 RTL; each is a STATUSTEXT too):

- Geofence (:mod:`sitl.fence`, from the uploaded FENCE plan; DO_FENCE_ENABLE turns it off
  and on): a breach, reported in SYS_STATUS (MAV_SYS_STATUS_GEOFENCE health) and
  FENCE_STATUS, triggers ``SIM_FENCE_ACT`` when armed; HOLD holds at the last point that
  was inside the fence, so the vehicle goes back in.
- RTL: an RTL the operator asks for (DO_SET_MODE, SET_MODE, NAV_RETURN_TO_LAUNCH) is
  DENIED when the straight line home (or to the nearest rally point) crosses an exclusion
  or leaves the inclusion; an RTL a failsafe asks for holds instead, with a STATUSTEXT.
- Battery (:mod:`sitl.battery`): at ``SIM_BAT_LOW`` the vehicle does ``SIM_BAT_ACT`` once;
  empty, it gives no thrust (drifts; a copter sinks). Arming is refused at CRITICAL.
- Link loss: once a ground station's HEARTBEAT (type GCS) has been heard, none for
  ``SIM_DLL_T`` seconds of the link clock while armed triggers ``SIM_DLL_ACT`` (once per
  loss; "regained" when heartbeats return; the mode is not changed back).
- GPS: ``SIM_GPS_FIX`` and ``SIM_GPS_SATS`` are reported in GPS_RAW_INT and SYS_STATUS;
  arming is refused without a 3D fix.
"""

from __future__ import annotations

import math
import select
import threading
import time
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.flow import FlowField, GriddedFlow, load_flow
from dcs_gcs.flow.clock import flow_epoch, parse_utc
from dcs_gcs.geo import GeoFrame
from sitl.battery import Battery
from sitl.clock import FlowClock, Pacer, SimClock, physics_step
from sitl.fence import Fence, FenceError, Region
from sitl.link import Link
from sitl.mission_runner import MissionRunner, MissionState, nearest
from sitl.mission_server import AMSL_FRAMES, GLOBAL_FRAMES, Item, MissionServer
from sitl.model import Limits, Setpoint, VehicleModel
from sitl.modes import Behaviour, Mode, ModeTable
from sitl.offboard import OffboardInput, SetpointError, from_global_int, from_local_ned
from sitl.params import ACTION_HOLD, ACTION_NONE, ACTION_RTL, Parameters
from sitl.telemetry import FenceState, Snapshot, Streams, build

M = mavlink
VERTICAL = {"rover": "surface", "boat": "surface", "copter": "air", "sub": "water"}
#: Height above home of a NAV_TAKEOFF without an altitude, metres.
DEFAULT_TAKEOFF_HEIGHT = 2.5
_FORCE_DISARM = 21196


class SitlError(Exception):
    """A SITL configuration that cannot run (the message says what and where)."""

    exit_code = 2


@dataclass
class SitlConfig:
    """Everything the vehicle is started with (the ``dcs-sitl`` options)."""

    connect: str = "udpout:127.0.0.1:14540"
    sysid: int = 1
    compid: int = 1
    autopilot: str = "px4"
    vehicle: str = "boat"
    flow: str = "double-gyre"
    frame: GeoFrame | None = None  #: None: GeoFrame() defaults, or a gridded flow's origin
    start: tuple[float, float] = (0.1, 0.1)  #: domain units
    t0: float = 0.0  #: flow time the flow clock starts from
    #: "held" (frozen at t0 until the mission or the offboard stream starts) or "free"
    flow_clock: str = "held"
    #: UTC (ISO 8601) of flow time 0 (None: the flow file's own, if it has one)
    epoch: str | None = None
    speedup: float = 1.0
    lockstep: bool = False
    #: clock of the link-guarding timeouts when free-running: "wall" or "sim"
    link_clock: str = "wall"
    rate: float = 50.0  #: physics steps per simulated second
    loss: float = 0.0
    latency_ms: float = 0.0  #: one-way, simulation milliseconds
    mission_fault: str | None = None
    mission_fault_result: int = M.MAV_MISSION_ERROR
    #: copies of the final upload MISSION_ACK (None: 3 when ``loss > 0``, else 1)
    ack_copies: int = 1
    signing_key: bytes | None = None
    seed: int | None = None
    params: dict[str, float] = field(default_factory=dict)


def resolve_frame(flow: FlowField, frame: GeoFrame | None) -> GeoFrame:
    """The geographic frame: as given, else a flow file's own (origin, projection, scales
    1: its domain is in metres and seconds), else the :class:`GeoFrame` defaults."""
    if frame is not None:
        return frame
    own = getattr(flow, "frame", None)
    return own if own is not None else GeoFrame()


class Vehicle:
    """One simulated vehicle on one MAVLink link.

    Parameters
    ----------
    config : the options (defaults: PX4 boat on ``udpout:127.0.0.1:14540``).
    flow : a flow field to use instead of loading ``config.flow``.
    """

    def __init__(self, config: SitlConfig | None = None, flow: FlowField | None = None):
        cfg = config or SitlConfig()
        self.config = cfg
        try:
            self.modes = ModeTable(cfg.autopilot, cfg.vehicle)
            self.params = Parameters(cfg.params, on_change=lambda name, value: self._apply())
            self.flow = flow if flow is not None else load_flow(cfg.flow)
            self.frame = resolve_frame(self.flow, cfg.frame)
            if cfg.link_clock not in ("wall", "sim"):
                raise ValueError(f"link clock must be 'wall' or 'sim', got {cfg.link_clock!r}")
            if not (math.isfinite(cfg.speedup) and cfg.speedup > 0):
                raise ValueError(f"speedup must be positive, got {cfg.speedup}")
            for name, value in (("sysid", cfg.sysid), ("compid", cfg.compid)):
                if not 1 <= value <= 255:
                    raise ValueError(f"{name} must be in 1..255, got {value}")
            dt = physics_step(cfg.rate, cfg.speedup, cfg.lockstep)
        except ValueError as exc:
            raise SitlError(str(exc)) from None
        if not self.flow.bounds.contains(*cfg.start):
            b = self.flow.bounds
            raise SitlError(
                f"start {tuple(cfg.start)} is outside the flow domain "
                f"[{b.xmin:g}, {b.xmax:g}] x [{b.ymin:g}, {b.ymax:g}] (use --start X Y)"
            )
        self.vertical = VERTICAL[cfg.vehicle]
        self.rng = np.random.default_rng(cfg.seed)
        self.clock = SimClock(dt)
        self.flow_clock = self._flow_clock(cfg)
        self.limits = Limits()
        self._apply()
        north, east = (float(v) for v in self.frame.domain_to_ned(*cfg.start))
        self.model = VehicleModel(
            self.flow,
            self.frame,
            np.array([north, east, 0.0]),
            cfg.t0,
            self.limits,
            self.vertical,
            clock=self.flow_clock,
        )
        self._set_home(np.array([north, east, 0.0]))
        try:
            self.link = Link(
                cfg.connect,
                cfg.sysid,
                cfg.compid,
                loss=cfg.loss,
                latency=cfg.latency_ms / 1000.0,
                signing_key=cfg.signing_key,
                rng=self.rng,
            )
        except ValueError as exc:
            raise SitlError(str(exc)) from None
        ardupilot = cfg.autopilot == "ardupilot"
        self.streams = Streams()
        self.runner = MissionRunner(self.frame, self.vertical, first_index=1 if ardupilot else 0)
        try:
            self.mission = MissionServer(
                self._send,
                on_plan=self._on_plan,
                on_set_current=self._on_set_current,
                home_item=self._home_item if ardupilot else None,
                fault=cfg.mission_fault,
                fault_result=cfg.mission_fault_result,
                ack_copies=cfg.ack_copies,
            )
        except ValueError as exc:
            self.link.close()
            raise SitlError(str(exc)) from None
        self.offboard = OffboardInput()
        self._wall_link = False  # link timeouts on the wall clock (free-running run())
        self.rally: tuple[np.ndarray, ...] = ()
        self.fence = Fence()
        self.fence_enabled = True
        self.fence_state = FenceState()
        self._last_inside = self.model.position.copy()  # last point inside the fence
        self.battery = Battery(self.params["SIM_BAT_CAP"], self.params["SIM_BAT_START"])
        self._battery_low = False
        self._gcs_heard: float | None = None  # link clock of the last GCS heartbeat
        self._link_lost = False
        self.mode: Mode = self.modes.boot_mode
        self.armed = False
        self.hold_point = self.model.position.copy()
        self.hold_speed: float | None = None
        self._land_point: np.ndarray | None = None
        self._warned: set[str] = set()
        self._rejections_told = 0  # signing rejections reported by STATUSTEXT so far
        self._next_rejection_report = 0.0
        self._after_ack: list = []
        epoch = self.flow_clock.epoch
        boot_utc = time.time() if epoch is None else epoch + cfg.t0 * self.frame.time_scale
        self._unix_start_usec = round(boot_utc * 1e6)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._busy = 0.0
        self._load_window_start = time.monotonic()
        self.load = 0.0
        self.cpu_seconds = 0.0
        self.slips = 0
        self._commands = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm,
            M.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            M.MAV_CMD_MISSION_START: self._cmd_mission_start,
            M.MAV_CMD_DO_CHANGE_SPEED: self._cmd_change_speed,
            M.MAV_CMD_DO_SET_MISSION_CURRENT: self._cmd_set_current,
            M.MAV_CMD_DO_REPOSITION: self._cmd_reposition,
            M.MAV_CMD_DO_PAUSE_CONTINUE: self._cmd_pause_continue,
            M.MAV_CMD_DO_SET_HOME: self._cmd_set_home,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda p, c: self._mode_for(Behaviour.RTL),  # checked
            M.MAV_CMD_NAV_LAND: lambda p, c: self._mode_for(Behaviour.LAND),
            M.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            M.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda p, c: self._cmd_request_message(
                [M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0], c
            ),
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self._cmd_get_interval,
            M.MAV_CMD_DO_FENCE_ENABLE: self._cmd_fence_enable,
        }

    def _flow_clock(self, cfg: SitlConfig) -> FlowClock:
        """The flow clock of the options: ``t0`` inside a finite record, the epoch given or
        the flow file's own."""
        flow = self.flow
        if isinstance(flow, GriddedFlow) and flow.period is None:
            first, last = float(flow.t[0]), float(flow.t[-1])
            if not first <= cfg.t0 <= last:
                raise SitlError(
                    f"flow time t0 = {cfg.t0:g} is outside the flow record [{first:g}, "
                    f"{last:g}] (use --flow-t0 T)"
                )
        try:
            given = cfg.epoch if cfg.epoch is not None else flow_epoch(flow)
            epoch = None if given is None else parse_utc(given)
            return FlowClock(cfg.t0, self.frame.time_scale, cfg.flow_clock, epoch)
        except ValueError as exc:
            raise SitlError(str(exc)) from None

    # public state ------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        """Simulation seconds since start."""
        return self.clock.now

    @property
    def flow_time(self) -> float:
        """The flow time now (the flow clock's)."""
        return self.model.flow_time(self.clock.now)

    @property
    def position_domain(self) -> tuple[float, float]:
        """The vehicle's position in domain units ``(x, y)``."""
        x, y = self.frame.ned_to_domain(self.model.position[0], self.model.position[1])
        return float(x), float(y)

    @property
    def local_address(self) -> tuple[str, int]:
        """(host, port) of the vehicle's UDP socket."""
        return self.link.local_address

    def stats(self) -> dict[str, float]:
        """Counters: simulation time, steps, clock slips, CPU seconds, link packets."""
        s = self.link.stats
        return {
            "sim_time": self.clock.now,
            "steps": self.clock.steps,
            "slips": self.slips,
            "cpu_seconds": self.cpu_seconds,
            "load": self.load,
            "received": s.received,
            "sent": s.sent,
            "dropped_in": s.dropped_in,
            "dropped_out": s.dropped_out,
            "rejected_unsigned": s.rejected_unsigned,
            "rejected_bad_signature": s.rejected_bad_signature,
        }

    # running -----------------------------------------------------------------------
    def step(self) -> None:
        """One physics step: read the link, guide, move, time out, send telemetry."""
        started = time.perf_counter()
        now = self.clock.now
        self._service(now)
        self._supervise()
        self._watch_flow_clock(now)
        setpoint = self._guidance(now) if self.armed and not self.battery.empty else None
        moored = self.flow_clock.held and not self.armed  # the flow waits: so does it
        self.model.step(now, self.clock.dt, setpoint, moored)
        self._draw_battery(self.clock.dt)
        self._watch_fence()
        self.clock.tick()
        now = self.clock.now
        self.mission.tick(self._link_now())
        self._telemetry(now)
        self.link.flush(now)
        self._busy += time.perf_counter() - started

    def run_for(self, seconds: float) -> None:
        """Step (without pacing) until ``seconds`` more of simulation time have passed."""
        end = self.clock.steps + round(seconds / self.clock.dt)
        while self.clock.steps < end:
            self.step()

    def run(self, duration: float | None = None) -> None:
        """Run paced at ``speedup`` times real time until :meth:`stop` (or until
        ``duration`` simulation seconds have passed)."""
        pacer = Pacer(self.config.speedup, self.config.lockstep)
        pacer.anchor(self.clock.now)
        self._wall_link = not self.config.lockstep and self.config.link_clock == "wall"
        cpu0 = time.thread_time()
        self._send_heartbeat()
        try:
            while not self._stop.is_set():
                if duration is not None and self.clock.now >= duration:
                    break
                deadline = pacer.next_step(self.clock.now + self.clock.dt, self.clock.dt)
                while not self._stop.is_set():
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        break
                    ready, _, _ = select.select([self.link], [], [], min(remaining, 0.05))
                    if ready:
                        self._service(self.clock.now)
                pacer.step_started()
                self.step()
                pacer.check_lag(self.clock.now)
                self.slips = pacer.slips
                self._update_load()
        finally:
            self._wall_link = False
            self.cpu_seconds += time.thread_time() - cpu0

    def _link_now(self) -> float:
        """Seconds on the link clock (see the module docstring)."""
        return time.monotonic() if self._wall_link else self.clock.now

    def start(self) -> Vehicle:
        """Run in a daemon thread; returns self."""
        if self._thread is not None:
            raise RuntimeError("vehicle already started")
        self._thread = threading.Thread(target=self.run, name="dcs-sitl", daemon=True)
        self._thread.start()
        return self

    def request_stop(self) -> None:
        """Ask a running loop to end after its current step (safe from signal handlers)."""
        self._stop.set()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the loop (and its thread) and close the socket."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        self.link.close()

    def __enter__(self) -> Vehicle:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _update_load(self) -> None:
        elapsed = time.monotonic() - self._load_window_start
        if elapsed >= 1.0:
            self.load = self._busy / elapsed
            self._busy = 0.0
            self._load_window_start = time.monotonic()

    # link --------------------------------------------------------------------------
    def _send(self, msg, copies: int = 1) -> None:
        self.link.send(msg, self.clock.now, copies)

    def statustext(self, severity: int, text: str) -> None:
        self._send(M.MAVLink_statustext_message(severity, text[:50].encode(), 0, 0))

    def _warn_once(self, text: str) -> None:
        if text not in self._warned:
            self._warned.add(text)
            self.statustext(M.MAV_SEVERITY_WARNING, text)

    def _service(self, now: float) -> None:
        for msg in self.link.receive(now):
            self._dispatch(msg, now)
        self._report_rejections(now)
        self.link.flush(now)

    def _report_rejections(self, now: float) -> None:
        """A STATUSTEXT with the signing rejection counts when they grew (at most one a
        simulated second), so a ground station learns why it is not being heard."""
        s = self.link.stats
        total = s.rejected_unsigned + s.rejected_bad_signature
        if total > self._rejections_told and now >= self._next_rejection_report:
            self._rejections_told = total
            self._next_rejection_report = now + 1.0
            self.statustext(
                M.MAV_SEVERITY_WARNING,
                f"Rejected {s.rejected_unsigned} unsigned, "
                f"{s.rejected_bad_signature} wrongly signed msgs",
            )

    def _dispatch(self, msg, now: float) -> None:
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.config.sysid):
            return
        if getattr(msg, "target_component", 0) not in (0, self.config.compid):
            return
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            params = [msg.param1, msg.param2, msg.param3, msg.param4]
            params += [msg.param5, msg.param6, msg.param7]
            self._command(msg, msg.command, params, None)
        elif kind == "COMMAND_INT":
            params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z]
            self._command(msg, msg.command, params, int(msg.frame))
        elif kind in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            self._on_setpoint(msg, now)
        elif kind == "SET_MODE":
            if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                self._set_mode(self.modes.by_number(int(msg.custom_mode)))
        elif kind == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS:
                self._on_gcs_heartbeat()
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                self._send(M.MAVLink_timesync_message(self.clock.time_usec * 1000, msg.ts1))
        elif self.mission.handle(msg, self._link_now()):
            pass
        else:
            self.params.handle(msg, self._send, self.statustext)

    # commands ----------------------------------------------------------------------
    def _command(self, msg, command: int, params: list[float], frame: int | None) -> None:
        handler = self._commands.get(command)
        self._after_ack = []
        result = M.MAV_RESULT_UNSUPPORTED if handler is None else handler(params, frame)
        ack = M.MAVLink_command_ack_message(
            command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        self._send(ack)
        for follow in self._after_ack:
            self._send(follow)
        self._after_ack = []

    def _location(self, params, frame: int | None) -> tuple[float, float, float] | None:
        """(lat, lon, alt AMSL) of a command's params 5-7, or None if not given."""
        x, y, z = params[4], params[5], params[6]
        if frame is not None:  # COMMAND_INT: x, y in 1e-7 degrees
            if frame not in GLOBAL_FRAMES or (x == 0 and y == 0):
                return None
            lat, lon = x * 1e-7, y * 1e-7
            relative = frame not in AMSL_FRAMES
        else:
            if not (math.isfinite(x) and math.isfinite(y)) or (x == 0 and y == 0):
                return None
            lat, lon, relative = float(x), float(y), False
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return None
        if not math.isfinite(z):
            return lat, lon, math.nan
        return lat, lon, (self.home_alt + z) if relative else float(z)

    def _to_ned(self, lat: float, lon: float, alt: float) -> np.ndarray:
        """NED point of a location (NaN altitude: the vehicle's current depth)."""
        north, east, _ = self.frame.geodetic_to_ned(lat, lon, self.frame.alt)
        if self.vertical == "surface":
            down = 0.0
        elif not math.isfinite(alt):
            down = float(self.model.position[2])
        else:
            down = self.frame.alt - alt
        return np.array([float(north), float(east), down])

    def _cmd_arm(self, p, frame) -> int:
        if p[0] == 1:
            if not self.armed:
                refusal = self._prearm_problem()
                if refusal is not None:
                    self.statustext(M.MAV_SEVERITY_CRITICAL, f"Arming denied: {refusal}")
                    return M.MAV_RESULT_DENIED
                self.armed = True
                self.hold_point = self.model.position.copy()
                self.statustext(M.MAV_SEVERITY_INFO, "Armed by external command")
                self._send_heartbeat()
            return M.MAV_RESULT_ACCEPTED
        if p[0] == 0:
            if self.armed:
                airborne = self.vertical == "air" and self.model.position[2] < -0.1
                if airborne and p[1] != _FORCE_DISARM:
                    return M.MAV_RESULT_DENIED
                self._disarm()
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_DENIED

    def _prearm_problem(self) -> str | None:
        """Why the vehicle may not arm now, or None."""
        if self.params["SIM_GPS_FIX"] < M.GPS_FIX_TYPE_3D_FIX:
            return "no 3D GPS fix"
        low = self.params["SIM_BAT_LOW"]
        if self.battery.reading(low).charge_state >= M.MAV_BATTERY_CHARGE_STATE_CRITICAL:
            return f"battery critical ({self.battery.remaining:.0%})"
        return None

    def _disarm(self) -> None:
        self.armed = False
        self.runner.pause()
        self.statustext(M.MAV_SEVERITY_INFO, "Disarmed")
        self._send_heartbeat()

    def _cmd_set_mode(self, p, frame) -> int:
        return self._set_mode(self.modes.from_command(p[0], p[1], p[2]))

    def _mode_for(self, behaviour: Behaviour) -> int:
        return self._set_mode(self.modes.for_behaviour(behaviour))

    def _set_mode(self, mode: Mode | None) -> int:
        if mode is None:
            return M.MAV_RESULT_DENIED
        if mode == self.mode:
            return M.MAV_RESULT_ACCEPTED
        behaviour = mode.behaviour
        if behaviour is Behaviour.RTL:
            blocked = self.rtl_crossings()
            if blocked:
                self.statustext(
                    M.MAV_SEVERITY_CRITICAL, f"RTL denied: {blocked[0].label} in the way"
                )
                return M.MAV_RESULT_DENIED
        px4 = self.modes.autopilot == "px4"
        streaming = self.offboard.fresh(self._link_now(), self.params["SIM_OFF_LOSS_T"])
        if behaviour is Behaviour.OFFBOARD and px4 and not streaming:
            self.statustext(M.MAV_SEVERITY_WARNING, "Offboard denied: no setpoint stream")
            return M.MAV_RESULT_DENIED
        if self.mode.behaviour is Behaviour.MISSION:
            self.runner.pause()
        position = self.model.position.copy()
        if behaviour is Behaviour.HOLD:
            self.hold_point, self.hold_speed = position, None
        elif behaviour is Behaviour.OFFBOARD and not px4:
            self.offboard.clear()
            self.hold_point, self.hold_speed = position, None
        elif behaviour is Behaviour.RTL:
            self._land_point = None
        elif behaviour is Behaviour.LAND:
            self._land_point = position
        self.mode = mode
        self._send_heartbeat()
        return M.MAV_RESULT_ACCEPTED

    def _cmd_mission_start(self, p, frame) -> int:
        runner = self.runner
        if runner.state is MissionState.NO_MISSION:
            return M.MAV_RESULT_DENIED
        first = int(p[0]) if math.isfinite(p[0]) else 0
        in_mission = self.mode.behaviour is Behaviour.MISSION
        if first > 0 and not (in_mission and runner.current == first):
            if not runner.set_current(first):
                return M.MAV_RESULT_DENIED
            self._send_mission_current()
        elif runner.state is MissionState.COMPLETE:
            runner.set_current(runner.first_index)
            self._send_mission_current()
        return self._mode_for(Behaviour.MISSION)

    def _cmd_change_speed(self, p, frame) -> int:
        speed = p[1]
        if speed == -1:
            return M.MAV_RESULT_ACCEPTED
        if speed == -2:
            self.runner.speed = self.hold_speed = None
            return M.MAV_RESULT_ACCEPTED
        if not (math.isfinite(speed) and speed > 0):
            return M.MAV_RESULT_DENIED
        self.runner.speed = float(speed)
        self.hold_speed = float(speed)
        return M.MAV_RESULT_ACCEPTED

    def _cmd_set_current(self, p, frame) -> int:
        seq = int(p[0]) if math.isfinite(p[0]) else -1
        ok = self.runner.set_current(seq)
        self._send_mission_current()
        return M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED

    def _cmd_reposition(self, p, frame) -> int:
        where = self._location(p, frame)
        if where is None:
            return M.MAV_RESULT_DENIED
        result = self._mode_for(Behaviour.HOLD)
        if result == M.MAV_RESULT_ACCEPTED:
            self.hold_point = self._to_ned(*where)
            self.hold_speed = float(p[0]) if math.isfinite(p[0]) and p[0] > 0 else None
        return result

    def _cmd_pause_continue(self, p, frame) -> int:
        if p[0] == 0:
            if self.mode.behaviour is Behaviour.HOLD:
                return M.MAV_RESULT_ACCEPTED
            return self._mode_for(Behaviour.HOLD)
        return self._mode_for(Behaviour.MISSION)

    def _cmd_set_home(self, p, frame) -> int:
        if p[0] == 1:
            home = self.model.position.copy()
        else:
            where = self._location(p, frame)
            if where is None:
                return M.MAV_RESULT_DENIED
            home = self._to_ned(*where)
        if self.vertical == "surface":
            home[2] = 0.0
        self._set_home(home)
        self._after_ack.append(build(M.MAVLINK_MSG_ID_HOME_POSITION, self.snapshot()))
        return M.MAV_RESULT_ACCEPTED

    def _cmd_takeoff(self, p, frame) -> int:
        if self.vertical != "air":
            return M.MAV_RESULT_UNSUPPORTED
        if not self.armed:
            return M.MAV_RESULT_DENIED
        alt = p[6]
        height = (alt - self.home_alt) if math.isfinite(alt) else DEFAULT_TAKEOFF_HEIGHT
        if height <= 0:
            return M.MAV_RESULT_DENIED
        result = self._mode_for(Behaviour.HOLD)
        if result == M.MAV_RESULT_ACCEPTED:
            self.hold_point = self.model.position.copy()
            self.hold_point[2] = float(self.home[2]) - height
        return result

    def _cmd_fence_enable(self, p, frame) -> int:
        if p[0] not in (0, 1):
            return M.MAV_RESULT_DENIED
        self.fence_enabled = bool(p[0])
        if not self.fence_enabled:
            self.fence_state = self.fence_state.cleared()
        return M.MAV_RESULT_ACCEPTED

    def _cmd_request_message(self, p, frame) -> int:
        msg_id = int(p[0]) if math.isfinite(p[0]) else -1
        if not self.streams.available(msg_id):
            return M.MAV_RESULT_DENIED
        msg = build(msg_id, self.snapshot())
        if msg is None:  # e.g. FENCE_STATUS without a fence
            return M.MAV_RESULT_DENIED
        self._after_ack.extend(msg if isinstance(msg, tuple) else (msg,))
        return M.MAV_RESULT_ACCEPTED

    def _cmd_set_interval(self, p, frame) -> int:
        msg_id = int(p[0]) if math.isfinite(p[0]) else -1
        ok = self.streams.set_interval(msg_id, float(p[1]), self.clock.now)
        return M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED

    def _cmd_get_interval(self, p, frame) -> int:
        msg_id = int(p[0]) if math.isfinite(p[0]) else -1
        if not self.streams.available(msg_id):
            return M.MAV_RESULT_DENIED
        interval = self.streams.interval_us(msg_id)
        self._after_ack.append(M.MAVLink_message_interval_message(msg_id, interval))
        return M.MAV_RESULT_ACCEPTED

    # setpoints, mission callbacks ----------------------------------------------------
    def _on_setpoint(self, msg, now: float) -> None:
        if self.modes.autopilot == "ardupilot" and self.mode.behaviour is not Behaviour.OFFBOARD:
            return
        try:
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                setpoint = from_local_ned(msg, self.model.position, self.model.yaw)
            else:
                setpoint = from_global_int(msg, self.frame, self.home_alt)
        except SetpointError as exc:
            self._warn_once(str(exc))
            return
        self.offboard.accept(setpoint, self._link_now())

    def _on_plan(self, mission_type: int, items: list[Item]) -> None:
        if mission_type == M.MAV_MISSION_TYPE_MISSION:
            self.runner.load(items)
            self._send_mission_current()
        elif mission_type == M.MAV_MISSION_TYPE_RALLY:
            self.rally = tuple(self._to_ned(i.lat, i.lon, self._item_alt(i)) for i in items)
        elif mission_type == M.MAV_MISSION_TYPE_FENCE:
            try:
                self.fence = Fence.from_items(items, self._fence_ned)
            except FenceError as exc:  # the upload checks the items: not expected here
                self.fence = Fence()
                self._warn_once(str(exc))
            self.fence_state = self.fence_state.cleared()
            self._last_inside = self.model.position.copy()

    def _fence_ned(self, lat: float, lon: float) -> tuple[float, float]:
        north, east, _ = self.frame.geodetic_to_ned(lat, lon, self.frame.alt)
        return float(north), float(east)

    def _item_alt(self, item: Item) -> float:
        return item.z if item.frame in AMSL_FRAMES else self.home_alt + item.z

    def _on_set_current(self, seq: int) -> None:
        self.runner.set_current(seq)
        self._send_mission_current()

    def _home_item(self) -> Item:
        """ArduPilot's mission item 0: the home position."""
        return Item(
            0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
            round(self.home_lat * 1e7), round(self.home_lon * 1e7), float(self.home_alt),
        )  # fmt: skip

    def _set_home(self, home: np.ndarray) -> None:
        self.home = np.array(home, dtype=float)
        lat, lon, alt = self.frame.ned_to_geodetic(home[0], home[1], home[2])
        self.home_lat, self.home_lon, self.home_alt = float(lat), float(lon), float(alt)

    def _apply(self) -> None:
        """Copy the parameters into the controller limits."""
        p, lim = self.params, self.limits
        lim.cruise_speed = p["SIM_CRUISE_SPD"]
        lim.max_speed = p["SIM_MAX_SPD"]
        lim.max_accel = p["SIM_MAX_ACC"]
        lim.pos_gain = p["SIM_POS_P"]
        lim.max_climb = p["SIM_MAX_VZ"]

    # failsafes ---------------------------------------------------------------------
    def _supervise(self) -> None:
        """PX4 offboard rule (a lost setpoint stream in OFFBOARD switches to HOLD) and the
        ground-station link-loss failsafe."""
        self._watch_link()
        if self.mode.behaviour is not Behaviour.OFFBOARD or self.modes.autopilot != "px4":
            return
        if not self.offboard.fresh(self._link_now(), self.params["SIM_OFF_LOSS_T"]):
            self._set_mode(self.modes.for_behaviour(Behaviour.HOLD))
            self.statustext(M.MAV_SEVERITY_WARNING, "Offboard signal lost, switching to Hold")

    def failsafe(self, action: int, reason: str, hold_at: np.ndarray | None = None) -> None:
        """Do a failsafe ``action`` (0 none, 1 warn, 2 hold, 3 RTL) because of ``reason``.

        Disarmed, only the warning is sent. HOLD holds at ``hold_at`` (default: here). An
        RTL whose straight way home crosses the fence holds instead (and says so). Texts are
        kept within STATUSTEXT's 50 characters.
        """
        action = int(action)
        if action == ACTION_NONE:
            return
        if not self.armed or action not in (ACTION_HOLD, ACTION_RTL):
            self.statustext(M.MAV_SEVERITY_WARNING, reason)
            return
        if action == ACTION_RTL:
            blocked = self.rtl_crossings()
            if not blocked:
                self.statustext(M.MAV_SEVERITY_CRITICAL, f"{reason}: RTL")
                self._set_mode(self.modes.for_behaviour(Behaviour.RTL))
                return
            self.statustext(M.MAV_SEVERITY_CRITICAL, f"RTL blocked: {blocked[0].label} in the way")
        self.statustext(M.MAV_SEVERITY_CRITICAL, f"{reason}: Hold")
        self._set_mode(self.modes.for_behaviour(Behaviour.HOLD))
        point = self.model.position if hold_at is None else hold_at
        self.hold_point, self.hold_speed = np.array(point, dtype=float), None

    def rtl_crossings(self) -> list[Region]:
        """Fence regions the straight line to home (or the nearest rally point) violates."""
        if not (self.fence and self.fence_enabled):
            return []
        target = nearest(self.model.position, self.home, self.rally)
        return self.fence.crossings(self.model.position, target)

    def _watch_fence(self) -> None:
        """Breach bookkeeping after a step; the fence action when a breach begins."""
        if not (self.fence and self.fence_enabled):
            return
        region = self.fence.breach(self.model.position)
        if region is None:
            self._last_inside = self.model.position.copy()
            if self.fence_state.breached:
                self.fence_state = self.fence_state.cleared()
                self.statustext(M.MAV_SEVERITY_INFO, "Geofence: back inside")
            return
        if self.fence_state.breached:
            return
        self.fence_state = self.fence_state.breach(self.clock.time_usec // 1000)
        # hold a little back from the breach: the last point inside, SIM_ACC_RAD further in
        back = self._last_inside - self.model.position
        size = float(np.hypot(*back[:2]))
        hold = self._last_inside.copy()
        if size > 1e-9:
            hold[:2] += back[:2] / size * self.params["SIM_ACC_RAD"]
        self.failsafe(self.params["SIM_FENCE_ACT"], f"Geofence breach: {region.label}", hold)

    def _draw_battery(self, dt: float) -> None:
        p = self.params
        own = float(np.hypot(*self.model.own_velocity[:2]))
        airborne = self.vertical == "air" and self.model.position[2] < -0.1
        was_empty = self.battery.empty
        power = Battery.draw(
            p["SIM_BAT_IDLE"], p["SIM_BAT_DRAG"], p["SIM_BAT_HOVER"], own, self.armed, airborne
        )
        self.battery.step(dt, power)
        if not self._battery_low and self.battery.remaining <= p["SIM_BAT_LOW"]:
            self._battery_low = True
            self.failsafe(p["SIM_BAT_ACT"], f"Low battery: {self.battery.remaining:.0%} left")
        if self.battery.empty and not was_empty:
            self.statustext(M.MAV_SEVERITY_EMERGENCY, "Battery empty: no thrust")

    def _on_gcs_heartbeat(self) -> None:
        self._gcs_heard = self._link_now()
        if self._link_lost:
            self._link_lost = False
            self.statustext(M.MAV_SEVERITY_INFO, "GCS link regained")

    def _watch_link(self) -> None:
        if self._gcs_heard is None or self._link_lost or not self.armed:
            return
        if self._link_now() - self._gcs_heard > self.params["SIM_DLL_T"]:
            self._link_lost = True
            self.failsafe(self.params["SIM_DLL_ACT"], "GCS link lost")

    def _watch_flow_clock(self, now: float) -> None:
        """Start a held flow clock when the mission or the offboard stream starts (armed in
        the mission or offboard mode), and say so at once."""
        starts = self.mode.behaviour in (Behaviour.MISSION, Behaviour.OFFBOARD)
        if self.armed and starts and self.flow_clock.release(now):
            self.statustext(M.MAV_SEVERITY_INFO, f"Flow clock started at t={self.flow_time:.6g}")
            self._send_built(build(M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, self.snapshot()))

    # guidance ----------------------------------------------------------------------
    def _guidance(self, now: float) -> Setpoint | None:
        behaviour = self.mode.behaviour
        if behaviour is Behaviour.MANUAL:
            return None
        if behaviour is Behaviour.HOLD:
            return Setpoint(position=self.hold_point, speed=self.hold_speed)
        if behaviour is Behaviour.MISSION:
            return self._mission_guidance(now)
        if behaviour is Behaviour.OFFBOARD:
            return self._offboard_guidance(now)
        if behaviour is Behaviour.RTL:
            return self._rtl_guidance()
        return self._land_guidance(self._land_point)

    def _mission_guidance(self, now: float) -> Setpoint:
        guidance, events = self.runner.update(
            now, self.model.position, self.home, self.params["SIM_ACC_RAD"], self.rally
        )
        for seq in events.reached:
            self._send(M.MAVLink_mission_item_reached_message(seq))
        if events.current_changed or events.reached:
            self._send_mission_current()
        for text in events.messages:
            self.statustext(M.MAV_SEVERITY_INFO, text)
        if events.landed:
            self._disarm()
        return Setpoint(position=guidance.position, speed=guidance.speed, through=guidance.through)

    def _offboard_guidance(self, now: float) -> Setpoint:
        sp = self.offboard.setpoint
        velocity_only = sp is not None and sp.position is None
        expired = self._link_now() - self.offboard.received_at > self.params["SIM_GUID_VEL_T"]
        if self.modes.autopilot == "ardupilot" and velocity_only and expired:
            self.offboard.clear()
            self.hold_point, self.hold_speed = self.model.position.copy(), None
            sp = None
        if sp is None:
            return Setpoint(position=self.hold_point, speed=self.hold_speed)
        return Setpoint(sp.position, sp.velocity, self.limits.max_speed, sp.yaw)

    def _rtl_guidance(self) -> Setpoint:
        if self._land_point is not None:
            return self._land_guidance(self._land_point)
        target = nearest(self.model.position, self.home, self.rally)
        target[2] = math.nan
        if math.hypot(*(target[:2] - self.model.position[:2])) <= self.params["SIM_ACC_RAD"]:
            self._land_point = target  # arrived: land (copter), surface (sub) or stay here
        return Setpoint(position=target, speed=self.runner.speed)

    def _land_guidance(self, point: np.ndarray | None) -> Setpoint:
        """Stop at ``point``; a copter descends and disarms, a sub surfaces."""
        if point is None:
            point = self._land_point = self.model.position.copy()
        target = np.array([point[0], point[1], 0.0])
        if self.vertical == "air" and self.model.position[2] > -0.05:
            self._disarm()
        return Setpoint(position=target, speed=self.runner.speed)

    # telemetry ---------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """The current state as telemetry sees it (flow measured with sensor noise)."""
        p = self.model.position
        now = self.clock.now
        lat, lon, alt = self.frame.ned_to_geodetic(p[0], p[1], p[2])
        vn, ve = self.model.flow_ned(float(p[0]), float(p[1]), now)
        sigma = self.params["SIM_FLOW_NOISE"]
        if sigma > 0:
            noise = self.rng.normal(0.0, sigma, 2)
            vn, ve = vn + float(noise[0]), ve + float(noise[1])
        runner = self.runner
        landed = M.MAV_LANDED_STATE_ON_GROUND
        if self.vertical == "air" and p[2] < -0.1:
            landed = M.MAV_LANDED_STATE_IN_AIR
        return Snapshot(
            time_usec=self.clock.time_usec,
            position=p.copy(),
            velocity=self.model.ground_velocity.copy(),
            yaw=self.model.yaw,
            yaw_rate=self.model.yaw_rate,
            lat=float(lat),
            lon=float(lon),
            alt=float(alt),
            relative_alt=float(alt) - self.home_alt,
            home_lat=self.home_lat,
            home_lon=self.home_lon,
            home_alt=self.home_alt,
            home_position=self.home.copy(),
            origin=(self.frame.lat, self.frame.lon, self.frame.alt),
            time_unix_usec=self._unix_start_usec + self.clock.time_usec,
            sysid=self.config.sysid,
            mav_type=self.modes.mav_type,
            autopilot=self.modes.mav_autopilot,
            base_mode=self.modes.base_mode(self.mode, self.armed),
            custom_mode=self.mode.custom_mode,
            armed=self.armed,
            landed_state=landed,
            mission_seq=runner.current,
            mission_total=runner.total,
            mission_state=int(runner.state),
            flow=(vn, ve),
            flow_sigma=sigma,
            load=self.load,
            battery=self.battery.reading(self.params["SIM_BAT_LOW"]),
            gps_fix=int(self.params["SIM_GPS_FIX"]),
            gps_sats=int(self.params["SIM_GPS_SATS"]),
            fence_present=bool(self.fence),
            fence_enabled=self.fence_enabled,
            fence=self.fence_state,
            flow_time=self.flow_time,
            flow_rate=self.flow_clock.rate,
            flow_epoch=self.flow_clock.epoch,
        )

    def _telemetry(self, now: float) -> None:
        due = self.streams.due(now)
        if not due:
            return
        snap = self.snapshot()
        for msg_id in due:
            self._send_built(build(msg_id, snap))

    def _send_built(self, built) -> None:
        """Send what :func:`sitl.telemetry.build` made: a message, several, or none."""
        for msg in built if isinstance(built, tuple) else (built,):
            if msg is not None:
                self._send(msg)

    def _send_heartbeat(self) -> None:
        self._send(build(M.MAVLINK_MSG_ID_HEARTBEAT, self.snapshot()))

    def _send_mission_current(self) -> None:
        self._send(build(M.MAVLINK_MSG_ID_MISSION_CURRENT, self.snapshot()))
