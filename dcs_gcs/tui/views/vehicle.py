"""The Vehicle view: the built-in SITL, the link, live status, upload and flight control.

All link work runs in thread workers that report back by messages; live status is read
from the library's thread-safe :class:`~dcs_gcs.link.monitor.LinkMonitor` and
:class:`~dcs_gcs.link.samples.SampleRecorder` by a UI timer, never pushed into widgets
from another thread. Commands go through pymavlink (:class:`PymavlinkControl`) or MAVSDK
(:class:`MavsdkLink` bridged on the same link, so that the log and the samples see its
traffic), as ``dcs-gcs fly --via`` does.

Safety: arming and starting, RTL, and disconnecting or quitting while the vehicle is armed
ask first (:class:`~dcs_gcs.tui.screens.confirm.ConfirmScreen`), unless the app was
started with ``--yes`` or the spec says ``mission.confirm = false``. An RTL whose straight
line home crosses the geofence is asked about even then, and refused without a question
when confirmations are off. At the end of a mission the vehicle is put in HOLD and the
flow samples stop (as ``dcs-gcs fly`` does).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.message import Message
from textual.widgets import Input, Label, ProgressBar, Static

from dcs_gcs.errors import DcsError
from dcs_gcs.tui.progress import PostedProgress
from dcs_gcs.tui.views.flow import draw_flow
from dcs_gcs.tui.views.plan import plan_overlays
from dcs_gcs.tui.widgets.field_map import FieldMap, Marker, Polyline

DEFAULT_URL = "udpin:127.0.0.1:14540"
TRACK_STYLE = "bold #40e0ff"
VEHICLE_STYLE = "bold black on #40e0ff"
#: Seconds to wait for the first heartbeat after opening the link (the CLI's --timeout).
HEARTBEAT_TIMEOUT = 5.0
#: The command backends (``dcs-gcs fly --via``).
BACKENDS = ("pymavlink", "mavsdk")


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


def upload_items(conn: Any, control: Any, items: list, *, fence: bool, home_item: bool, progress):
    """Upload and verify mission (or, with ``fence``, geofence) ``items`` through the
    backend of ``control`` (MAVSDK's MissionRaw, else pymavlink's mission client)."""
    from dcs_gcs.link.mission_client import MissionClient
    from dcs_gcs.mission.fence import FENCE_TYPE

    if control.name == "mavsdk":
        if fence:
            return control.upload_fence(items)
        return control.upload(items, home_item=home_item, progress=progress)
    client = MissionClient(conn)
    if fence:
        return client.upload(items, mission_type=FENCE_TYPE, progress=progress)
    return client.upload(items, home_item=home_item, progress=progress)


def resume_mission(control: Any) -> None:
    """Continue the mission from its current item (MAVSDK: start it again)."""
    if control.name == "mavsdk":
        control.start_mission()
    else:
        control.set_mode("mission")


def describe_crossings(crossings: list) -> str:
    """``keep-out 1 (12 m into it), domain (3 m outside)``."""
    return ", ".join(
        f"{poly.name} ({metres:.0f} m {'outside' if poly.inclusion else 'into it'})"
        for poly, metres in crossings
    )


def status_text(s: Any) -> Text:
    """The operator's lines of a :class:`~dcs_gcs.link.monitor.VehicleStatus`."""
    t = Text()
    beat = f"{s.heartbeat_age:.1f} s" if s.heartbeat_age < 1e9 else "none"
    t.append("alive" if s.alive else "LOST", "green" if s.alive else "bold red")
    t.append(f" {beat} · {s.rate:.0f} msg/s · loss {100 * s.loss:.1f} %\n")
    t.append(f"{s.mode} ")
    t.append("ARMED" if s.armed else "disarmed", "bold" if s.armed else "")
    item = "-" if s.mission_seq is None else f"{s.mission_seq}"
    if s.mission_total:
        item += f"/{s.mission_total}"
    if s.mission_state:
        item += f" {s.mission_state.lower().replace('_', ' ')}"
    t.append(f" · item {item}\n")
    t.append("pos -\n" if s.x is None else f"pos x {s.x:.3f} y {s.y:.3f}\n")
    speed = "-" if s.ground_speed is None else f"{s.ground_speed:.2f} m/s"
    heading = "-" if s.heading is None else f"{s.heading:03.0f}°"
    t.append(f"speed {speed} · hdg {heading}\n")
    dist = "-" if s.distance_to_item is None else f"{s.distance_to_item:.0f} m"
    eta = "-" if s.eta_to_item is None else f"{s.eta_to_item:.0f} s"
    t.append(f"next item {dist} · ETA {eta}\n")
    if s.battery_remaining is None and s.battery_voltage is None:
        t.append("battery -")
    else:
        pct = "" if s.battery_remaining is None else f" {100 * s.battery_remaining:.0f} %"
        volts = "" if s.battery_voltage is None else f" {s.battery_voltage:.1f} V"
        t.append(f"battery{pct}{volts}")
        if s.battery_state not in (None, "OK", "UNDEFINED"):
            t.append(f" {s.battery_state}", "bold red")
    sats = "" if s.gps_satellites is None else f" {s.gps_satellites} sats"
    t.append(f"\nGPS {(s.gps_fix or '-').replace('_FIX', '')}{sats}\n")
    breaches = "" if s.fence_breaches is None else f" · {s.fence_breaches} breaches"
    if s.fence_breached:
        t.append("fence BREACHED", "bold red")
        t.append(breaches)
    elif s.fence_present:
        t.append(f"fence {'on' if s.fence_enabled else 'off'}{breaches}")
    else:
        t.append("no fence")
    t.append(f"\n{s.clock.line()}")  # the flow clock: flow time, the plan's window, arrivals
    if s.statustext:
        t.append(f"\n{s.statustext}", "dim")
    return t


