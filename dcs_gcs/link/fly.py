"""Fly a plan: upload or stream it, arm, run it to the end, record everything.

:func:`fly` opens the link (recording every packet in and out to a ``.tlog``, flushed as
it goes), then in ``mode="mission"`` uploads the plan's mission (verified by download),
arms, starts it and follows MISSION_CURRENT / MISSION_ITEM_REACHED (pymavlink) or MAVSDK's
mission progress until the last item is reached; in ``mode="offboard"`` it runs the
:class:`~dcs_gcs.link.offboard.OffboardStreamer`. The vehicle is left in HOLD at the end
and on an operator stop. Flow samples and the track are collected live, in flow time by the
vehicle's flow clock (:mod:`dcs_gcs.link.samples`; a vehicle without one: UTC for a plan
with an epoch, else ``t0 + s / time_scale`` from its boot). The track's offset from the
plan is measured in plan-aligned time: the vehicle second at which the plan's first time
was flown (``start_time``: when a mission's start item was reached, or when offboard
following began) is flow time ``t0``.

**Start on time** (:mod:`dcs_gcs.link.flow_clock`): before anything is sent, and again just
before the start on a clock that runs, the flow time at the start is checked against the
plan's ``t0`` (``start_tolerance`` seconds, default ``mission.start_tolerance``). Off
schedule, ``schedule(check)`` decides: ``"wait"`` (early on a running clock: count down to
the scheduled start), a :class:`~dcs_gcs.plan.Plan` (the plan re-timed to the flow time at
the start: flown instead), ``"go"`` (fly off schedule, flagged); anything else, or no
``schedule``, raises :class:`~dcs_gcs.link.flow_clock.OffSchedule` (exit code 4) with the
offset. The result and the sidecar say which (``schedule``), the flight's flow window, its
epoch (a plan without one gets the UTC of its start) and each sensing waypoint's arrival
against the plan's schedule; the progress line shows the flow time and the last arrival.

Before anything is sent, the plan's mission is built for the vehicle that answered (a
copter's HEARTBEAT type gets the NAV_TAKEOFF) and checked against the plan's geofence
(:func:`dcs_gcs.mission.fence.prepare_mission`: a mission whose legs cross a keep-out, the
land or the domain's edge raises :class:`~dcs_gcs.mission.fence.FenceViolation`). Then
``confirm(summary)``, if given, is asked (False: :class:`~dcs_gcs.errors.Cancelled`,
nothing sent); then the fence is uploaded and verified (unless ``fence=False`` or
``mission.fence = false``), in both modes.

Next to the log, ``LOG.json`` records the flight (mode, backend, ``start_time``, result,
the flow clock: its source, the rate breakpoints, the epoch, the schedule) for ``dcs-gcs
reconstruct``; :func:`flight_start` finds the start in a log without it.

A vehicle that stops answering raises :class:`~dcs_gcs.link.offboard.VehicleLost` (a
:class:`~dcs_gcs.errors.LinkError` naming the link and the vehicle) after HOLD was tried;
one that leaves its mission mode by itself (a failsafe: geofence, battery, link loss)
raises :class:`MissionInterrupted` with the mode and its latest STATUSTEXTs; the log is
closed and kept either way.
"""

from __future__ import annotations

import collections
import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs import jsonfile
from dcs_gcs.errors import Cancelled, DcsError, LinkError, shown
from dcs_gcs.flow import FlowSamples, Track
from dcs_gcs.link.commands import PymavlinkControl, is_armed, is_mode
from dcs_gcs.link.connection import MavConnection, mavlink, mavutil, parse_target
from dcs_gcs.link.flow_clock import FlightClock, OffSchedule, StartCheck, check_start
from dcs_gcs.link.mission_client import MissionClient
from dcs_gcs.link.offboard import (
    DEFAULT_RATE,
    HEARTBEAT_TIMEOUT,
    OffboardStreamer,
    VehicleClock,
    VehicleLost,
)
from dcs_gcs.link.samples import SampleExtractor, SampleRecorder
from dcs_gcs.link.tlog import read_tlog
from dcs_gcs.plan import Plan, track_offset
from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.spec import read_typed, type_problem

