"""The MAVProxy module behind the ``dcs`` command (user steps: :mod:`dcs_gcs.mavproxy`).

Everything runs in MAVProxy's main-loop thread except the planner and the reconstruction,
which run as :class:`~dcs_gcs.mavproxy.jobs.Job` threads whose news :meth:`idle_task` prints.
Uploads go through MAVProxy's wp module (:mod:`~dcs_gcs.mavproxy.upload`); the start of a
flight is a non-blocking command sequence on the master link (:mod:`~dcs_gcs.mavproxy.flight`);
flow samples come from ``mavlink_packet`` into a :class:`~dcs_gcs.link.samples.SampleExtractor`,
and the vehicle's flow clock into a :class:`~dcs_gcs.link.flow_clock.FlightClock`: ``dcs fly``
checks the start against the plan's ``t0`` (off schedule it refuses and offers ``dcs fly
wait``, ``dcs fly retime`` (a background re-timing, then upload and start) or ``dcs fly
go``), ``dcs status`` shows the flow time, the plan's window and the schedule.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from MAVProxy.modules.lib import mp_module
from pymavlink import mavutil

from dcs_gcs.errors import DcsError, LinkError
from dcs_gcs.link.flow_clock import RETIME_MARGIN, FlightClock, check_start
from dcs_gcs.link.samples import SAMPLE_MESSAGES, SampleExtractor
from dcs_gcs.mavproxy import work
from dcs_gcs.mavproxy.flight import FlightError, MissionProgress, StartSequence, start_steps
from dcs_gcs.mavproxy.jobs import Event, Job, one_line
from dcs_gcs.mavproxy.upload import (
    RESTART_DELAY,
    UploadError,
    UploadWatch,
    hand_to_module,
    hand_to_wp,
)

#: The module's name: what ``module load`` / ``module unload`` take.
NAME = "dcs_gcs.mavproxy"
#: Seconds without a vehicle heartbeat after which the link counts as lost.
LINK_TIMEOUT = 3.0
#: Seconds between repeated progress lines of one job (a new label prints at once).
PROGRESS_INTERVAL = 2.0


class UsageError(DcsError):
    """A sub-command called with the wrong arguments."""


@dataclass
class SubCommand:
    fn: Callable[[list[str]], None]
    args: str
    help: str


@dataclass
class Vehicle:
    """What the module knows of the vehicle from its autopilot's HEARTBEAT."""

    sysid: int = 0
    compid: int = 0
    autopilot: str = ""
    last_heartbeat: float | None = None
    lost_reported: bool = False