class VehicleView(Vertical):
    """Connect, watch, upload and fly; the live track drawn over the plan."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("t", "sitl", "SITL", tooltip="Start or stop the built-in SITL vehicle"),
        Binding("c", "connect", "Connect", tooltip="Connect to the URL, or disconnect"),
        Binding("l", "load_plan", "Load", show=False, tooltip="Load a plan (plan.json) to fly"),
        Binding("u", "upload", "Upload", tooltip="Upload the plan as a mission (and the fence)"),
        Binding("m", "toggle_way", "Mode", tooltip="Fly as a mission or an offboard stream"),
        Binding("v", "toggle_via", "Via", show=False, tooltip="Commands via pymavlink or MAVSDK"),
        Binding("g", "go", "Go", tooltip="Arm and start the mission (or the offboard stream)"),
        Binding("h", "hold", "Hold", tooltip="Pause: switch to HOLD (stops a stream)"),
        Binding("r", "resume", "Resume", tooltip="Resume the mission from the current item"),
        Binding("R", "return", "RTL", tooltip="Return to launch (RTL), checked against the fence"),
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
        def __init__(self, conn: Any, control: Any, tlog: Path | None) -> None:
            super().__init__()
            self.conn, self.backend, self.tlog = conn, control, tlog

    class UploadProgress(Message):
        def __init__(self, done: float, total: int, label: str) -> None:
            super().__init__()
            self.done, self.total, self.label = done, total, label

    class UploadChecked(Message):
        """The mission was checked against the geofence: ``warnings`` (near misses, a land
        fence that covers little of the land)."""

        def __init__(self, warnings: list[str]) -> None:
            super().__init__()
            self.warnings = warnings

    class UploadDone(Message):
        """``result`` of the mission upload (None: fence only), ``fence`` the fence
        uploaded (None: none) and its ``fence_result``."""

        def __init__(self, result: Any, mission: Any, plan: Any, fence_result: Any = None):
            super().__init__()
            self.result, self.mission, self.fence_result = result, mission, fence_result
            self.plan = plan

    class FenceBuilt(Message):
        """The plan's geofence, built for an RTL check (None: it could not be)."""

        def __init__(self, fence: Any, error: str = "") -> None:
            super().__init__()
            self.fence, self.error = fence, error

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
        self.control = None  # PymavlinkControl or MavsdkLink on self.conn
        self.monitor = None
        self.monitor_thread = None
        self.recorder = None
        self.sampling = False  # the recorder takes flow samples
        self.tlog: Path | None = None
        self.record_log = True
        self.mission = None
        self.uploaded = None  # the UploadResult of the last mission upload
        self.uploaded_plan = None  # the plan it was made from
        self.fence = None  # the Fence on the vehicle (uploaded), or built for an RTL check
        self.upload_warnings: list[str] = []
        self.busy: set[str] = set()
        self.way = "mission"  # or "offboard"
        self.via = "pymavlink"  # or "mavsdk"
        self.mission_state: str | None = None
        self._status_text: Any = None
        self.stream_stop: threading.Event | None = None
        self.stream_result = None
        self._after_stream: Any = None  # run when the stream has ended (an RTL asked for)
        self._drawn: tuple[Any, Any] = (None, None)
        self._handoff = threading.Lock()
        self._closing = False
        self.start_wait: threading.Event | None = None  # set: stop waiting for the start
        self.go_after_upload = False  # a re-timed plan: upload it, then go

    def compose(self) -> ComposeResult:
        with Horizontal():
            yield FieldMap(id="vehicle-map")
            with VerticalScroll(id="vehicle-side", classes="side"):
                yield Static("not connected (c connects)", id="vehicle-status")
                # the flow clock's line (flow time, the plan's window, schedule): issue 11
                yield Static("", id="vehicle-clock")
                yield Static("", id="vehicle-way", classes="heading")
                yield ProgressBar(total=1, id="vehicle-progress", show_eta=False)
                yield Static("nothing uploaded", id="vehicle-mission")
                yield Static("SITL: stopped", id="vehicle-sitl")
                yield Static("link: closed", id="vehicle-link")
                yield Label("connection", classes="heading")
                with Horizontal(classes="field"):
                    yield Label("url", classes="field-label")
                    yield Input(DEFAULT_URL, id="vehicle-url", compact=True, select_on_focus=False)
                with Horizontal(classes="field"):
                    yield Label("target", classes="field-label")
                    yield Input("1:1", id="vehicle-target", compact=True, select_on_focus=False)
                with Horizontal(classes="field"):
                    yield Label("signing", classes="field-label")
                    yield Input(
                        "",
                        placeholder="key, 64 hex",
                        password=True,
                        id="vehicle-key",
                        compact=True,
                        select_on_focus=False,
                    )
                with Horizontal(classes="field"):
                    yield Label("timeout s", classes="field-label")
                    yield Input(
                        repr(HEARTBEAT_TIMEOUT),
                        id="vehicle-timeout",
                        compact=True,
                        select_on_focus=False,
                    )
                with Horizontal(classes="field"):
                    yield Label("SITL x", classes="field-label")
                    yield Input("10", id="vehicle-speedup", compact=True, select_on_focus=False)

    @property
    def fmap(self) -> FieldMap:
        return self.query_one("#vehicle-map", FieldMap)

    def focus_default(self) -> None:
        self.draw()  # at once, not at the next status tick
        self.fmap.focus()

    def on_mount(self) -> None:
        self.via = getattr(self.app, "via", "pymavlink")
        self.query_one("#vehicle-clock").display = False
        self._show_way()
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

    def _hand_over(self, things: dict[str, Any], message: Message, close: Any) -> None:
        """From a worker: keep ``things`` as attributes (so that :meth:`shutdown` sees them)
        and post ``message``; or, if the app is quitting, ``close()`` them."""
        with self._handoff:
            if not self._closing:
                for attr, thing in things.items():
                    setattr(self, attr, thing)
                self.post_message(message)
                return
        close()

    def say(self, text: str, severity: str = "information") -> None:
        self.app.say(text, severity=severity)

    def armed_status(self):
        """The vehicle's status while the link is up and it is armed, else None."""
        if self.monitor is None or self.conn is None:
            return None
        status = self.monitor.status()
        return status if status.armed else None

    def leaving_consequence(self, action: str) -> str | None:
        """What ``action`` ("quit", "disconnect") does to an armed vehicle; None if it is
        not armed (or not known to be)."""
        status = self.armed_status()
        if status is None and "stream" not in self.busy:
            return None
        state = f"ARMED in {status.mode}" if status is not None else "streamed to"
        parts = []
        if "stream" in self.busy:
            parts.append("the offboard stream stops")
        if action == "quit" and self.sitl is not None:
            parts.append("quitting stops the SITL and the link")
        else:
            verb = "quitting" if action == "quit" else "disconnecting"
            parts.append(
                f"{verb} closes the link: the vehicle goes on without a ground station "
                "(its link-loss failsafe decides what it does)"
            )
        return f"the vehicle is {state}: " + "; ".join(parts)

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
        self._hand_over({"sitl": sitl}, self.SitlStarted(sitl), sitl.stop)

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

    def action_toggle_via(self) -> None:
        if self.conn is not None or "connect" in self.busy:
            self.say("disconnect first (c) to change the backend", severity="warning")
            return
        self.via = BACKENDS[(BACKENDS.index(self.via) + 1) % len(BACKENDS)]
        self._show_way()
        self.say(f"commands and uploads via {self.via} (from the next connect)")

    def _show_way(self) -> None:
        self.query_one("#vehicle-way", Static).update(f"fly as {self.way} via {self.via}")

    def action_connect(self) -> None:
        if "connect" in self.busy:
            self.say("already connecting", severity="warning")
            return
        if self.conn is not None:
            consequence = self.leaving_consequence("disconnect")
            if consequence is None:
                self._disconnect()
            else:
                self.app.ask(
                    "Disconnect from an armed vehicle?",
                    consequence,
                    self._disconnect,
                    yes="Disconnect",
                )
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
        self.say(f"connecting to {url} (vehicle {target[0]}:{target[1]}, via {self.via})")
        self._connect(url, tlog, timeout, target, key, self.via)

    def _disconnect(self) -> None:
        if self.stream_stop is not None:
            self.stream_stop.set()
        self._close_link()
        self._show_log_state()
        self.say("disconnected")

    @work(thread=True, group="link")
    def _connect(
        self, url: str, tlog: Path | None, timeout: float, target: tuple[int, int], key, via: str
    ) -> None:
        from dcs_gcs.link.commands import PymavlinkControl
        from dcs_gcs.link.connection import MavConnection

        try:
            if tlog is not None:
                tlog.parent.mkdir(parents=True, exist_ok=True)
            conn = MavConnection(
                url,
                target=target,
                signing_key=key,
                tlog=tlog,
                heartbeat_interval=0.0 if via == "mavsdk" else 1.0,  # MAVSDK sends its own
            ).open()
        except (DcsError, OSError) as exc:
            self.post_message(self.Failed("connect", str(exc)))
            return
        control = None
        try:
            if via == "mavsdk":  # MAVSDK speaks first (a listening vehicle learns us from it)
                from dcs_gcs.link.mavsdk_backend import MavsdkLink

                control = MavsdkLink(conn=conn, target=target, timeout=timeout)
            else:
                control = PymavlinkControl(conn)
            conn.wait_heartbeat(timeout)
        except DcsError as exc:
            if control is not None:
                control.close()
            conn.close()
            self.post_message(self.Failed("connect", str(exc)))
            return

        def close() -> None:
            control.close()
            conn.close()

        things = {"conn": conn, "control": control}
        self._hand_over(things, self.Connected(conn, control, tlog), close)

    def on_vehicle_view_connected(self, event: Connected) -> None:
        from dcs_gcs.link.monitor import LinkMonitor, MonitorThread
        from dcs_gcs.link.samples import SampleExtractor, SampleRecorder

        self.busy.discard("connect")
        spec = self.app.current_spec()
        self.conn, self.control, self.tlog = event.conn, event.backend, event.tlog
        system, component = self.conn.target
        self.monitor = LinkMonitor(spec.geo, system=system, component=component)
        if self.mission is not None:
            self.monitor.set_mission(self.mission.items)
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
        self.sampling = True
        log = f"log: {self.tlog.name}" if self.tlog else "log: off"
        self.query_one("#vehicle-link", Static).update(
            f"link: {self.conn.url} ({self.control.name})\n{log}"
        )
        self.say(
            f"connected to {self.conn.url} via {self.control.name}; "
            + (f"recording {self.tlog}" if self.tlog else "not recording")
        )
        self.refresh_status()

    def _close_link(self) -> None:
        for part in (self.recorder, self.monitor_thread):
            if part is not None:
                part.stop()
        if self.control is not None:
            self.control.close()
        if self.conn is not None:
            self.conn.close()
        self.conn = self.monitor_thread = self.control = None
        self.sampling = False

    def _stop_sampling(self, why: str) -> None:
        """Stop taking flow samples (the track and samples so far are kept)."""
        if self.recorder is not None and self.sampling:
            self.recorder.stop()
            self.sampling = False
            n = len(self.recorder.samples())
            self.say(f"flow sampling stopped ({why}): {n} samples kept")

    def _start_sampling(self) -> None:
        if self.recorder is not None and not self.sampling:
            self.recorder.start()
            self.sampling = True

    # ------------------------------------------------------------------ plan
    def action_load_plan(self) -> None:
        from dcs_gcs.tui.screens.pick import FilePicker

        def load(path: Path | None) -> None:
            if path is not None:
                self.app.query_one("#plan-view").load_plan(path)
                self.draw()

        self.app.push_screen(
            FilePicker(self.app.workdir, (".json",), title="Load a plan to fly"), load
        )

    # ------------------------------------------------------------------ upload
    def action_upload(self) -> None:
        plan = self.app.current_plan()
        if plan is None:
            self.say("nothing to upload: compute a plan first (Plan view, p)", severity="warning")
            return
        if self.way == "offboard" and not plan.spec.mission.fence:
            self.say(
                "nothing to upload in offboard mode (mission.fence = false): g streams the plan",
                severity="warning",
            )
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
        what = "the geofence (g streams the plan)" if self.way == "offboard" else "the mission"
        self.query_one("#vehicle-mission", Static).update(f"uploading {what} ...")
        self._upload(self.conn, self.control, plan, self.way)

    @work(thread=True, group="upload")
    def _upload(self, conn: Any, control: Any, plan: Any, way: str) -> None:
        from dcs_gcs.link.fly import vehicle_kind
        from dcs_gcs.mission.fence import prepare_mission

        progress = PostedProgress(self, self.UploadProgress)
        try:  # checked against the geofence (refused if it crosses it), the fence first
            mission, warnings = prepare_mission(plan, vehicle=vehicle_kind(conn.last_heartbeat))
            self.post_message(self.UploadChecked(warnings))
            fence_result = result = None
            if mission.fence is not None:
                fence_result = upload_items(
                    conn,
                    control,
                    mission.fence.items(),
                    fence=True,
                    home_item=False,
                    progress=progress,
                )
            if way == "mission":
                result = upload_items(
                    conn,
                    control,
                    mission.items,
                    fence=False,
                    home_item=mission.has_home_item,
                    progress=progress,
                )
        except DcsError as exc:
            self.post_message(self.Failed("upload", f"upload failed: {type(exc).__name__}: {exc}"))
            return
        self.post_message(self.UploadDone(result, mission, plan, fence_result))

    def on_vehicle_view_upload_progress(self, event: UploadProgress) -> None:
        self.query_one("#vehicle-progress", ProgressBar).update(
            total=max(event.total, 1), progress=event.done
        )
        self.query_one("#vehicle-mission", Static).update(
            f"{event.label} {event.done:g}/{event.total}"
        )

    def on_vehicle_view_upload_checked(self, event: UploadChecked) -> None:
        self.upload_warnings = list(event.warnings)
        for warning in event.warnings:
            self.say(f"geofence: {warning}", severity="warning")

    def on_vehicle_view_upload_done(self, event: UploadDone) -> None:
        self.busy.discard("upload")
        r, mission = event.result, event.mission
        lines = []
        if mission.fence is not None:
            self.fence = mission.fence
            f = event.fence_result
            n = len(mission.fence)
            lines.append(f"fence: {n} polygon{'s' if n != 1 else ''}, {f.items} items")
            self.say(f"uploaded the {mission.fence.describe()} in {f.seconds:.3f} s")
        bar = self.query_one("#vehicle-progress", ProgressBar)
        if r is not None:
            self.mission, self.uploaded, self.uploaded_plan = mission, r, event.plan
            if self.monitor is not None:
                self.monitor.set_mission(mission.items)
            bar.update(total=max(r.items, 1), progress=r.items)
            check = "verified" if r.verified else "not verified"
            lines.insert(
                0, f"uploaded {r.items} items, {check}\n{r.retries} retries, {r.seconds:.2f} s"
            )
            self.say(
                f"uploaded {r.items} mission items in {r.seconds:.3f} s ({r.retries} retries, "
                f"{check})"
            )
        else:
            bar.update(total=1, progress=1)
        if self.upload_warnings:
            n = len(self.upload_warnings)
            lines.append(f"{n} fence warning{'s' if n > 1 else ''} (log)")
        self.query_one("#vehicle-mission", Static).update("\n".join(lines))
        if self.go_after_upload and r is not None:  # a re-timed plan (flow clock): on to the start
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
        self._show_way()
        self.say(f"flying as {'an offboard stream' if self.way == 'offboard' else 'a mission'}")

    def _connected(self) -> bool:
        if self.conn is None:
            self.say("not connected: press c to connect", severity="warning")
            return False
        return True

    def _vehicle_words(self) -> str:
        """``PX4 boat 1:1 at udpin:...`` and whether it is armed."""
        from dcs_gcs.link.commands import is_armed
        from dcs_gcs.link.connection import mavlink
        from dcs_gcs.link.fly import vehicle_kind

        hb = self.conn.last_heartbeat
        ap = "ArduPilot" if hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA else "PX4"
        t_sys, t_comp = self.conn.target
        armed = "armed already" if is_armed(hb) else "disarmed"
        return f"{ap} {vehicle_kind(hb) or 'vehicle'} {t_sys}:{t_comp} at {self.conn.url} ({armed})"

    def action_go(self) -> None:
        plan = self.app.current_plan()
        if not self._connected():
            return
        if plan is None:
            self.say("nothing to fly: compute or load a plan first", severity="warning")
            return
        seconds = float(plan.spec.geo.to_seconds(plan.trajectory.duration))
        warnings = list(self.upload_warnings)
        if self.fence is None and plan.spec.mission.fence:
            warnings.append("no geofence uploaded to the vehicle yet (u uploads it)")
        if self.way == "offboard":
            if "stream" in self.busy:
                self.say("the stream is running (h stops it)", severity="warning")
                return
            what = (
                f"ARM it and stream the plan as offboard setpoints ({seconds:.0f} s planned); "
                "it holds at the end"
            )
        else:
            if self.uploaded is None:
                self.say("upload the mission first (u)", severity="warning")
                return
            if self.uploaded_plan is not plan:
                self.say("the uploaded mission is another plan's: upload this one (u)", "warning")
                return
            what = (
                f"ARM it and start the uploaded mission ({len(self.mission)} items, "
                f"{seconds:.0f} s planned); it is put in HOLD at the end"
            )
        self.app.ask(
            "Arm and start?",
            f"{self._vehicle_words()}: {what}",
            lambda: self._confirmed(plan),
            warnings=warnings,
            yes="Arm and start",
        )

    def _confirmed(self, plan: Any) -> None:
        """The start confirmed: the flow-clock check, then the start (off schedule: the
        operator's choice, :meth:`_off_schedule`)."""
        if self._start_on_time(plan):
            self._go(plan)

    def _go(self, plan: Any) -> None:
        """Arm and start the mission, or stream the plan (confirmed, the start check passed)."""
        if not self._connected():
            return
        if self.monitor is not None:
            self.monitor.set_plan(plan, self.mission if self.way == "mission" else None)
        self._start_sampling()
        if self.way == "mission":
            self._command("start", lambda c: (c.arm(), c.start_mission()), self.control)
        else:
            self._start_stream(plan)

    def _start_stream(self, plan: Any) -> None:
        if "stream" in self.busy:
            return
        self.busy.add("stream")
        self.stream_stop = threading.Event()
        self.query_one("#vehicle-progress", ProgressBar).update(
            total=100, progress=0
        )  # not indeterminate: that animates
        self.say("streaming the plan offboard")
        self._stream(self.conn, plan, self.control, self.stream_stop)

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

        if choice is None or not self._connected():
            self.say("not started: off schedule (g asks again)", severity="warning")
        elif choice == "go":
            self.say("going off schedule (flagged in the log)", severity="warning")
            self._go(plan)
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
        plan = self.app.current_plan()
        if plan is not None:
            self._confirmed(plan)  # confirmed before the countdown: checked again, started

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
        if self._connected():
            self._command("hold", lambda c: c.hold(), self.control)

    def action_resume(self) -> None:
        if self.way == "offboard":
            self.say("resume continues a mission; for a stream press g", severity="warning")
            return
        if self._connected():
            self._command("resume", resume_mission, self.control)

    def action_return(self) -> None:
        if not self._connected():
            return
        plan = self.app.current_plan()
        if self.fence is None and plan is not None and plan.spec.mission.fence:
            self.say("checking the way home against the plan's geofence ...")
            self._build_fence(plan)
            return
        self._ask_return()

    @work(thread=True, group="fence")
    def _build_fence(self, plan: Any) -> None:
        from dcs_gcs.mission.fence import plan_fence

        try:
            fence = plan_fence(plan)
        except DcsError as exc:
            self.post_message(self.FenceBuilt(None, str(exc)))
            return
        self.post_message(self.FenceBuilt(fence))

    def on_vehicle_view_fence_built(self, event: FenceBuilt) -> None:
        if event.fence is None:
            self.say(f"the way home is not checked: {event.error}", severity="warning")
        self.fence = event.fence
        self._ask_return(checked=event.fence is not None)

    def _ask_return(self, checked: bool = True) -> None:
        """Ask before an RTL, with the straight way home checked against the fence."""
        if self.conn is None:
            return
        plan = self.app.current_plan()
        geo = (plan.spec if plan is not None else self.app.current_spec()).geo
        s = self.monitor.status()
        warnings, crossings = [], []
        if s.home is None or s.lat is None:
            warnings.append("home or position not known yet: the way home is not checked")
            where = "its home"
        else:
            hx, hy = geo.geodetic_to_domain(*s.home)
            north, east, _ = geo.geodetic_to_ned([s.lat, s.home[0]], [s.lon, s.home[1]], geo.alt)
            metres = float(np.hypot(north[1] - north[0], east[1] - east[0]))
            where = f"its home at ({float(hx):.3f}, {float(hy):.3f}), {metres:.0f} m away"
            if self.fence is not None:
                crossings = self.fence.crossings((s.lat, s.lon), s.home, geo)
            elif checked:
                warnings.append("no geofence known (no plan): the way home is not checked")
        stream = "; the offboard stream stops first" if "stream" in self.busy else ""
        text = f"{self._vehicle_words()}: it returns in a straight line to {where}{stream}"
        if crossings:
            crossed = describe_crossings(crossings)
            if not self.app.confirmations():
                self.say(
                    f"RTL refused: the straight line home crosses the geofence: {crossed}",
                    severity="error",
                )
                return
            warnings.insert(
                0,
                f"the straight line home crosses the geofence: {crossed}; "
                "the built-in SITL refuses this RTL, an autopilot without the "
                "fence flies through",
            )
            self.app.ask(
                "Return to launch across the fence?",
                text,
                self._return,
                warnings=warnings,
                yes="RTL anyway",
                always=True,
            )
            return
        self.app.ask("Return to launch?", text, self._return, warnings=warnings, yes="RTL")

    def _return(self) -> None:
        if not self._connected():
            return
        if self.stream_stop is not None and "stream" in self.busy:
            self.stream_stop.set()  # RTL once the streamer has let go (it holds first)
            self._after_stream = self._return
            return
        self._command("return", lambda c: c.return_to_launch(), self.control)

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

        progress = PostedProgress(self, self.UploadProgress)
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
        self._stop_sampling("the stream ended")
        after, self._after_stream = self._after_stream, None
        if after is not None:
            after()

    # ------------------------------------------------------------------ live display
    def refresh_status(self) -> None:
        """Status panel and map from the monitor and recorder (a UI-thread timer)."""
        text: Any = "not connected (c connects)"
        if self.monitor is not None and self.conn is not None:
            s = self.monitor.status()
            self._watch_mission(s.mission_state)
            text = status_text(s)
        if text != self._status_text:  # an update re-lays out the panel: only on change
            self._status_text = text
            self.query_one("#vehicle-status", Static).update(text)
        if self.app.query_one("#tabs").active == "vehicle":
            self.draw()

    def _watch_mission(self, state: str | None) -> None:
        """Log the mission's state changes once each (started, paused, complete); at the
        end, HOLD and no more flow samples (as ``dcs-gcs fly``)."""
        if state == self.mission_state:
            return
        previous, self.mission_state = self.mission_state, state
        if previous is None or state is None:
            return
        if state == "COMPLETE":
            track = self.recorder.track() if self.recorder is not None else None
            where = f" at ({track.x[-1]:.3f}, {track.y[-1]:.3f})" if track and len(track) else ""
            self.say(f"mission complete{where}; holding")
            self._stop_sampling("mission complete")
            if self.control is not None:
                self._command("hold after the mission", lambda c: c.hold(), self.control)
        else:
            self.say(f"mission {state.lower().replace('_', ' ')}")

    def draw(self) -> None:
        """The flow at the plan's start time, the plan, the live track and the vehicle;
        redrawn on change."""
        data = self.app.flow_data
        if data is None:
            return
        spec, plan = self.app.current_spec(), self.app.current_plan()
        track = self.recorder.track() if self.recorder is not None else None
        here = None
        if self.monitor is not None and self.conn is not None:
            s = self.monitor.status()
            here = None if s.x is None else (round(s.x, 4), round(s.y, 4))
        elif track is not None and len(track):
            here = (float(track.x[-1]), float(track.y[-1]))
        field_key = (id(data), spec.trajectory.t0, spec.geo.length_scale)
        overlay_key = (field_key, id(plan), id(spec), None if track is None else len(track), here)
        if field_key != self._drawn[0]:
            draw_flow(self.fmap, data, spec.trajectory.t0, spec.geo.length_scale)
        if overlay_key != self._drawn[1]:
            markers, paths = plan_overlays(spec, plan)
            if track is not None and len(track):
                paths.append(Polyline(np.column_stack([track.x, track.y]), "·", TRACK_STYLE))
            if here is not None:
                markers.append(Marker(here[0], here[1], "◆", VEHICLE_STYLE))
            self.fmap.set_overlays(markers, paths)
        self._drawn = (field_key, overlay_key)