MODES = ("mission", "offboard")
BACKENDS = ("pymavlink", "mavsdk")
#: A mission must finish within this many times its planned duration (plus MISSION_SLACK s).
MISSION_TIME_FACTOR = 3.0
MISSION_SLACK = 60.0
_MISSION_COMPLETE = 5  # MISSION_CURRENT.mission_state
#: A logged setpoint's own stamp is the vehicle's clock if within this of the vehicle's.
SETPOINT_CLOCK_TOLERANCE = 2.0
#: Wall seconds from the last start check to the vehicle's start (arming, mode, start).
START_LEAD = 0.3
#: Vehicle seconds ``fly`` waits for the vehicle's flow clock (it sends it once a second).
FLOW_CLOCK_WAIT = 1.5
#: What ``schedule(check)`` may answer (besides a re-timed Plan).
SCHEDULE_ACTIONS = ("wait", "go", "refuse")


@dataclass
class FlightResult:
    """What a flight did.

    ``upload`` (mission mode) the upload summary; ``offboard`` (offboard mode) the
    streamer's; ``start_time`` / ``end_time`` vehicle seconds at the plan's first time and
    at the end; ``speedup`` the vehicle clock's rate against the wall clock; ``samples`` and
    ``track`` (see the module docstring for their time); ``reached`` mission items reached
    of ``items``; ``aborted`` the reason of an operator stop; ``offset_mean`` /
    ``offset_max`` the track's distance (metres) from the planned position at the same
    plan-aligned time.
    """

    mode: str
    via: str
    log: Path | None
    seconds: float = 0.0
    start_time: float | None = None
    end_time: float | None = None
    speedup: float | None = None
    upload: dict[str, Any] | None = None
    offboard: dict[str, Any] | None = None
    reached: int = 0
    items: int = 0
    aborted: str | None = None
    samples: FlowSamples | None = None
    track: Track | None = None
    offset_mean: float | None = None
    offset_max: float | None = None
    states: list[str] = field(default_factory=list)
    fence: dict[str, Any] | None = None
    warnings: list[str] = field(default_factory=list)
    plan: Plan | None = None
    schedule: dict[str, Any] = field(default_factory=dict)
    flow_window: tuple[float, float] | None = None
    arrivals: list[Any] = field(default_factory=list)
    epoch: str | None = None
    clock: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "via": self.via,
            "log": None if self.log is None else str(self.log),
            "seconds": self.seconds,
            "start_time": self.start_time,
            "end_time": self.end_time,
            "speedup": self.speedup,
            "upload": self.upload,
            "offboard": self.offboard,
            "reached": self.reached,
            "items": self.items,
            "aborted": self.aborted,
            "samples": 0 if self.samples is None else len(self.samples),
            "track": 0 if self.track is None else len(self.track),
            "offset_mean": self.offset_mean,
            "offset_max": self.offset_max,
            "fence": self.fence,
            "warnings": list(self.warnings),
            "schedule": dict(self.schedule),
            "flow_window": None if self.flow_window is None else list(self.flow_window),
            "plan_window": None if self.plan is None else list(self.plan.window),
            "arrivals": [a.to_dict() for a in self.arrivals],
            "epoch": self.epoch,
        }


def sidecar_path(log: str | Path) -> Path:
    """``LOG.json`` for ``LOG``."""
    log = Path(log)
    return log.with_name(log.name + ".json")


#: The sidecar's keys and their types (all may be null): the flight's mode and backend, its
#: start and end in vehicle seconds, the plan's first time, the vehicle's clock speed-up and
#: why it was aborted.
SIDECAR_KEYS: dict[str, Any] = {
    "mode": str | None,
    "via": str | None,
    "start_time": float | None,
    "end_time": float | None,
    "t0": float | None,
    "speedup": float | None,
    "aborted": str | None,
    "plan_file": str | None,
}
#: Largest sidecar read (bytes; ours are about 200).
SIDECAR_MAX_BYTES = 2**16