class DcsModule(mp_module.MPModule):
    """``dcs`` sub-commands; see :meth:`usage`."""

    def __init__(self, mpstate: Any):
        super().__init__(mpstate, NAME, "dcs-gcs mission planner (dcs help)")
        self.subcommands: dict[str, SubCommand] = {
            "plan": SubCommand(self.cmd_plan, "SPEC.toml|FLOW", "plan a mission (background)"),
            "cancel": SubCommand(self.cmd_cancel, "", "stop planning or reconstruction"),
            "show": SubCommand(self.cmd_show, "", "waypoints, order, D/E/F, mission items"),
            "save": SubCommand(self.cmd_save, "PLAN.json", "save the plan"),
            "load": SubCommand(self.cmd_load, "PLAN.json", "load a saved plan"),
            "upload": SubCommand(self.cmd_upload, "", "upload the mission (wp module)"),
            "fence": SubCommand(
                self.cmd_fence, "", "upload the plan's geofence (fence module; fence list)"
            ),
            "fly": SubCommand(
                self.cmd_fly,
                "[wait|retime|go]",
                "arm, mission mode, start (on the plan's flow time; else wait, retime or go)",
            ),
            "record": SubCommand(
                self.cmd_record, "on [TIME_ORIGIN_S] | off", "record WIND_COV flow samples"
            ),
            "reconstruct": SubCommand(
                self.cmd_reconstruct, "[OUTDIR]", "field and error from the samples"
            ),
            "status": SubCommand(self.cmd_status, "", "planner, link, mission, recording"),
            "help": SubCommand(self.cmd_help, "", "this list"),
        }
        self.add_command("dcs", self.cmd_dcs, "dcs-gcs mission planner", self._completions())
        self.vehicle = Vehicle()
        self.spec = None
        self.spec_source = ""
        self.plan = None
        self.mission = None
        self.uploaded = None  # the Mission the vehicle accepted from us
        self.uploading = None  # the Mission of the upload in progress
        self.plan_job: Job | None = None
        self.recon_job: Job | None = None
        self.retime_job: Job | None = None
        self.flight_clock = FlightClock()
        self.waiting_start = False  # dcs fly wait: start when the flow clock reaches t0
        self.fly_after_upload = False  # dcs fly retime: start once the new plan is uploaded
        self.recon_result = None
        self.reference_cache: dict = {}
        self.upload_watch: UploadWatch | None = None
        self.starter: StartSequence | None = None
        self.flight: MissionProgress | None = None  # the mission being flown
        self.flight_started = 0.0
        self.extractor: SampleExtractor | None = None
        self.recording = False
        self.record_started = 0.0
        self.warned_no_wind = False
        self._progress_shown: dict[str, tuple[str, float]] = {}
        self._last_internal_error = ""

    # ------------------------------------------------------------------ console
    def say_line(self, text: str) -> None:
        self.console.writeln(text)

    def error_line(self, sub: str, text: str) -> None:
        self.console.error(f"dcs {sub}: error: {one_line(text)}")

    def _completions(self) -> list[str]:
        return [
            "<cancel|help|reconstruct|show|status|upload>",
            "<fly> <wait|retime|go>",
            "<plan|load|save> (FILENAME)",
            "<record> <on|off>",
        ]

    def usage(self) -> str:
        width = max(len(f"{n} {c.args}") for n, c in self.subcommands.items())
        rows = [f"  dcs {f'{n} {c.args}':<{width}}  {c.help}" for n, c in self.subcommands.items()]
        return "usage: dcs <sub-command>\n" + "\n".join(rows)

    # ------------------------------------------------------------------ dispatch
    def cmd_dcs(self, args: list[str]) -> None:
        """MAVProxy's callback for ``dcs ...``: every failure is one console line."""
        if not args:
            self.say_line(self.usage())
            return
        name = args[0]
        sub = self.subcommands.get(name)
        if sub is None:
            names = "|".join(self.subcommands)
            self.error_line(name, f"unknown sub-command (one of {names}; dcs help)")
            return
        try:
            sub.fn(args[1:])
        except DcsError as exc:
            self.error_line(name, str(exc))
        except Exception as exc:  # never let a bug unload the module or reach MAVProxy
            self.error_line(name, f"{type(exc).__name__}: {exc}")

    @staticmethod
    def _nargs(args: list[str], usage: str, low: int, high: int) -> None:
        if not low <= len(args) <= high:
            raise UsageError(f"usage: dcs {usage}")

    # ------------------------------------------------------------------ state checks
    def heartbeat_age(self) -> float | None:
        hb = self.vehicle.last_heartbeat
        return None if hb is None else time.monotonic() - hb

    def need_vehicle(self) -> None:
        if self.master is None:
            raise LinkError("no MAVLink link (start MAVProxy with --master)")
        age = self.heartbeat_age()
        if age is None:
            raise LinkError("no heartbeat from a vehicle yet (is it running? is --master right?)")
        if age > LINK_TIMEOUT:
            raise LinkError(f"no heartbeat from the vehicle for {age:.0f} s (link lost?)")

    def need_plan(self) -> None:
        if self.plan_job is not None and self.plan_job.running:
            raise DcsError("the plan is still being computed (dcs status shows progress)")
        if self.plan is None:
            raise DcsError("no plan yet (dcs plan SPEC.toml|FLOW or dcs load PLAN.json)")

    def current_spec(self):
        """The latest spec: of ``dcs plan`` (even while planning) or of the loaded plan."""
        if self.spec is None:
            raise DcsError("no mission spec yet (dcs plan SPEC.toml|FLOW or dcs load PLAN.json)")
        return self.spec

    # ------------------------------------------------------------------ plan
    def cmd_plan(self, args: list[str]) -> None:
        from dcs_gcs.spec import MissionSpec

        self._nargs(args, "plan SPEC.toml|FLOW", 1, 1)
        if self.plan_job is not None and self.plan_job.running:
            raise DcsError("a plan is already being computed (dcs cancel stops it)")
        spec = MissionSpec.for_source(args[0])  # a spec file, or a flow with the defaults
        self.spec, self.spec_source = spec, args[0]
        self.plan_job = Job("plan", work.plan, spec).start()
        p = spec.planner
        self.say_line(
            f"dcs plan: planning {spec.name!r}: m={p.m} method={p.method} c1={p.c1} c2={p.c2} "
            f"ordering={p.ordering} on {spec.flow.source} (in the background; dcs status, "
            "dcs cancel)"
        )

    def cmd_cancel(self, args: list[str]) -> None:
        self._nargs(args, "cancel", 0, 0)
        jobs = [
            j
            for j in (self.plan_job, self.recon_job, self.retime_job)
            if j is not None and j.running
        ]
        if self.waiting_start or self.fly_after_upload:
            self.waiting_start = self.fly_after_upload = False
            self.say_line("dcs cancel: the start is called off")
            if not jobs:
                return
        if not jobs:
            raise DcsError("nothing to cancel (no planning or reconstruction running)")
        for job in jobs:
            job.cancel()
            self.say_line(f"dcs cancel: stopping {job.name} at its next progress step")

    def _plan_done(self, result: Any) -> None:
        plan, mission = result
        self.plan, self.mission, self.uploaded = plan, mission, None
        self.spec = plan.spec
        self.flight_clock.set_plan(plan)
        c = plan.costs
        self.say_line(
            f"dcs plan: done in {self.plan_job.elapsed:.1f} s: {len(plan.order)} waypoints, "
            f"{c.line('JDEF', sep=' ')}; "
            f"{len(mission)} mission items (dcs show, dcs upload)"
        )

    def cmd_show(self, args: list[str]) -> None:
        import numpy as np

        self._nargs(args, "show", 0, 0)
        self.need_plan()
        plan, mission = self.plan, self.mission
        spec, geo = plan.spec, plan.spec.geo
        sel = plan.selection
        lines = [
            f"dcs show: plan {spec.name!r} ({self.spec_source or 'loaded'}): "
            f"{len(plan.order)} waypoints by {sel.get('method', spec.planner.method)}"
            + (
                f", selection error {sel['error']:.4g} (POD floor {sel['pod_floor']:.4g})"
                if "error" in sel and "pod_floor" in sel
                else ""
            ),
            "  waypoints in visiting order (#), with their selection order (sel):",
            "   #  sel      x       y          lat           lon   arrival t",
        ]
        ordered = plan.ordered_waypoints
        lat, lon = geo.domain_to_geodetic(ordered[:, 0], ordered[:, 1], spec.mission.altitude)
        lat, lon = np.atleast_1d(lat), np.atleast_1d(lon)
        known = mission.arrival is not None
        arrival = [mission.arrival[s] for s in mission.sensing_seq] if known else []
        for k, wp in enumerate(plan.order):
            t = arrival[k] if k < len(arrival) else float("nan")
            lines.append(
                f"  {k + 1:2d}  {wp + 1:3d}  {ordered[k, 0]:6.3f}  {ordered[k, 1]:6.3f}  "
                f"{lat[k]:12.7f}  {lon[k]:12.7f}  {t:8.3f}"
            )
        c = plan.costs
        lines.append(f"  costs: {c.line('JDEF')}")
        traj = plan.trajectory
        lines.append(
            f"  trajectory: flow time {traj.t[0]:g} to {traj.t[-1]:g} "
            f"({geo.to_seconds(traj.duration):.1f} s), {len(plan.orderings)} orderings tried"
        )
        lines.append(
            f"  mission: {len(mission)} items for {mission.autopilot}, sensing waypoints at seq "
            f"{' '.join(map(str, mission.sensing_seq))}"
            + ("; uploaded" if self.uploaded is mission else "; not uploaded")
        )
        self.say_line("\n".join(lines))

    def cmd_save(self, args: list[str]) -> None:
        self._nargs(args, "save PLAN.json", 1, 1)
        self.need_plan()
        try:
            self.plan.save(args[0])
        except OSError as exc:
            raise DcsError(f"{args[0]}: cannot write ({exc.strerror})") from None
        self.say_line(f"dcs save: wrote {args[0]}")

    def cmd_load(self, args: list[str]) -> None:
        from dcs_gcs.mission import plan_to_mission
        from dcs_gcs.plan import Plan

        self._nargs(args, "load PLAN.json", 1, 1)
        if self.plan_job is not None and self.plan_job.running:
            raise DcsError("a plan is being computed (dcs cancel first)")
        plan = Plan.load(args[0])
        mission = plan_to_mission(plan)
        self.plan, self.mission, self.uploaded = plan, mission, None
        self.spec, self.spec_source = plan.spec, args[0]
        self.flight_clock.set_plan(plan)
        self.say_line(
            f"dcs load: {args[0]}: {len(plan.order)} waypoints, {len(mission)} mission items"
        )

    # ------------------------------------------------------------------ upload and fly
    def cmd_upload(self, args: list[str]) -> None:
        self._nargs(args, "upload", 0, 0)
        self.need_plan()
        self.need_vehicle()
        if self.upload_watch is not None:
            raise DcsError("an upload is already in progress")
        wp = self.module("wp")
        if wp is None:
            raise DcsError("MAVProxy's wp module is not loaded (module load wp)")
        if not self.master.mavlink20():
            raise LinkError("the link is MAVLink 1; missions need MAVLink 2 (--mav20)")
        if self.vehicle.autopilot and self.vehicle.autopilot != self.mission.autopilot:
            self.say_line(
                f"dcs upload: warning: the vehicle is {self.vehicle.autopilot} but the spec's "
                f"mission.autopilot is {self.mission.autopilot} (item 0 conventions differ)"
            )
        count = hand_to_wp(wp, self.mission, mavutil.mavlink)
        source = (self.settings.source_system, self.settings.source_component)
        self.upload_watch = UploadWatch(count, time.monotonic(), mavutil.mavlink, source)
        self.uploading = self.mission
        self.say_line(f"dcs upload: sending {count} mission items through the wp module")

    def cmd_fence(self, args: list[str]) -> None:
        """The plan's geofence (domain, keep-outs, land) to MAVProxy's fence module, after
        the mission is checked against it; the fence module reports the upload."""
        from dcs_gcs.mission.fence import prepare_mission

        self._nargs(args, "fence", 0, 0)
        self.need_plan()
        self.need_vehicle()
        fence_module = self.module("fence")
        if fence_module is None:
            raise DcsError("MAVProxy's fence module is not loaded (module load fence)")
        if not self.master.mavlink20():
            raise LinkError("the link is MAVLink 1; fences need MAVLink 2 (--mav20)")
        mission, warnings = prepare_mission(self.plan, fence=True)
        for text in warnings:
            self.say_line(f"dcs fence: warning: {text}")
        count = hand_to_module(fence_module, mission.fence.items(), mavutil.mavlink)
        self.say_line(f"dcs fence: sending {count} fence items ({mission.fence.describe()})")

    def _upload_news(self, msg: Any, now: float) -> None:
        try:
            outcome = self.upload_watch.on_packet(msg, now)
        except UploadError as exc:
            self.upload_watch = None
            self.error_line("upload", str(exc))
            return
        if outcome is not None and outcome != "ok":
            self._upload_again(outcome, now)
        elif outcome == "ok":
            watch, self.upload_watch = self.upload_watch, None
            self.uploaded = self.uploading  # the plan may have changed meanwhile
            self.say_line(
                f"dcs upload: vehicle accepted {watch.count} mission items in "
                f"{now - watch.started:.1f} s (sensing waypoints at seq "
                f"{' '.join(map(str, self.uploaded.sensing_seq))}; wp list shows them)"
            )
            if self.fly_after_upload:  # dcs fly retime: on to the start
                self.fly_after_upload = False
                self.cmd_dcs(["fly"])

    def _upload_again(self, reason: str, now: float) -> None:
        """A transient failure: stop serving requests now, start again after a pause."""
        watch = self.upload_watch
        wp = self.module("wp")
        if wp is not None:
            wp.loading_waypoints = False  # the wp module's own "serving an upload" flag
        watch.wait_before_restart(now + RESTART_DELAY)
        self.say_line(
            f"dcs upload: {reason}; starting again in {RESTART_DELAY:g} s "
            f"({watch.attempt + 1}/{watch.attempts})"
        )

    def _restart_upload(self, now: float) -> None:
        wp = self.module("wp")
        if wp is None:
            self.upload_watch = None
            self.error_line("upload", "the wp module was unloaded; upload abandoned")
            return
        self.upload_watch.restart(now)
        hand_to_wp(wp, self.uploading, mavutil.mavlink)

    def cmd_fly(self, args: list[str]) -> None:
        self._nargs(args, "fly [wait|retime|go]", 0, 1)
        choice = args[0] if args else ""
        if choice not in ("", "wait", "retime", "go"):
            raise UsageError("usage: dcs fly [wait|retime|go]")
        self.need_plan()
        if self.uploaded is None or self.uploaded is not self.mission:
            raise DcsError("upload the plan first (dcs upload)")
        self.need_vehicle()
        if self.starter is not None:
            raise DcsError("the start sequence is already running")
        if self.retime_job is not None and self.retime_job.running:
            raise DcsError("the plan is being re-timed (dcs cancel stops it)")
        check = check_start(self.plan, self.flight_clock.clock)
        if not check.on_time and choice != "go":
            if choice == "wait" and check.can_wait:
                self.waiting_start = True
                self.say_line(
                    f"dcs fly: waiting {check.wait_seconds:.1f} s (vehicle time) for the "
                    f"scheduled start ({check.describe()}); dcs cancel stops"
                )
                return
            if choice == "retime":
                t0 = check.retime_target(RETIME_MARGIN)
                self.retime_job = Job(
                    "retime", work.retime, self.plan, t0, self.reference_cache
                ).start()
                self.say_line(
                    f"dcs fly: off schedule ({check.describe()}); re-timing the plan to "
                    f"t0 = {t0:.6g} in the background, then upload and start"
                )
                return
            offer = ("dcs fly wait, " if check.can_wait else "") + "dcs fly retime or dcs fly go"
            raise DcsError(f"off schedule: {check.describe()}; not started: {offer}")
        if choice == "go" and not check.on_time:
            self.say_line(f"dcs fly: flying off schedule as asked: {check.describe()}")
        else:
            self.say_line(f"dcs fly: start {check.describe()}")
        self._start()

    def _start(self) -> None:
        """The start sequence (arm, mission mode, MISSION_START)."""
        self.waiting_start = False
        autopilot = self.vehicle.autopilot or self.mission.autopilot
        steps = start_steps(self.master, mavutil.mavlink, autopilot)
        self.starter = StartSequence(steps, time.monotonic(), mavutil.mavlink)
        self.say_line(f"dcs fly: {', '.join(s.name for s in steps)} ...")

    def _flight_news(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        if kind == "COMMAND_ACK" and self.starter is not None:
            try:
                name = self.starter.on_ack(msg, now)
            except FlightError as exc:
                self.starter = None
                self.error_line("fly", str(exc))
                return
            if name is not None:
                self.say_line(f"dcs fly: {name} accepted")
            if self.starter.done:
                self.starter = None
                mission = self.uploaded
                self.flight = MissionProgress(len(mission), mission.sensing_seq)
                self.flight_started = now
                self.flight_clock.set_plan(self.plan, mission)
                hint = "" if self.recording else "; dcs record on to sample the flow"
                self.say_line(f"dcs fly: mission started ({len(mission)} items){hint}")
        elif self.flight is not None and kind != "COMMAND_ACK":
            if kind == "MISSION_ITEM_REACHED":
                events = self.flight.on_reached(msg.seq)
            else:  # MISSION_CURRENT
                events = self.flight.on_current(msg.seq, getattr(msg, "mission_state", 0))
            for event in events:
                self._progress_event(event, now)

    def _progress_event(self, event: tuple, now: float) -> None:
        f = self.flight
        if event[0] == "sensing":
            _, k, seq = event
            arrivals = self.flight_clock.status().arrivals
            when = f"; {arrivals[k - 1].text()}" if len(arrivals) >= k else ""
            self.say_line(f"dcs: sensing waypoint {k}/{len(f.sensing)} reached (item {seq}){when}")
        else:
            elapsed = now - self.flight_started
            self.say_line(f"dcs: mission complete ({f.count} items, {elapsed:.1f} s)")
            self.flight = None

    def _retime_done(self, result: Any) -> None:
        plan, mission = result
        old = self.plan
        self.plan, self.mission, self.uploaded = plan, mission, None
        self.spec = plan.spec
        self.flight_clock.set_plan(plan)
        self.say_line(
            f"dcs fly: plan re-timed from t0 = {old.window[0]:.6g} to {plan.window[0]:.6g} in "
            f"{plan.solver['retime_seconds']:.1f} s: {plan.costs.line('DEFJ', sep=' ')}; "
            "uploading it, then starting"
        )
        self.fly_after_upload = True
        self.cmd_dcs(["upload"])

    # ------------------------------------------------------------------ recording
    def cmd_record(self, args: list[str]) -> None:
        usage = "record on [TIME_ORIGIN_S] | record off"
        self._nargs(args, usage, 1, 2)
        if args[0] == "on":
            if self.recording:
                raise DcsError(f"already recording ({len(self.extractor)} samples so far)")
            origin = 0.0
            if len(args) == 2:
                try:
                    origin = float(args[1])
                except ValueError:
                    raise UsageError(f"TIME_ORIGIN_S must be a number, got {args[1]!r}") from None
            spec = self.current_spec()
            self.extractor = SampleExtractor(
                spec.geo,
                t0=spec.trajectory.t0,
                time_origin=origin,
                source=None,
                clock=None if self.plan is None else self.plan.clock,
                mapping="origin" if len(args) == 2 else "auto",
            )
            self.recording, self.record_started, self.warned_no_wind = True, time.monotonic(), False
            clock = (
                f"vehicle clock {origin:g} s = flow time {spec.trajectory.t0:g}"
                if len(args) == 2
                else "in the vehicle's flow time when it reports one"
            )
            self.say_line(
                f"dcs record: recording WIND_COV flow samples ({clock}); dcs record off stops"
            )
        elif args[0] == "off":
            self._nargs(args, usage, 1, 1)
            if not self.recording:
                raise DcsError("not recording (dcs record on)")
            self.recording = False
            samples = self.extractor.samples()
            self.say_line(
                f"dcs record: stopped: {len(samples)} samples ({self.extractor.dropped} without "
                f"a position fix dropped); dcs reconstruct"
            )
        else:
            raise UsageError(f"usage: dcs {usage}")

    # ------------------------------------------------------------------ reconstruction
    def cmd_reconstruct(self, args: list[str]) -> None:
        self._nargs(args, "reconstruct [OUTDIR]", 0, 1)
        if self.recon_job is not None and self.recon_job.running:
            raise DcsError("a reconstruction is already running (dcs cancel stops it)")
        if self.extractor is None:
            raise DcsError("nothing recorded yet (dcs record on, fly, dcs record off)")
        samples, track = self.extractor.samples(), self.extractor.track()
        if len(samples) == 0:
            raise DcsError(
                f"no usable samples ({len(self.extractor)} WIND_COV messages, "
                f"{self.extractor.dropped} without a position fix)"
            )
        outdir = args[0] if args else (self.logdir or ".")
        spec = self.current_spec()
        window = None if self.plan is None else self.plan.window
        reconstruct = functools.partial(
            work.reconstruct,
            noise=self.extractor.sensor_noise(),
            window=window,
            held=self.extractor.held,
            plan=self.plan,
        )
        self.recon_job = Job(
            "reconstruct", reconstruct, spec, samples, track, outdir, self.reference_cache
        ).start()
        note = " (still recording: uses the samples so far)" if self.recording else ""
        self.say_line(f"dcs reconstruct: {len(samples)} samples, writing to {outdir}{note}")

    def _recon_done(self, result: Any) -> None:
        self.recon_result = result
        r = result.report
        dropped = sum(r.dropped.values())
        self.say_line(
            f"dcs reconstruct: done in {self.recon_job.elapsed:.1f} s: {r.samples} samples"
            + (f" ({dropped} dropped)" if dropped else "")
            + f", error {r.error:.4g} (floor {r.floor:.4g}, ratio {r.ratio:.2f}); wrote "
            + ", ".join(Path(p).name for p in result.files.values())
            + f" in {Path(result.files['figure']).parent}"
        )
        sc = result.screen
        if sc is not None and sc.flow_window is not None:
            self.say_line(
                f"dcs reconstruct: flow time: flight {sc.flow_window[0]:.6g}-"
                f"{sc.flow_window[1]:.6g}, plan {sc.plan_window[0]:.6g}-{sc.plan_window[1]:.6g}"
            )
            for text in sc.notes() + [f"warning: {w.message}" for w in sc.warnings()]:
                self.say_line(f"dcs reconstruct: {text}")
        for w in getattr(r, "warnings", []):
            self.say_line(f"dcs reconstruct: warning: {w.message}")

    # ------------------------------------------------------------------ status and help
    def cmd_status(self, args: list[str]) -> None:
        self._nargs(args, "status", 0, 0)
        v, age = self.vehicle, self.heartbeat_age()
        if age is None:
            link = "no vehicle heartbeat yet"
        else:
            state = "lost" if age > LINK_TIMEOUT else "up"
            link = (
                f"vehicle {v.sysid}:{v.compid} {v.autopilot}, "
                f"last heartbeat {age:.1f} s ago ({state})"
            )
        lines = [f"dcs status: link: {link}"]
        job = self.plan_job
        if job is not None and job.running:
            p = job.last_progress
            where = f"{p.done}/{p.total} {p.label}" if p else "starting"
            lines.append(f"  plan: computing ({where}, {job.elapsed:.0f} s)")
        elif self.plan is not None:
            lines.append(f"  plan: {self.plan.spec.name!r}, {len(self.plan.order)} waypoints")
        else:
            lines.append("  plan: none")
        if self.upload_watch is not None:
            w = self.upload_watch
            lines.append(f"  mission: uploading ({len(w.requested)}/{w.count} items requested)")
        elif self.mission is not None:
            lines.append(
                f"  mission: {len(self.mission)} items, "
                + ("uploaded" if self.uploaded is self.mission else "not uploaded")
            )
        if self.vehicle.last_heartbeat is not None or self.plan is not None:
            clock = self.flight_clock.status()
            utc = f" ({clock.utc})" if clock.utc else ""
            lines.append(f"  clock: {clock.line()}{utc}")
        if self.waiting_start:
            lines.append("  flight: waiting for the scheduled start (dcs cancel stops)")
        if self.retime_job is not None and self.retime_job.running:
            lines.append(f"  flight: re-timing the plan ({self.retime_job.elapsed:.0f} s)")
        if self.starter is not None:
            lines.append(f"  flight: starting ({', '.join(self.starter.accepted) or 'sent'})")
        elif self.flight is not None:
            f = self.flight
            passed = sum(s <= f.done_through for s in f.sensing)
            lines.append(
                f"  flight: flying, item {f.done_through + 1} of {f.count}, {passed}/"
                f"{len(f.sensing)} sensing waypoints reached"
            )
        if self.extractor is not None:
            lines.append(
                f"  record: {'on' if self.recording else 'off'}, {len(self.extractor)} WIND_COV"
            )
        job = self.recon_job
        if job is not None and job.running:
            lines.append(f"  reconstruct: running ({job.elapsed:.0f} s)")
        elif self.recon_result is not None:
            r = self.recon_result.report
            lines.append(f"  reconstruct: error {r.error:.4g} (floor {r.floor:.4g})")
        self.say_line("\n".join(lines))

    def cmd_help(self, args: list[str]) -> None:
        self.say_line(self.usage())

    # ------------------------------------------------------------------ MAVProxy hooks
    def mavlink_packet(self, msg: Any) -> None:
        try:
            self._packet(msg)
        except Exception as exc:
            self._internal_error("packet", exc)

    def _packet(self, msg: Any) -> None:
        kind = msg.get_type()
        now = time.monotonic()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "HEARTBEAT":
            if msg.autopilot == mavutil.mavlink.MAV_AUTOPILOT_INVALID:
                return  # a GCS or a peripheral, not the vehicle
            if not self.message_is_from_primary_vehicle(msg):
                return
            v = self.vehicle
            v.sysid, v.compid = src
            v.autopilot = (
                "px4" if msg.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4 else ("ardupilot")
            )
            if v.lost_reported:
                self.say_line("dcs: vehicle heartbeat back")
                v.lost_reported = False
            v.last_heartbeat = now
            return
        if self.vehicle.last_heartbeat is None or src != (self.vehicle.sysid, self.vehicle.compid):
            return
        if self.flight_clock.source != src:  # the vehicle's identity, from its heartbeat
            plan = self.flight_clock.plan
            self.flight_clock = FlightClock(plan, source=src)
        self.flight_clock.add(msg)
        if self.recording and kind in SAMPLE_MESSAGES:
            self.extractor.add(msg)
        if self.upload_watch is not None and kind.startswith("MISSION_"):
            self._upload_news(msg, now)
        if kind in ("COMMAND_ACK", "MISSION_ITEM_REACHED", "MISSION_CURRENT"):
            self._flight_news(msg, now)

    def idle_task(self) -> None:
        try:
            self._idle(time.monotonic())
        except Exception as exc:
            self._internal_error("idle", exc)

    def _idle(self, now: float) -> None:
        if self.plan_job is not None:
            self._drain(self.plan_job, "plan", self._plan_done)
        if self.recon_job is not None:
            self._drain(self.recon_job, "reconstruct", self._recon_done)
        if self.retime_job is not None:
            self._drain(self.retime_job, "fly", self._retime_done)
        waited = self.waiting_start and self.plan is not None
        if waited and check_start(self.plan, self.flight_clock.clock).wait_seconds <= 0:
            self.waiting_start = False
            self.say_line("dcs fly: the scheduled start")
            self.cmd_dcs(["fly"])  # checked again: on time now
        if self.upload_watch is not None and self.upload_watch.restart_due(now):
            self._restart_upload(now)
        if self.upload_watch is not None:
            try:
                reason = self.upload_watch.check(now)
            except UploadError as exc:
                self.upload_watch = None
                self.error_line("upload", str(exc))
            else:
                if reason is not None:
                    self._upload_again(reason, now)
        if self.starter is not None:
            try:
                self.starter.poll(now)
            except FlightError as exc:
                self.starter = None
                self.error_line("fly", str(exc))
        busy = self.recording or self.flight is not None or self.upload_watch is not None
        age = self.heartbeat_age()
        if busy and age is not None and age > LINK_TIMEOUT and not self.vehicle.lost_reported:
            self.vehicle.lost_reported = True
            kept = "recording continues when it is back" if self.recording else "state kept"
            self.say_line(f"dcs: no vehicle heartbeat for {age:.0f} s (link lost?); {kept}")
        if (
            self.recording
            and not self.warned_no_wind
            and len(self.extractor) == 0
            and now - self.record_started > LINK_TIMEOUT
        ):
            self.warned_no_wind = True
            self.say_line(
                "dcs record: no WIND_COV from the vehicle yet (does it have a flow sensor?)"
            )

    def _drain(self, job: Job, sub: str, on_done: Callable[[Any], None]) -> None:
        for event in job.poll():
            self._job_event(job, sub, event, on_done)

    def _job_event(self, job: Job, sub: str, event: Event, on_done) -> None:
        if event.kind == "progress":
            last_label, last_time = self._progress_shown.get(sub, ("", 0.0))
            now = time.monotonic()
            if event.label != last_label or now - last_time >= PROGRESS_INTERVAL:
                self._progress_shown[sub] = (event.label, now)
                self.say_line(
                    f"dcs {sub}: [{event.done}/{event.total}] {event.label} ({job.elapsed:.1f} s)"
                )
        elif event.kind == "done":
            self._progress_shown.pop(sub, None)
            on_done(event.result)
        elif event.kind == "cancelled":
            self._progress_shown.pop(sub, None)
            self.say_line(f"dcs {sub}: cancelled after {job.elapsed:.1f} s")
        else:
            self._progress_shown.pop(sub, None)
            self.error_line(sub, event.message)

    def _internal_error(self, where: str, exc: Exception) -> None:
        text = f"{type(exc).__name__}: {exc}"
        if text != self._last_internal_error:  # idle_task runs at hundreds of Hz
            self._last_internal_error = text
            self.console.error(f"dcs: internal error in {where}: {one_line(text)}")

    def unload(self) -> None:
        for job in (self.plan_job, self.recon_job, self.retime_job):
            if job is not None and job.running:
                job.cancel()
        self.remove_command("dcs")
        super().unload()
