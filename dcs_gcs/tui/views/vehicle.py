"""The Vehicle view: the built-in SITL, the link, live status, upload and flight control.

All link work runs in thread workers that report back by messages; live status is read
from the library's thread-safe :class:`~dcs_gcs.link.monitor.LinkMonitor` and
:class:`~dcs_gcs.link.samples.SampleRecorder` by a UI timer, never pushed into widgets
from another thread.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.message import Message
from textual.widgets import Input, Label, ProgressBar, Static

from dcs_gcs.errors import DcsError
from dcs_gcs.tui.views.flow import draw_flow
from dcs_gcs.tui.views.plan import plan_overlays
from dcs_gcs.tui.widgets.field_map import FieldMap, Marker, Polyline

DEFAULT_URL = "udpin:127.0.0.1:14540"
TRACK_STYLE = "bold #40e0ff"
VEHICLE_STYLE = "bold black on #40e0ff"
#: Seconds to wait for the first heartbeat after opening the link (the CLI's --timeout).
HEARTBEAT_TIMEOUT = 5.0


def sitl_url(gcs_url: str) -> str:
    """The ``--connect`` URL the SITL needs to reach a ground station listening on ``gcs_url``."""
    from dcs_gcs.link.connection import ConnectionUrl

    url = ConnectionUrl.parse(gcs_url)
    if url.kind == "udpin":
        return f"udpout:{url.host or '127.0.0.1'}:{url.port}"
    if url.kind == "udpout":
        return f"udpin:{url.host}:{url.port}"
    raise DcsError(f"{gcs_url}: the built-in SITL speaks UDP; use udpin:HOST:PORT")


def sitl_args(spec, plan, gcs_url: str, speedup: float) -> list[str]:
    """``dcs-sitl`` options: with a plan, ``dcs-gcs demo``'s vehicle for it; without one, a
    vehicle in the spec's flow, geography and start. Loads the plan's flow: call it in a
    worker."""
    from dcs_gcs.mission.sitl import sitl_arguments

    argv, _ = sitl_arguments(spec, plan, speedup=speedup)
    return ["--connect", sitl_url(gcs_url), *argv]


class VehicleView(Vertical):
    """Connect, watch, upload and fly; the live track drawn over the plan."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("t", "sitl", "SITL", tooltip="Start or stop the built-in SITL vehicle"),
        Binding("c", "connect", "Connect", tooltip="Connect to the URL, or disconnect"),
        Binding("u", "upload", "Upload", tooltip="Upload the plan as a mission"),
        Binding("m", "toggle_way", "Mode", tooltip="Fly as a mission or an offboard stream"),
        Binding("g", "go", "Go", tooltip="Arm and start the mission (or the offboard stream)"),
        Binding("h", "hold", "Hold", tooltip="Pause: switch to HOLD (stops a stream)"),
        Binding("r", "resume", "Resume", tooltip="Resume the mission from the current item"),
        Binding("R", "return", "RTL", tooltip="Return to launch (RTL)"),
        Binding("L", "toggle_log", "Log", show=False, tooltip="Record the link (.tlog) on/off"),
    ]

    class CommandDone(Message):
        def __init__(self, label: str) -> None:
            super().__init__()
            self.label = label

    class StreamDone(Message):
        def __init__(self, result: Any) -> None:
            super().__init__()
            self.result = result

    class SitlStarted(Message):
        def __init__(self, sitl: Any) -> None:
            super().__init__()
            self.sitl = sitl

    class SitlStopped(Message):
        def __init__(self, code: int | None) -> None:
            super().__init__()
            self.code = code

    class Connected(Message):
        def __init__(self, conn: Any, tlog: Path | None) -> None:
            super().__init__()
            self.conn, self.tlog = conn, tlog

    class UploadProgress(Message):
        def __init__(self, done: int, total: int, label: str) -> None:
            super().__init__()
            self.done, self.total, self.label = done, total, label

    class UploadDone(Message):
        def __init__(self, result: Any, mission: Any) -> None:
            super().__init__()
            self.result, self.mission = result, mission

    class Retimed(Message):
        """The plan re-timed for an off-schedule start (flow clock)."""

        def __init__(self, plan: Any) -> None:
            super().__init__()
            self.plan = plan

    class StartNow(Message):
        """The scheduled start came (flow clock: the wait is over)."""

    class Failed(Message):
        """A link operation failed; ``what`` names it, ``error`` is the operator's line."""

        def __init__(self, what: str, error: str) -> None:
            super().__init__()
            self.what, self.error = what, error

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.sitl = None
        self.conn = None
        self.monitor = None
        self.monitor_thread = None
        self.recorder = None
        self.tlog: Path | None = None
        self.record_log = True
        self.mission = None
        self.uploaded = None  # the UploadResult of the last upload
        self.busy: set[str] = set()
        self.way = "mission"  # or "offboard"
        self.mission_state: str | None = None
        self._status_text = ""
        self.stream_stop: threading.Event | None = None
        self.stream_result = None
        self._drawn: tuple[Any, Any] = (None, None)
        self._handoff = threading.Lock()
        self._closing = False
        self.start_wait: threading.Event | None = None  # set: stop waiting for the start
        self.go_after_upload = False  # a re-timed plan: upload it, then go

    def compose(self) -> ComposeResult:
        with Horizontal():
            yield FieldMap(id="vehicle-map")
            with VerticalScroll(id="vehicle-side", classes="side"):
                with Horizontal(classes="field"):
                    yield Label("url", classes="field-label")
                    yield Input(DEFAULT_URL, id="vehicle-url", compact=True)
                with Horizontal(classes="field"):
                    yield Label("target", classes="field-label")
                    yield Input("1:1", id="vehicle-target", compact=True)
                with Horizontal(classes="field"):
                    yield Label("signing", classes="field-label")
                    yield Input(
                        "", placeholder="key, 64 hex", password=True, id="vehicle-key", compact=True
                    )
                with Horizontal(classes="field"):
                    yield Label("timeout s", classes="field-label")
                    yield Input(repr(HEARTBEAT_TIMEOUT), id="vehicle-timeout", compact=True)
                with Horizontal(classes="field"):
                    yield Label("SITL x", classes="field-label")
                    yield Input("10", id="vehicle-speedup", compact=True)
                yield Static("SITL: stopped", id="vehicle-sitl")
                yield Static("link: closed", id="vehicle-link")
                yield Static("", id="vehicle-status")
                yield Static("fly as: mission", id="vehicle-way", classes="heading")
                yield ProgressBar(total=1, id="vehicle-progress", show_eta=False)
                yield Static("nothing uploaded", id="vehicle-mission")

    @property
    def fmap(self) -> FieldMap:
        return self.query_one("#vehicle-map", FieldMap)

    def focus_default(self) -> None:
        self.draw()  # at once, not at the next status tick
        self.fmap.focus()

    def on_mount(self) -> None:
        self.set_interval(0.5, self.refresh_status)
        self._show_log_state()

    def on_unmount(self) -> None:
        self.shutdown()

    def shutdown(self) -> None:
        """Close the link and stop the SITL (on quit); a SITL or link still being started
        is stopped by its worker when it comes up."""
        with self._handoff:
            self._closing = True
        self._close_link()
        if self.sitl is not None:
            self.sitl.stop()
            self.sitl = None

    def _hand_over(self, attr: str, thing: Any, message: Message) -> None:
        """From a worker: keep ``thing`` as ``self.<attr>`` (so that :meth:`shutdown` sees it)
        and post ``message``; or, if the app is quitting, stop or close it."""
        with self._handoff:
            if not self._closing:
                setattr(self, attr, thing)
                self.post_message(message)
                return
        (thing.stop if hasattr(thing, "stop") else thing.close)()

    def say(self, text: str, severity: str = "information") -> None:
        self.app.say(text, severity=severity)

    # ------------------------------------------------------------------ SITL
    def action_sitl(self) -> None:
        if "sitl" in self.busy:
            self.say("the SITL is starting or stopping", severity="warning")
            return
        if self.sitl is not None:
            self.busy.add("sitl")
            self.query_one("#vehicle-sitl", Static).update("SITL: stopping ...")
            self._stop_sitl(self.sitl)
            return
        try:
            speedup = float(self.query_one("#vehicle-speedup", Input).value)
            if not speedup > 0:
                raise ValueError
        except ValueError:
            self.say("speed-up must be a positive number", severity="error")
            return
        try:
            target = sitl_url(self.url())
        except DcsError as exc:
            self.say(str(exc), severity="error")
            return
        plan = self.app.current_plan()
        self.busy.add("sitl")
        self.query_one("#vehicle-sitl", Static).update("SITL: starting ...")
        fitted = "fitted to the plan" if plan is not None else "no plan yet"
        self.say(f"starting SITL x{speedup:g} ({fitted}) -> {target}")
        self._start_sitl(self.app.current_spec(), plan, self.url(), speedup)

    @work(thread=True, group="sitl")
    def _start_sitl(self, spec: Any, plan: Any, url: str, speedup: float) -> None:
        from sitl.launcher import SitlProcess

        try:
            sitl = SitlProcess(sitl_args(spec, plan, url, speedup)).start()
        except Exception as exc:  # SitlError, DcsError, OSError: shown, never raised
            self.post_message(self.Failed("SITL", f"SITL failed to start: {exc}"))
            return
        self._hand_over("sitl", sitl, self.SitlStarted(sitl))

    @work(thread=True, group="sitl")
    def _stop_sitl(self, sitl: Any) -> None:
        self.post_message(self.SitlStopped(sitl.stop()))

    def on_vehicle_view_sitl_started(self, event: SitlStarted) -> None:
        self.busy.discard("sitl")
        self.sitl = event.sitl
        self.query_one("#vehicle-sitl", Static).update(f"SITL: running (pid {self.sitl.pid})")
        self.say(f"SITL running, pid {self.sitl.pid}, vehicle at {self.sitl.info.get('local')}")

    def on_vehicle_view_sitl_stopped(self, event: SitlStopped) -> None:
        self.busy.discard("sitl")
        self.sitl = None
        self.query_one("#vehicle-sitl", Static).update("SITL: stopped")
        self.say(f"SITL stopped (exit code {event.code})")

    # ------------------------------------------------------------------ link
    def url(self) -> str:
        return self.query_one("#vehicle-url", Input).value.strip() or DEFAULT_URL

    def action_toggle_log(self) -> None:
        self.record_log = not self.record_log
        self._show_log_state()
        self.say(f"link recording {'on' if self.record_log else 'off'} (from the next connect)")

    def _show_log_state(self, link: str = "closed") -> None:
        if self.conn is None:
            state = "on" if self.record_log else "off"
            self.query_one("#vehicle-link", Static).update(f"link: {link}\nlog: {state}")

    def action_connect(self) -> None:
        if "connect" in self.busy:
            self.say("already connecting", severity="warning")
            return
        if self.conn is not None:
            self._close_link()
            self._show_log_state()
            self.say("disconnected")
            return
        try:
            timeout = float(self.query_one("#vehicle-timeout", Input).value)
            if not timeout > 0:
                raise ValueError
        except ValueError:
            self.say("timeout must be a positive number of seconds", severity="error")
            return
        from dcs_gcs.link.connection import parse_target

        try:
            target = parse_target(self.query_one("#vehicle-target", Input).value)
        except DcsError as exc:
            self.say(str(exc), severity="error")
            return
        key = self.query_one("#vehicle-key", Input).value.strip() or None
        tlog = None
        if self.record_log:
            tlog = self.app.workdir / "logs" / time.strftime("dcs-%Y%m%d-%H%M%S.tlog")
        url = self.url()
        self.busy.add("connect")
        self.query_one("#vehicle-link", Static).update(f"link: connecting to {url} ...")
        self.say(f"connecting to {url} (vehicle {target[0]}:{target[1]})")
        self._connect(url, tlog, timeout, target, key)

    @work(thread=True, group="link")
    def _connect(
        self, url: str, tlog: Path | None, timeout: float, target: tuple[int, int], key
    ) -> None:
        from dcs_gcs.link.connection import MavConnection

        try:
            if tlog is not None:
                tlog.parent.mkdir(parents=True, exist_ok=True)
            conn = MavConnection(url, target=target, signing_key=key, tlog=tlog).open()
        except (DcsError, OSError) as exc:
            self.post_message(self.Failed("connect", str(exc)))
            return
        try:
            conn.wait_heartbeat(timeout)
        except DcsError as exc:
            conn.close()
            self.post_message(self.Failed("connect", str(exc)))
            return
        self._hand_over("conn", conn, self.Connected(conn, tlog))

    def on_vehicle_view_connected(self, event: Connected) -> None:
        from dcs_gcs.link.monitor import LinkMonitor, MonitorThread
        from dcs_gcs.link.samples import SampleExtractor, SampleRecorder

        self.busy.discard("connect")
        spec = self.app.current_spec()
        self.conn, self.tlog = event.conn, event.tlog
        system, component = self.conn.target
        self.monitor = LinkMonitor(spec.geo, system=system, component=component)
        self.monitor_thread = MonitorThread(self.conn, self.monitor).start()
        plan = self.app.current_plan()
        extractor = SampleExtractor(
            spec.geo,
            t0=spec.trajectory.t0,
            source=self.conn.target,
            clock=None if plan is None else plan.clock,
        )
        self.monitor.set_plan(plan)
        self.recorder = SampleRecorder(self.conn, extractor).start()
        log = f"log: {self.tlog.name}" if self.tlog else "log: off"
        self.query_one("#vehicle-link", Static).update(f"link: {self.conn.url}\n{log}")
        self.say(
            f"connected to {self.conn.url}; "
            + (f"recording {self.tlog}" if self.tlog else "not recording")
        )
        self.refresh_status()

    def _close_link(self) -> None:
        for part in (self.recorder, self.monitor_thread):
            if part is not None:
                part.stop()
        if self.conn is not None:
            self.conn.close()
        self.conn = self.monitor_thread = None

    # ------------------------------------------------------------------ upload
    def action_upload(self) -> None:
        if self.way == "offboard":
            self.say("nothing to upload in offboard mode: g streams the plan", severity="warning")
            return
        plan = self.app.current_plan()
        if plan is None:
            self.say("nothing to upload: compute a plan first (Plan view, p)", severity="warning")
            return
        if self.conn is None:
            self.say("not connected: press c to connect", severity="warning")
            return
        if "upload" in self.busy:
            self.say("an upload is in progress", severity="warning")
            return
        self.busy.add("upload")
        self.query_one("#vehicle-progress", ProgressBar).update(
            total=100, progress=0
        )  # not indeterminate: that animates
        self.query_one("#vehicle-mission", Static).update("uploading ...")
        self._upload(self.conn, plan)

    @work(thread=True, group="upload")
    def _upload(self, conn: Any, plan: Any) -> None:
        from dcs_gcs.link.fly import vehicle_kind
        from dcs_gcs.link.mission_client import MissionClient
        from dcs_gcs.mission.fence import FENCE_TYPE, prepare_mission

        def progress(done: int, total: int, label: str) -> None:
            self.post_message(self.UploadProgress(done, total, label))

        try:  # checked against the geofence (refused if it crosses it), the fence first
            mission, _ = prepare_mission(plan, vehicle=vehicle_kind(conn.last_heartbeat))
            client = MissionClient(conn)
            if mission.fence is not None:
                client.upload(mission.fence.items(), mission_type=FENCE_TYPE, progress=progress)
            result = client.upload(
                mission.items, home_item=mission.has_home_item, progress=progress
            )
        except DcsError as exc:
            self.post_message(self.Failed("upload", f"upload failed: {type(exc).__name__}: {exc}"))
            return
        self.post_message(self.UploadDone(result, mission))

    def on_vehicle_view_upload_progress(self, event: UploadProgress) -> None:
        self.query_one("#vehicle-progress", ProgressBar).update(
            total=max(event.total, 1), progress=event.done
        )
        self.query_one("#vehicle-mission", Static).update(
            f"{event.label} {event.done}/{event.total}"
        )

    def on_vehicle_view_upload_done(self, event: UploadDone) -> None:
        self.busy.discard("upload")
        r = event.result
        self.mission, self.uploaded = event.mission, r
        bar = self.query_one("#vehicle-progress", ProgressBar)
        bar.update(total=max(r.items, 1), progress=r.items)
        check = "verified" if r.verified else "not verified"
        self.query_one("#vehicle-mission", Static).update(
            f"uploaded {r.items} items, {check}\n{r.retries} retries, {r.seconds:.2f} s"
        )
        self.say(
            f"uploaded {r.items} mission items in {r.seconds:.3f} s ({r.retries} retries, {check})"
        )
        if self.go_after_upload:  # a re-timed plan (flow clock): on to the start
            self.go_after_upload = False
            self.action_go()

    def on_vehicle_view_failed(self, event: Failed) -> None:
        self.busy.discard({"SITL": "sitl"}.get(event.what, event.what))
        if event.what == "SITL":
            self.query_one("#vehicle-sitl", Static).update("SITL: failed")
        elif event.what == "connect":
            self._show_log_state("failed")
        elif event.what in ("upload", "stream"):
            self.go_after_upload = False
            self.query_one("#vehicle-progress", ProgressBar).update(total=1, progress=0)
            self.query_one("#vehicle-mission", Static).update(event.error)
        self.say(event.error, severity="error")

    # ------------------------------------------------------------------ flight
    def action_toggle_way(self) -> None:
        if "stream" in self.busy:
            self.say("stop the offboard stream first (h)", severity="warning")
            return
        self.way = "offboard" if self.way == "mission" else "mission"
        self.query_one("#vehicle-way", Static).update(f"fly as: {self.way}")
        self.say(f"flying as {'an offboard stream' if self.way == 'offboard' else 'a mission'}")

    def _control(self):
        from dcs_gcs.link.commands import PymavlinkControl

        if self.conn is None:
            self.say("not connected: press c to connect", severity="warning")
            return None
        return PymavlinkControl(self.conn)

    def action_go(self) -> None:
        plan = self.app.current_plan()
        control = self._control()
        if control is None:
            return
        if self.way == "offboard" and plan is None:
            self.say("nothing to stream: compute a plan first", severity="warning")
            return
        if self.way == "mission" and self.uploaded is None:
            self.say("upload the mission first (u)", severity="warning")
            return
        if plan is not None and not self._start_on_time(plan):
            return
        self._go(plan, control)

    def _go(self, plan: Any, control: Any) -> None:
        """Arm and start the mission, or stream the plan (the start check passed)."""
        if self.monitor is not None and plan is not None:
            self.monitor.set_plan(plan, self.mission if self.way == "mission" else None)
        if self.way == "offboard":
            if plan is None:
                self.say("nothing to stream: compute a plan first", severity="warning")
                return
            if "stream" in self.busy:
                self.say("the stream is running (h stops it)", severity="warning")
                return
            self.busy.add("stream")
            self.stream_stop = threading.Event()
            self.query_one("#vehicle-progress", ProgressBar).update(
                total=100, progress=0
            )  # not indeterminate: that animates
            self.say("streaming the plan offboard")
            self._stream(self.conn, plan, control, self.stream_stop)
            return
        self._command("start", lambda c: (c.arm(), c.start_mission()), control)

    # ------------------------------------------------------------------ start on time
    def _start_on_time(self, plan: Any) -> bool:
        """The go key's flow-clock check: True to go now; off schedule, ask (wait, re-time,
        go anyway, cancel) and return False."""
        from dcs_gcs.link.flow_clock import check_start

        if self.monitor is None:
            return True
        check = check_start(plan, self.monitor.flight.clock)
        if check.on_time:
            self.say(f"start: {check.describe()}")
            return True
        from dcs_gcs.tui.screens.schedule import ScheduleScreen

        self.say(f"off schedule: {check.describe()}", severity="warning")
        self.app.push_screen(ScheduleScreen(check), lambda c: self._off_schedule(c, check, plan))
        return False

    def _off_schedule(self, choice: str | None, check: Any, plan: Any) -> None:
        from dcs_gcs.link.flow_clock import RETIME_MARGIN

        control = self._control()
        if choice is None or control is None:
            self.say("not started: off schedule (g asks again)", severity="warning")
        elif choice == "go":
            self.say("going off schedule (flagged in the log)", severity="warning")
            self._go(plan, control)
        elif choice == "wait":
            self.start_wait = threading.Event()
            self.say(f"waiting {check.wait_seconds:.1f} s (vehicle time) for the start (h stops)")
            self._wait_for_start(plan, self.start_wait)
        else:
            t0 = check.retime_target(RETIME_MARGIN)
            self.say(f"re-timing the plan from t0 = {plan.window[0]:.6g} to {t0:.6g} ...")
            self._retime(plan, t0)

    @work(thread=True, group="start")
    def _wait_for_start(self, plan: Any, stop: threading.Event) -> None:
        from dcs_gcs.link.flow_clock import check_start

        while not stop.wait(0.05):
            check = check_start(plan, self.monitor.flight.clock)
            if check.wait_seconds <= 0:
                self.post_message(self.StartNow())
                return

    def on_vehicle_view_start_now(self, event: StartNow) -> None:
        self.start_wait = None
        self.action_go()

    @work(thread=True, group="start")
    def _retime(self, plan: Any, t0: float) -> None:
        from dcs_gcs.retime import retime_plan

        data = self.app.flow_data
        same = data is not None and data.source == plan.spec.flow.source
        reference = data.reference(plan.spec.planner.noise) if same else None
        try:
            new = retime_plan(plan, t0, reference=reference)
        except DcsError as exc:
            self.post_message(self.Failed("retime", f"re-timing failed: {exc}"))
            return
        self.post_message(self.Retimed(new))

    def on_vehicle_view_retimed(self, event: Retimed) -> None:
        from dcs_gcs.tui.views.plan import PlanView

        new = event.plan
        self.say(
            f"re-timed in {new.solver['retime_seconds']:.1f} s to t0 = {new.window[0]:.6g}: "
            f"{new.costs.line()}"
        )
        self.app.query_one(PlanView).show_plan(new)
        if self.way == "mission":
            self.go_after_upload = True
            self.action_upload()
        else:
            self.action_go()

    def action_hold(self) -> None:
        if self.start_wait is not None:
            self.start_wait.set()
            self.start_wait = None
            self.say("stopped waiting for the start")
        if self.stream_stop is not None and "stream" in self.busy:
            self.stream_stop.set()  # the streamer switches to HOLD itself
            self.say("stopping the stream (HOLD)")
            return
        control = self._control()
        if control is not None:
            self._command("hold", lambda c: c.hold(), control)

    def action_resume(self) -> None:
        if self.way == "offboard":
            self.say("resume continues a mission; for a stream press g", severity="warning")
            return
        control = self._control()
        if control is not None:
            self._command("resume", lambda c: c.set_mode("mission"), control)

    def action_return(self) -> None:
        from dcs_gcs.link.connection import mavlink

        if self.stream_stop is not None and "stream" in self.busy:
            self.stream_stop.set()
        control = self._control()
        if control is not None:
            rtl = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
            self._command("return", lambda c: c.command(rtl), control)

    @work(thread=True, group="command")
    def _command(self, label: str, action: Any, control: Any) -> None:
        try:
            action(control)
        except DcsError as exc:
            self.post_message(self.Failed("command", f"{label}: {type(exc).__name__}: {exc}"))
            return
        self.post_message(self.CommandDone(label))

    def on_vehicle_view_command_done(self, event: CommandDone) -> None:
        self.say(f"{event.label}: accepted")

    @work(thread=True, group="stream")
    def _stream(self, conn: Any, plan: Any, control: Any, stop: threading.Event) -> None:
        from dcs_gcs.link.offboard import OffboardStreamer

        def progress(done: int, total: int, label: str) -> None:
            self.post_message(self.UploadProgress(done, total, label))

        try:
            result = OffboardStreamer(conn, plan, control, stop_event=stop, progress=progress).run()
        except DcsError as exc:
            self.post_message(self.Failed("stream", f"stream failed: {type(exc).__name__}: {exc}"))
            return
        self.post_message(self.StreamDone(result))

    def on_vehicle_view_stream_done(self, event: StreamDone) -> None:
        self.busy.discard("stream")
        self.stream_result = r = event.result
        state = f"stopped: {r.aborted}" if r.aborted else "done"
        self.query_one("#vehicle-mission", Static).update(f"stream {state}")
        self.say(f"offboard stream {state}")

    # ------------------------------------------------------------------ live display
    def refresh_status(self) -> None:
        """Status panel and map from the monitor and recorder (a UI-thread timer)."""
        text = ""
        if self.monitor is not None and self.conn is not None:
            s = self.monitor.status()
            beat = f"{s.heartbeat_age:.1f} s ago" if s.heartbeat_age < 1e9 else "none"
            pos = "-" if s.x is None else f"x {s.x:.3f} y {s.y:.3f}"
            item = "-" if s.mission_seq is None else f"{s.mission_seq}"
            if s.mission_total:
                item += f"/{s.mission_total}"
            if s.mission_state:
                item += f" {s.mission_state.lower()}"
            self._watch_mission(s.mission_state)
            text = (
                f"heartbeat {beat} {'[green]alive[/]' if s.alive else '[b red]LOST[/]'}\n"
                f"mode {s.mode}  {'[b]ARMED[/]' if s.armed else 'disarmed'}\n"
                f"pos {pos}\nitem {item}\n"
                f"{s.rate:.0f} msg/s  loss {100 * s.loss:.1f} %\n"
                f"{s.clock.line()}"  # the flow clock
            )
        if text != self._status_text:  # an update re-lays out the panel: only on change
            self._status_text = text
            self.query_one("#vehicle-status", Static).update(text)
        if self.app.query_one("#tabs").active == "vehicle":
            self.draw()

    def _watch_mission(self, state: str | None) -> None:
        """Log the mission's state changes once each (started, paused, complete)."""
        if state == self.mission_state:
            return
        previous, self.mission_state = self.mission_state, state
        if previous is None or state is None:
            return
        if state == "COMPLETE":
            track = self.recorder.track() if self.recorder is not None else None
            n = len(self.recorder.samples()) if self.recorder is not None else 0
            where = f" at ({track.x[-1]:.3f}, {track.y[-1]:.3f})" if track and len(track) else ""
            self.say(f"mission complete{where}; {n} flow samples recorded")
        else:
            self.say(f"mission {state.lower().replace('_', ' ')}")

    def draw(self) -> None:
        """The flow at the plan's start time, the plan, the live track; redrawn on change."""
        data = self.app.flow_data
        if data is None:
            return
        spec, plan = self.app.current_spec(), self.app.current_plan()
        track = self.recorder.track() if self.recorder is not None else None
        field_key = (id(data), spec.trajectory.t0)
        overlay_key = (field_key, id(plan), id(spec), None if track is None else len(track))
        if field_key != self._drawn[0]:
            draw_flow(self.fmap, data, spec.trajectory.t0)
        if overlay_key != self._drawn[1]:
            markers, paths = plan_overlays(spec, plan)
            if track is not None and len(track):
                paths.append(Polyline(np.column_stack([track.x, track.y]), "·", TRACK_STYLE))
                markers.append(Marker(float(track.x[-1]), float(track.y[-1]), "◆", VEHICLE_STYLE))
            self.fmap.set_overlays(markers, paths)
        self._drawn = (field_key, overlay_key)