def read_sidecar(log: str | Path) -> dict[str, Any] | None:
    """The sidecar of ``log`` (None if there is none), strict JSON with the types of
    :data:`SIDECAR_KEYS` (other keys ignored) and times >= 0; a :class:`DcsError` naming the
    file and the key otherwise."""
    side = sidecar_path(log)
    if not side.is_file():
        return None
    data = jsonfile.read(side, DcsError, max_bytes=SIDECAR_MAX_BYTES)
    if not isinstance(data, dict):
        raise DcsError(f"{side}: expected a JSON object, got {shown(data)}")
    out = {}
    for key, hint in SIDECAR_KEYS.items():
        value = data.get(key)
        try:
            out[key] = read_typed(value, hint)
        except ValueError as exc:
            raise DcsError(f"{side}: {key}: {type_problem(exc, hint, value)}") from None
    for key in ("start_time", "end_time"):
        if out[key] is not None and out[key] < 0:
            raise DcsError(f"{side}: {key} must be vehicle seconds >= 0, got {out[key]!r}")
    return out


# --------------------------------------------------------------------------- mission mode
class MissionInterrupted(LinkError):
    """The vehicle left the mission by itself (a failsafe: fence, battery, link loss)."""


class _MissionWatch:
    """MISSION_CURRENT, MISSION_ITEM_REACHED, the mode and STATUSTEXT of the vehicle, from
    the reader thread. ``left``: the mode a HEARTBEAT reported after the start that is not the
    mission mode, once the vehicle was seen in it, or that is neither it nor the mode before
    the start (``mode_before``): a vehicle can leave its mission (a failsafe) between two
    heartbeats, so that its mission mode is never seen (None while it stays in it)."""

    def __init__(self, conn: MavConnection, start_seq: int):
        self.conn = conn
        self.start_seq = start_seq
        self.reached: set[int] = set()
        self.current = -1
        self.state = 0
        self.started = False
        self.at_start: float | None = None  # vehicle seconds when the start item was reached
        self.stamp: float | None = None
        self.in_mission = False
        self.mode_before: str | None = None
        self.left: str | None = None
        self.texts: collections.deque[str] = collections.deque(maxlen=5)

    def __call__(self, msg: Any) -> None:
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.conn.target:
            return
        kind = msg.get_type()
        if kind == "STATUSTEXT":
            self.texts.append(str(msg.text))
        elif kind == "HEARTBEAT" and self.started:
            mode = mavutil.mode_string_v10(msg)
            if is_mode(msg, "mission"):
                self.in_mission = True
            elif self.left is None and (self.in_mission or mode != self.mode_before):
                self.left = mode
        if hasattr(msg, "time_boot_ms"):
            self.stamp = msg.time_boot_ms * 1e-3
        if kind == "MISSION_ITEM_REACHED" and self.started:
            self.reached.add(int(msg.seq))
            if msg.seq == self.start_seq and self.at_start is None:
                self.at_start = self.stamp  # the vehicle's latest stamp, as in the log
        elif kind == "MISSION_CURRENT":
            self.current = int(msg.seq)
            self.state = int(getattr(msg, "mission_state", 0) or 0)


#: MAV_TYPEs flown as copters (a mission begins with NAV_TAKEOFF).
COPTER_TYPES = frozenset(
    {
        mavlink.MAV_TYPE_QUADROTOR,
        mavlink.MAV_TYPE_HEXAROTOR,
        mavlink.MAV_TYPE_OCTOROTOR,
        mavlink.MAV_TYPE_TRICOPTER,
        mavlink.MAV_TYPE_COAXIAL,
        mavlink.MAV_TYPE_HELICOPTER,
        mavlink.MAV_TYPE_DODECAROTOR,
    }
)
_VEHICLE_KINDS = {
    mavlink.MAV_TYPE_SURFACE_BOAT: "boat",
    mavlink.MAV_TYPE_GROUND_ROVER: "rover",
    mavlink.MAV_TYPE_SUBMARINE: "sub",
}


def vehicle_kind(heartbeat: Any) -> str | None:
    """``"copter"``, ``"boat"``, ``"rover"`` or ``"sub"`` from a HEARTBEAT's type (None if
    it is none of these: the spec's ``mission.vehicle`` decides)."""
    if heartbeat is None:
        return None
    if heartbeat.type in COPTER_TYPES:
        return "copter"
    return _VEHICLE_KINDS.get(heartbeat.type)


def _upload_fence(conn, control, fence, attempts, progress) -> dict[str, Any]:
    """Upload and verify the fence items (pymavlink's client or MAVSDK's geofence)."""
    items = fence.items()
    stage = _stage(progress, "fence")
    if control.name == "mavsdk":
        up = control.upload_fence(items, attempts=attempts)
    else:
        up = MissionClient(conn, attempts=attempts).upload(
            items, mission_type=mavlink.MAV_MISSION_TYPE_FENCE, progress=stage
        )
    return {"polygons": len(fence), **up.to_dict(), "summary": fence.describe()}


def confirm_text(mission: Any, plan: Plan, conn: MavConnection, mode: str, arm: bool) -> str:
    """What ``fly`` is about to do, for the operator to confirm."""
    hb = conn.last_heartbeat
    ap = "ArduPilot" if hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA else "PX4"
    kind = vehicle_kind(hb) or "vehicle"
    t_sys, t_comp = conn.target
    seconds = float(plan.spec.geo.to_seconds(plan.trajectory.duration))
    what = (
        f"upload {len(mission)} mission items and run the mission"
        if mode == "mission"
        else "stream the trajectory as offboard setpoints"
    )
    fence = (
        f"; replace the vehicle's geofence ({mission.fence.describe()})"
        if mission.fence is not None
        else "; no geofence upload"
    )
    armed = " (armed already)" if is_armed(hb) else (": ARM it" if arm else " (not armed)")
    return (
        f"{ap} {kind} {t_sys}:{t_comp} at {conn.url}{armed}; {what} "
        f"({seconds:.0f} s planned){fence}; left in HOLD at the end"
    )


def _fly_mission(
    conn, control, clock, plan, result, mission, *, arm, attempts, progress, stop,
    heartbeat_timeout, before_start,
):  # fmt: skip
    items = mission.items
    result.items = len(items)
    watch = _MissionWatch(conn, mission.start_seq)
    conn.add_listener(watch)  # from the start, so that it knows the vehicle's latest stamp
    try:
        stage = _stage(progress, "upload")
        if control.name == "mavsdk":
            up = control.upload(
                items, home_item=mission.has_home_item, attempts=attempts, progress=stage
            )
        else:
            up = MissionClient(conn, attempts=attempts).upload(
                items, home_item=mission.has_home_item, progress=stage
            )
        result.upload = up.to_dict()
        before_start()
        if arm and not is_armed(conn.last_heartbeat):
            control.arm()
        if conn.last_heartbeat is not None:
            watch.mode_before = mavutil.mode_string_v10(conn.last_heartbeat)
        watch.started = True
        control.start_mission()
        started = clock.now()
        last = len(items) - 1
        duration = float(plan.spec.geo.to_seconds(plan.trajectory.duration))
        deadline = started + MISSION_TIME_FACTOR * duration + MISSION_SLACK
        stage = _stage(progress, "mission")
        while True:
            _check(conn, stop, heartbeat_timeout)
            if control.name == "mavsdk":
                done = control.mission_progress() or (0, len(items))
                result.reached = min(done[0], len(items))
                finished = control.mission_finished()
            else:
                result.reached = len(watch.reached)
                finished = last in watch.reached or (
                    watch.state == _MISSION_COMPLETE and watch.current == last
                )
            if finished:
                result.reached = len(items)
                report(stage, len(items), len(items), "mission complete")
                break
            report(stage, result.reached, len(items), f"item {watch.current}")
            if watch.left is not None:
                said = f": {'; '.join(watch.texts)}" if watch.texts else ""
                raise MissionInterrupted(
                    f"the vehicle left the mission at item {watch.current} of {len(items)} "
                    f"and is in {watch.left}{said}"
                )
            if clock.now() > deadline:
                raise LinkError(
                    f"mission not finished {deadline - started:.0f} s (vehicle time) after "
                    f"its start: item {watch.current} of {len(items)}"
                )
            time.sleep(0.02)
        # the plan begins when the vehicle reaches its start item (it may have drifted off)
        result.start_time = watch.at_start if watch.at_start is not None else started
        result.end_time = clock.now()
        control.hold()
    finally:
        conn.remove_listener(watch)


def _check(conn: MavConnection, stop: threading.Event, timeout: float = HEARTBEAT_TIMEOUT):
    if stop.is_set():
        raise Cancelled("stopped by the operator")
    if conn.heartbeat_age() > timeout:
        t_sys, t_comp = conn.target
        raise VehicleLost(
            f"{conn.url}: no heartbeat from vehicle {t_sys}:{t_comp} for {timeout:g} s"
        )


def _stage(
    progress: ProgressFn | None, name: str, flight: FlightClock | None = None
) -> ProgressFn | None:
    """``progress`` with labels ``name: label`` (and the flow clock's line, with ``flight``)."""
    if progress is None:
        return None
    if flight is None:
        return lambda done, total, label: progress(done, total, f"{name}: {label}")

    def staged(done: int, total: int, label: str) -> None:
        progress(done, total, f"{label} | {flight.status().line()}")

    return staged


# --------------------------------------------------------------------------- fly
def fly(
    plan: Plan,
    url: str,
    mode: str = "mission",
    via: str = "pymavlink",
    log: str | Path | None = None,
    arm: bool = True,
    progress: ProgressFn | None = None,
    stop_event: threading.Event | None = None,
    *,
    target: tuple[int, int] | str = (1, 1),
    signing_key: str | bytes | None = None,
    timeout: float = 5.0,
    rate: float = DEFAULT_RATE,
    heartbeat_timeout: float = HEARTBEAT_TIMEOUT,
    attempts: int = 3,
    baud: int | None = None,
    fence: bool | None = None,
    confirm: Callable[[str, list[str]], bool] | None = None,
    schedule: Callable[[StartCheck], Plan | str | None] | None = None,
    start_tolerance: float | None = None,
) -> FlightResult:
    """Fly ``plan`` on the vehicle at ``url`` (see the module docstring).

    ``mode`` "mission" or "offboard"; ``via`` "pymavlink" or "mavsdk"; ``log`` the
    ``.tlog`` path (None: no log); ``arm`` the vehicle if needed; ``stop_event`` set by an
    operator to stop (HOLD; the result's ``aborted`` says so); ``timeout`` seconds to wait
    for the vehicle; ``rate`` offboard setpoints per vehicle second; ``attempts`` of the
    upload after transient failures; ``fence`` upload the geofence (None:
    ``mission.fence``); ``confirm(summary, warnings) -> bool`` asked before anything is
    sent to the vehicle; ``schedule(check)`` decides an off-schedule start and
    ``start_tolerance`` (seconds) is how far off counts (see "Start on time" above).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if via not in BACKENDS:
        raise ValueError(f"via must be one of {BACKENDS}, got {via!r}")
    target = parse_target(target) if isinstance(target, str) else tuple(target)
    if via == "mavsdk" and signing_key is not None:
        from dcs_gcs.link.mavsdk_backend import MavsdkUnsupported

        raise MavsdkUnsupported(
            "MAVSDK 4 has no MAVLink 2 signing: use --via pymavlink with --signing-key"
        )
    stop = stop_event or threading.Event()
    log_path = None if log is None else Path(log)
    result = FlightResult(mode, via, log_path)
    t_wall = time.perf_counter()
    conn = MavConnection(
        url,
        target=target,
        signing_key=signing_key,
        tlog=log_path,
        heartbeat_interval=0.0 if via == "mavsdk" else 1.0,  # MAVSDK sends its own
        baud=baud,
    )
    conn.open()
    clock = VehicleClock().attach(conn)
    extractor = SampleExtractor(
        plan.spec.geo, t0=float(plan.trajectory.t[0]), source=target, clock=plan.clock
    )
    recorder = SampleRecorder(conn, extractor).start()
    flight = FlightClock(plan, source=target)
    conn.add_listener(flight.add)
    control: Any = None
    try:
        if via == "mavsdk":  # MAVSDK speaks first (a listening vehicle learns us from it)
            from dcs_gcs.link.mavsdk_backend import MavsdkLink

            control = MavsdkLink(conn=conn, target=target, timeout=timeout)
        else:
            control = PymavlinkControl(conn)
        conn.wait_heartbeat(timeout)
        if not clock.wait_ready(timeout):
            raise VehicleLost(f"{conn.url}: the vehicle sends no time-stamped telemetry")
        mission = _checked_mission(plan, conn.last_heartbeat, fence, result)
        _ask_flow_clock(conn, control, clock, flight)
        gate = _StartGate(plan, flight, clock, result, schedule, start_tolerance, stop)
        retimed = gate.first()
        if retimed is not None:
            plan, result.warnings = retimed, []
            mission = _checked_mission(plan, conn.last_heartbeat, fence, result)
            flight.set_plan(plan)
            extractor.t0, extractor.clock.plan_clock = plan.window[0], plan.clock
        result.plan = plan
        if mode == "mission":
            flight.set_plan(plan, mission)
        if confirm is not None and not confirm(
            confirm_text(mission, plan, conn, mode, arm) + f"; {gate.summary()}",
            list(result.warnings),
        ):
            raise Cancelled("not confirmed: nothing was uploaded or commanded")
        try:
            if mission.fence is not None:
                result.fence = _upload_fence(conn, control, mission.fence, attempts, progress)
            if mode == "mission":
                _fly_mission(
                    conn,
                    control,
                    clock,
                    plan,
                    result,
                    mission,
                    arm=arm,
                    attempts=attempts,
                    progress=_stage(progress, "mission", flight),
                    stop=stop,
                    heartbeat_timeout=heartbeat_timeout,
                    before_start=lambda: gate.last(START_LEAD * clock.rate, progress),
                )
            else:
                streamer = OffboardStreamer(
                    conn,
                    plan,
                    control,
                    rate=rate,
                    arm=arm,
                    heartbeat_timeout=heartbeat_timeout,
                    stop_event=stop,
                    progress=_stage(progress, "offboard", flight),
                    clock=clock,
                )
                gate.last(streamer.prestream + START_LEAD * clock.rate, progress)
                try:
                    off = streamer.run()
                finally:
                    result.states = [s for s, _ in streamer.result.states]
                    result.offboard = streamer.result.to_dict()
                result.start_time, result.end_time = off.start_time, off.end_time
                result.aborted = off.aborted
        except (Cancelled, KeyboardInterrupt) as exc:
            result.aborted = str(exc) or "interrupted"
            if conn.heartbeat_age() <= heartbeat_timeout:
                control.hold(quick=isinstance(exc, KeyboardInterrupt))
            if isinstance(exc, KeyboardInterrupt):
                raise
        result.speedup = clock.rate
    except VehicleLost:
        if control is not None:
            with contextlib.suppress(LinkError):
                control.hold(quick=True)  # it may still hear us
        raise
    finally:
        conn.remove_listener(flight.add)
        recorder.stop()
        clock.detach()
        if control is not None:
            control.close()
        conn.close()
        result.seconds = time.perf_counter() - t_wall
        _flight_clock(result, plan, flight, extractor)
        if log_path is not None:
            _write_sidecar(log_path, plan, result)
    result.samples, result.track = extractor.samples(), extractor.track()
    if result.start_time is not None:
        _, dist = track_offset(plan, extractor.aligned_track(result.start_time))
    else:
        dist = np.zeros(0)
    if dist.size:
        result.offset_mean, result.offset_max = float(dist.mean()), float(dist.max())
    return result


def _ask_flow_clock(conn: MavConnection, control, clock: VehicleClock, flight: FlightClock):
    """Wait a little for the vehicle's flow clock (sent once a second; the pymavlink backend
    asks for it at once, REQUEST_MESSAGE NAMED_VALUE_FLOAT): a vehicle without one says
    nothing."""
    if control.name == "pymavlink":
        conn.mav.command_long_send(
            *conn.target, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
            mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, 0, 0, 0, 0, 0, 0,
        )  # fmt: skip
    until = clock.now() + FLOW_CLOCK_WAIT
    deadline = time.monotonic() + FLOW_CLOCK_WAIT + 1.0
    while not flight.clock.reported.wait(0.02):
        if clock.now() > until or time.monotonic() > deadline:
            return


class _StartGate:
    """The start checks of one flight (see the module docstring, "Start on time")."""

    def __init__(self, plan, flight, clock, result, schedule, tolerance, stop):
        self.plan, self.flight, self.clock, self.result = plan, flight, clock, result
        self.schedule, self.tolerance, self.stop = schedule, tolerance, stop
        self.action = "on time"
        self.check: StartCheck | None = None

    def _check(self, lead: float) -> StartCheck:
        return check_start(
            self.plan,
            self.flight.clock,
            lead=lead,
            tolerance=self.tolerance,
            speedup=self.clock.rate,
        )

    def first(self) -> Plan | None:
        """The check before anything is sent; a re-timed plan to fly instead, or None."""
        self.check = check = self._check(0.0)
        if check.on_time:
            self._record()
            return None
        decision = self.schedule(check) if self.schedule is not None else None
        if isinstance(decision, Plan):
            old = self.plan
            self.plan = decision
            self.check = again = self._check(0.0)
            if not (again.on_time or again.can_wait):
                raise OffSchedule(again, "the re-timed plan is off schedule too")
            self.action = "retime"
            self.result.schedule["retimed"] = {
                "from_t0": old.window[0],
                "to_t0": decision.window[0],
                "offset": check.offset,
                "costs": decision.costs.to_dict(),
                "seconds": float(decision.solver.get("retime_seconds", 0.0)),
            }
            self._record(check)
            return decision
        if decision == "wait" and check.can_wait:
            self.action = "wait"
        elif decision == "go":
            self.action = "go"
            self.result.warnings.append(f"flying off schedule: {check.describe()}")
        else:
            raise OffSchedule(check)
        self._record(check)
        return None

    def last(self, lead: float, progress: ProgressFn | None) -> None:
        """Just before the start on a running clock: count down to an early start (when
        waiting was chosen or the first check was on time), refuse one that slipped late."""
        check = self._check(lead)
        if check.held or check.source == "start" or self.action == "go":
            return
        if check.can_wait and self.action in ("wait", "on time", "retime"):
            self._wait(lead, progress)
            check = self._check(lead)
        if not check.on_time and not check.early:
            raise OffSchedule(check, "the start slipped during the upload")
        self.result.schedule["at_start"] = check.to_dict()

    def _wait(self, lead: float, progress: ProgressFn | None) -> None:
        while True:
            check = self._check(lead)
            left = check.wait_seconds
            if left <= 0:
                return
            if self.stop.is_set():
                raise Cancelled("stopped by the operator while waiting for the start")
            wall = left / max(self.clock.rate, 1e-9)
            report(progress, 0, 1, f"start in {wall:.1f} s (flow t {check.at_start:.6g})")
            time.sleep(min(0.05, wall))

    def _record(self, first: StartCheck | None = None) -> None:
        self.result.schedule.update(
            action=self.action, check=(first or self.check).to_dict(), t0=self.plan.window[0]
        )

    def summary(self) -> str:
        """For the confirmation: the start check and the action."""
        text = self.check.describe()
        if self.action == "retime":
            r = self.result.schedule["retimed"]
            text = f"plan re-timed from t0 = {r['from_t0']:.6g} to {r['to_t0']:.6g}; {text}"
        elif self.action != "on time":
            text += f"; {self.action}"
        return text


def _flight_clock(result: FlightResult, plan: Plan, flight: FlightClock, extractor) -> None:
    """The flight's flow clock into the result: window, arrivals, epoch, mapping."""
    status = flight.status()
    result.arrivals = list(status.arrivals)
    vclock = flight.clock
    mapping = extractor.mapping_used
    result.clock = {"mapping": mapping, "breakpoints": vclock.breakpoints()}
    times = []
    for s in (result.start_time, result.end_time):
        if s is not None:
            t = flight.flow_time_at(s)
            times.append(t if t is not None else None)
    if len(times) == 2 and None not in times:
        result.flow_window = (float(times[0]), float(times[1]))
    epoch = plan.clock
    if not epoch.has_epoch and result.start_time is not None:
        unix = vclock.utc_at(result.start_time)
        if unix is not None:
            start_t = times[0] if times and times[0] is not None else plan.window[0]
            epoch = epoch.started_at(start_t, unix)
    result.epoch = epoch.epoch
    result.clock["epoch_source"] = epoch.source


def _checked_mission(plan: Plan, heartbeat: Any, fence: bool | None, result: FlightResult):
    """The mission for this vehicle, checked against the fence (FenceViolation)."""
    from dcs_gcs.mission.fence import prepare_mission

    mission, warnings = prepare_mission(plan, vehicle=vehicle_kind(heartbeat), fence=fence)
    result.warnings.extend(warnings)
    ardupilot = heartbeat.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    if ardupilot != mission.has_home_item:
        raise LinkError(
            f"the plan's mission is for {mission.autopilot} but the vehicle is "
            f"{'ArduPilot' if ardupilot else 'PX4'} (set mission.autopilot in the spec)"
        )
    return mission


def flown_plan_path(log: str | Path) -> Path:
    """``LOG.plan.json``: the plan a flight flew when it was re-timed at the start."""
    log = Path(log)
    return log.with_name(log.name + ".plan.json")


def _write_sidecar(log: Path, plan: Plan, result: FlightResult) -> None:
    data = {
        "mode": result.mode,
        "via": result.via,
        "start_time": result.start_time,
        "end_time": result.end_time,
        "t0": float(plan.trajectory.t[0]),
        "speedup": result.speedup,
        "aborted": result.aborted,
        "plan_window": list(plan.window),
        "flow_window": None if result.flow_window is None else list(result.flow_window),
        "epoch": result.epoch,
        "time_scale": plan.clock.time_scale,
        "schedule": result.schedule,
        "arrivals": [a.to_dict() for a in result.arrivals],
        "flow_clock": result.clock,
    }
    with contextlib.suppress(OSError):  # the log itself is what matters
        if result.schedule.get("action") == "retime":
            plan.save(flown_plan_path(log))
            data["plan_file"] = flown_plan_path(log).name
        jsonfile.write(sidecar_path(log), data)


# --------------------------------------------------------------------------- from a log
def flight_start(log: str | Path, source: tuple[int, int] = (1, 1)) -> float | None:
    """Vehicle seconds at which a logged flight began following its plan.

    ``start_time`` from ``LOG.json`` if there is one (a malformed one is a
    :class:`DcsError`, :func:`read_sidecar`). Else, for an offboard flight (the log
    holds our SET_POSITION_TARGET_LOCAL_NED), the last setpoint at the start point before
    the setpoints move on: its ``time_boot_ms`` if that is on the vehicle's clock (the
    pymavlink streamer stamps each setpoint with the vehicle time it is for), else the
    vehicle's latest stamp before it (MAVSDK stamps setpoints with its own clock); for a
    mission, the vehicle's latest stamp before it reported its start item reached, armed in
    its mission mode (as ``fly`` takes it live). None if neither is found.
    """
    side = read_sidecar(log)
    if side is not None and side["start_time"] is not None:
        return side["start_time"]
    stamp = None  # the vehicle's latest time_boot_ms, seconds
    held = None  # (x, y, own stamp, vehicle stamp) of the setpoint at the start point
    start_seq = None
    takeoff = None  # seq of an uploaded NAV_TAKEOFF: the start item follows it
    for _, msg in read_tlog(log):
        vehicle = (msg.get_srcSystem(), msg.get_srcComponent()) == tuple(source)
        kind = msg.get_type()
        if kind == "MISSION_ITEM_INT" and not vehicle:
            if msg.mission_type == 0 and msg.command == mavlink.MAV_CMD_NAV_TAKEOFF:
                takeoff = int(msg.seq)
            continue
        if kind == "SET_POSITION_TARGET_LOCAL_NED" and not vehicle:
            if held is None or (msg.x, msg.y) == held[:2]:
                held = (msg.x, msg.y, msg.time_boot_ms * 1e-3, stamp)
            elif held[3] is not None:
                own, latest = held[2], held[3]
                return own if abs(own - latest) <= SETPOINT_CLOCK_TOLERANCE else latest
        elif not vehicle:
            continue
        elif hasattr(msg, "time_boot_ms"):
            stamp = msg.time_boot_ms * 1e-3
        elif (
            kind == "HEARTBEAT" and start_seq is None and is_armed(msg) and is_mode(msg, "mission")
        ):
            start_seq = 1 if msg.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA else 0
            if takeoff is not None:
                start_seq = takeoff + 1
        elif kind == "MISSION_ITEM_REACHED" and msg.seq == start_seq and held is None:
            return stamp
    return None
