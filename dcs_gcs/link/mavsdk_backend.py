"""The MAVSDK path: mission upload, download-compare, start, progress, arming and offboard
through the ``mavsdk`` 4 library (its embedded C++ core, no ``mavsdk_server``).

:class:`MavsdkLink` talks to one autopilot with MAVSDK's blocking API (``mavsdk.Mavsdk``
and the plugins under ``mavsdk.plugins``; the ``mavsdk.asyncio`` API wraps the same calls in
executor threads, and the ground station is threaded). Missions go through ``MissionRaw``,
which sends the items as they are, so ArduPilot's home item 0 works too; after an upload
the mission is downloaded back and compared item by item as on the pymavlink path. Results
are the same :class:`~dcs_gcs.link.mission_client.UploadResult` and the errors the same
named :class:`~dcs_gcs.link.mission_client.MissionError` subclasses (MAVSDK reports no
retry counts: they are 0).

Two transports:

- *native*: MAVSDK opens the link itself (``MavsdkLink(url)``, the URL in either form);
- *bridged*: ``MavsdkLink(conn=MavConnection(...))`` adds a ``raw://`` connection and
  shares the pymavlink link: every packet the vehicle sends is handed to MAVSDK, and every
  packet MAVSDK sends goes out through the connection, so the ``.tlog``, the flow samples
  and the heartbeat watch see MAVSDK's traffic exactly as the pymavlink path's. ``fly``
  uses this. (MAVSDK's raw interface adds latency: a 100-item upload + download takes
  about 3 times as long as native on loopback.)

Limits of mavsdk 4.1: no MAVLink 2 signing (no API for a key), so a signing key is refused
with :class:`MavsdkUnsupported`; only an autopilot at component 1 is addressed; offboard
setpoints are also repeated by MAVSDK itself at 20 Hz of wall time when we send none for
50 ms.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import threading
import time
from typing import Any

from dcs_gcs.errors import Cancelled, LinkError
from dcs_gcs.link.commands import CommandDenied, CommandError, CommandTimeout, Setpoint
from dcs_gcs.link.connection import ConnectionUrl, MavConnection, NoHeartbeat, parse_target
from dcs_gcs.link.mission_client import (
    _UNSCALED_FRAMES,
    AckTimeout,
    MissingRequests,
    MissionError,
    MissionRejected,
    MissionTypeMismatch,
    RequestRangeError,
    TransferResult,
    UploadResult,
    _wire_xy,
    compare_missions,
    result_name,
)
from dcs_gcs.mission.items import MissionItem
from dcs_gcs.progress import ProgressFn, report

log = logging.getLogger("dcs_gcs.mavsdk")
log.addHandler(logging.NullHandler())
log.propagate = False  # MAVSDK's warnings go into error messages, not onto the console
#: MAVSDK's latest warnings and errors, newest last (their words end our error messages).
_recent: collections.deque[str] = collections.deque(maxlen=8)

#: Mission messages of the vehicle watched on a shared link.
_WATCHED = frozenset({"MISSION_ACK", "MISSION_REQUEST_INT", "MISSION_REQUEST"})
#: Extra wall seconds allowed for an upload beyond MAVSDK's own protocol timeouts.
UPLOAD_TIMEOUT = 30.0


class MavsdkUnsupported(LinkError):
    """Something the MAVSDK path cannot do (signing, a non-autopilot component)."""


# --------------------------------------------------------------------------- errors
def _said(since: int) -> str:
    """`` (MAVSDK: "...")`` with MAVSDK's last warning if it was logged after ``since``."""
    return f' (MAVSDK: "{_recent[-1]}")' if _logged[0] > since and _recent else ""


def _mission_error(
    exc: Any, operation: str, since: int = 0, vehicle_ack: str | None = None
) -> MissionError:
    """The named mission error for a MAVSDK ``MissionRawError``; ``since`` the log count at
    the start of the operation; ``vehicle_ack`` the MAV_MISSION_RESULT name of an error
    MISSION_ACK the vehicle sent meanwhile (seen on a shared link), which MAVSDK reports as
    a protocol error."""
    from mavsdk.plugins.mission_raw import MissionRawResult as R

    result = exc.result
    if result == R.PROTOCOL_ERROR and vehicle_ack is not None:
        return MissionRejected(
            f"{operation} via MAVSDK: vehicle rejected it with {vehicle_ack}", vehicle_ack, "MAVSDK"
        )
    text = f"{operation} via MAVSDK: {result.name}{_said(since)}"
    rejected = {
        R.ERROR: "MAV_MISSION_ERROR",
        R.TOO_MANY_MISSION_ITEMS: "MAV_MISSION_NO_SPACE",
        R.DENIED: "MAV_MISSION_DENIED",
        R.UNSUPPORTED: "MAV_MISSION_UNSUPPORTED",
        R.INVALID_ARGUMENT: "MAV_MISSION_INVALID",
        R.TRANSFER_CANCELLED: "MAV_MISSION_OPERATION_CANCELLED",
    }
    if result == R.TIMEOUT:
        return AckTimeout(text + " (no reply from the vehicle)", "MAVSDK")
    if result in rejected:
        return MissionRejected(text + f" ({rejected[result]})", rejected[result], "MAVSDK")
    if result == R.MISSION_TYPE_NOT_CONSISTENT:
        return MissionTypeMismatch(text, "MAVSDK")
    if result == R.INVALID_SEQUENCE:
        return RequestRangeError(text, "MAVSDK")
    return MissionError(text, "MAVSDK")


def _transient(exc: MissionError) -> bool:
    if isinstance(exc, AckTimeout):
        return True
    if isinstance(exc, MissionRejected):
        return exc.result == "MAV_MISSION_OPERATION_CANCELLED"
    return type(exc) is MissionError and ("PROTOCOL_ERROR" in str(exc) or "BUSY" in str(exc))


def _command_error(exc: Any, what: str, since: int = 0) -> LinkError:
    """A LinkError for a MAVSDK ``ActionError`` / ``OffboardError`` / ``MissionRawError``."""
    name = exc.result.name
    said = _said(since)
    if name == "TIMEOUT":
        return CommandTimeout(f"{what} via MAVSDK: no acknowledgement (TIMEOUT){said}", what)
    if name in ("NO_SYSTEM", "CONNECTION_ERROR"):
        return LinkError(f"{what} via MAVSDK: {name} (the vehicle is not connected){said}")
    if name.startswith(("COMMAND_DENIED", "DENIED")) or name in ("FAILED", "UNSUPPORTED"):
        return CommandDenied(f"vehicle refused {what} via MAVSDK ({name}){said}", what, name)
    return CommandError(f"{what} via MAVSDK failed ({name}){said}", what)


# --------------------------------------------------------------------------- items
def to_mavsdk(item: MissionItem) -> Any:
    """A ``mavsdk.plugins.mission_raw.MissionItem`` (MISSION_ITEM_INT fields) for ``item``."""
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    x, y = _wire_xy(item)
    return RawItem(
        item.seq,
        item.frame,
        item.command,
        item.current,
        item.autocontinue,
        float(item.param1),
        float(item.param2),
        float(item.param3),
        float(item.param4),
        x,
        y,
        float(item.z),
        item.mission_type,
    )


def from_mavsdk(raw: Any) -> MissionItem:
    """The :class:`MissionItem` of a MAVSDK raw mission item."""
    item = MissionItem(
        raw.seq,
        raw.frame,
        raw.command,
        current=raw.current,
        autocontinue=raw.autocontinue,
        param1=raw.param1,
        param2=raw.param2,
        param3=raw.param3,
        param4=raw.param4,
        z=raw.z,
        mission_type=raw.mission_type,
    )
    if raw.frame in _UNSCALED_FRAMES:
        item.x, item.y = raw.x, raw.y
    else:
        item.x, item.y = raw.x / 1e4, raw.y / 1e4
    return item


_log_installed = False
_logged = [0]  # warnings logged so far


def _install_log_handler() -> None:
    """Route MAVSDK's console log to :mod:`logging` (warnings and errors only)."""
    global _log_installed
    if _log_installed:
        return
    from mavsdk import LogLevel, log_subscribe

    levels = {LogLevel.WARN: logging.WARNING, LogLevel.ERROR: logging.ERROR}

    def handler(level, message, file, line) -> bool:
        if level in levels:
            _recent.append(message.strip())
            _logged[0] += 1
            log.log(levels[level], "%s", message)
        return True  # no console output of its own

    log_subscribe(handler)
    _log_installed = True


# --------------------------------------------------------------------------- the link
class MavsdkLink:
    """One autopilot through MAVSDK (see the module docstring).

    Parameters
    ----------
    url : a connection URL (native transport), or None with ``conn``.
    conn : an open :class:`MavConnection` to share (bridged transport).
    target : the vehicle (system, component); the component must be 1.
    timeout : seconds to wait for the autopilot.
    signing_key : refused (:class:`MavsdkUnsupported`): mavsdk 4 cannot sign.
    baud : serial baud rate when the URL has none.
    """

    name = "mavsdk"

    def __init__(
        self,
        url: str | ConnectionUrl | None = None,
        *,
        conn: MavConnection | None = None,
        target: tuple[int, int] | str = (1, 1),
        timeout: float = 5.0,
        signing_key: str | bytes | None = None,
        baud: int | None = None,
    ):
        if signing_key is not None:
            raise MavsdkUnsupported(
                "MAVSDK 4 has no MAVLink 2 signing: use --via pymavlink with --signing-key"
            )
        if (url is None) == (conn is None):
            raise ValueError("give either a URL or a connection")
        self.target = parse_target(target) if isinstance(target, str) else tuple(target)
        if self.target[1] != 1:
            raise MavsdkUnsupported(
                f"MAVSDK addresses the autopilot at component 1, not {self.target[1]}: "
                "use --via pymavlink for other components"
            )
        self.conn = conn
        if conn is not None:
            self.url = conn.url
        else:
            self.url = url if isinstance(url, ConnectionUrl) else ConnectionUrl.parse(url, baud)
        self._progress: tuple[int, int] | None = None
        self._progress_lock = threading.Lock()
        self._raw_lock = threading.Lock()  # passing bytes in vs. destroying MAVSDK
        self._vehicle_ack: str | None = None
        self._requested: set[int] = set()
        self._open(float(timeout))

    # ------------------------------------------------------------------ lifecycle
    def _open(self, timeout: float) -> None:
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.mission_raw import MissionRaw
        from mavsdk.plugins.offboard import Offboard

        _install_log_handler()
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        self._mavsdk = Mavsdk(config)
        self._listener = None
        try:
            if self.conn is None:
                try:
                    self._mavsdk.add_any_connection_with_handle(self.url.mavsdk())
                except ConnectionError as exc:
                    raise LinkError(f"{self.url}: MAVSDK cannot open it ({exc})") from None
            else:
                self._mavsdk.add_any_connection_with_handle("raw://")
                self._mavsdk.subscribe_raw_bytes_to_be_sent(self._send_raw)
                self._listener = self._receive_raw
                self.conn.add_listener(self._listener)
            self._system = self._find_system(timeout)
            self.mission = MissionRaw(self._system)
            self.action = Action(self._system)
            self.offboard = Offboard(self._system)
            self.mission.subscribe_mission_progress(self._on_progress)
        except BaseException:
            self.close()
            raise

    def _send_raw(self, data: bytes) -> None:
        with contextlib.suppress(LinkError, OSError):  # the link closed under MAVSDK
            self.conn.send_raw(data)

    def _receive_raw(self, msg: Any) -> None:
        kind = msg.get_type()  # noted before MAVSDK sees it and reports a result
        if kind in _WATCHED and (msg.get_srcSystem(), msg.get_srcComponent()) == self.target:
            if kind == "MISSION_ACK":
                self._vehicle_ack = result_name(msg.type)
            else:
                self._requested.add(int(msg.seq))
        with self._raw_lock:
            if self._mavsdk is not None:
                self._mavsdk.pass_received_raw_bytes(bytes(msg.get_msgbuf()))

    def _begin(self) -> int:
        """Start an operation: forget what the vehicle said; the log count now."""
        self._vehicle_ack = None
        self._requested = set()
        return _logged[0]

    def _fail(self, exc: Any, operation: str, since: int, count: int = 0) -> MissionError:
        """The named error, sharpened by what a shared link saw the vehicle send: an error
        MISSION_ACK (rejected), or an ACCEPTED one before every item was requested."""
        ack = self._vehicle_ack
        if ack == "MAV_MISSION_ACCEPTED":
            missing = sorted(set(range(count)) - self._requested)
            if operation == "upload" and missing and exc.result.name == "PROTOCOL_ERROR":
                return MissingRequests(
                    f"upload via MAVSDK: vehicle accepted without requesting items "
                    f"{missing[0]}-{missing[-1]}",
                    missing,
                    "MAVSDK",
                )
            ack = None
        return _mission_error(exc, operation, since, ack)

    def _find_system(self, timeout: float) -> Any:
        deadline = time.monotonic() + timeout
        while True:
            for system in self._mavsdk.get_systems():
                if system.get_system_id() == self.target[0] and system.has_autopilot():
                    return system
            if time.monotonic() >= deadline:
                raise NoHeartbeat(
                    f"{self.url}: MAVSDK found no autopilot with system id {self.target[0]} "
                    f"within {timeout:g} s"
                )
            time.sleep(0.01)

    def close(self) -> None:
        """Stop MAVSDK (idempotent); a shared connection stays open."""
        if self.conn is not None and self._listener is not None:
            self.conn.remove_listener(self._listener)
            self._listener = None
        with self._raw_lock:
            mavsdk, self._mavsdk = getattr(self, "_mavsdk", None), None
        if mavsdk is not None:
            mavsdk.destroy()

    def __enter__(self) -> MavsdkLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ missions
    def upload(
        self,
        items: list[MissionItem],
        *,
        verify: bool = True,
        home_item: bool = False,
        attempts: int = 1,
        progress: ProgressFn | None = None,
    ) -> UploadResult:
        """Upload ``items`` with MissionRaw and, with ``verify``, download and compare them
        (:func:`~dcs_gcs.link.mission_client.compare_missions`). ``attempts``: start again
        after a timeout, a cancel or a protocol error, up to this many times in all."""
        for k, it in enumerate(items):
            if it.seq != k:
                raise ValueError(f"item {k} has seq {it.seq}; items must be numbered 0..n-1")
        t0 = time.perf_counter()
        up = self._attempts(lambda: self._upload_once(items, progress), attempts)
        if not verify:
            return UploadResult(len(items), time.perf_counter() - t0, 0, False, up)
        down = self._attempts(self._download_once, attempts)
        compare_missions(items, down.items, home_item=home_item)
        return UploadResult(len(items), time.perf_counter() - t0, 0, True, up, down)

    def upload_fence(self, items: list[MissionItem], *, attempts: int = 1) -> UploadResult:
        """Upload geofence items with MissionRaw's geofence transfer (MAV_MISSION_TYPE_FENCE)
        and verify them by downloading them back."""
        from mavsdk.plugins.mission_raw import MissionRawError

        fence_type = items[0].mission_type if items else 1

        def once(operation: str):
            since = self._begin()
            t = time.perf_counter()
            try:
                if operation == "upload":
                    self.mission.upload_geofence([to_mavsdk(it) for it in items])
                    got = list(items)
                else:
                    got = [from_mavsdk(r) for r in self.mission.download_geofence()]
            except MissionRawError as exc:
                raise self._fail(exc, operation, since, len(items)) from None
            return TransferResult(operation, fence_type, got, time.perf_counter() - t)

        t0 = time.perf_counter()
        up = self._attempts(lambda: once("upload"), attempts)
        down = self._attempts(lambda: once("download"), attempts)
        compare_missions(items, down.items)
        return UploadResult(len(items), time.perf_counter() - t0, 0, True, up, down)

    def download(self, *, attempts: int = 1) -> TransferResult:
        """The vehicle's mission (``.items``)."""
        return self._attempts(self._download_once, attempts)

    def clear(self) -> None:
        from mavsdk.plugins.mission_raw import MissionRawError

        since = self._begin()
        try:
            self.mission.clear_mission()
        except MissionRawError as exc:
            raise self._fail(exc, "clear", since) from None

    def _attempts(self, once, attempts: int) -> TransferResult:
        t0 = time.perf_counter()
        for attempt in range(attempts):
            try:
                result = once()
            except MissionError as exc:
                if attempt + 1 >= attempts or not _transient(exc):
                    raise
                continue
            result.restarts = attempt
            result.seconds = time.perf_counter() - t0
            return result
        raise AssertionError("unreachable")

    def _upload_once(self, items: list[MissionItem], progress: ProgressFn | None):
        from mavsdk.plugins.mission_raw import MissionPlan, MissionRawError, MissionRawResult

        t0 = time.perf_counter()
        since = self._begin()
        n = len(items)
        done = threading.Event()
        outcome: list[Any] = []
        reported = [0]

        def on_result(result, data, _user=None) -> None:
            if result == MissionRawResult.NEXT:
                k = min(n, round(data.progress * n))
                if k > reported[0]:
                    reported[0] = k
                    outcome.append(("progress", k))
                return
            outcome.append(("done", result))
            done.set()

        plan = MissionPlan([to_mavsdk(it) for it in items])
        self.mission.upload_mission_with_progress_async(plan, on_result)
        deadline = time.monotonic() + UPLOAD_TIMEOUT + 0.05 * n
        shown = 0
        try:
            while not done.wait(0.05):
                shown = self._show(outcome, shown, n, progress)
                if time.monotonic() > deadline:
                    raise AckTimeout(f"upload via MAVSDK: no result after {n} items", "MAVSDK")
        except (Cancelled, KeyboardInterrupt, AckTimeout):
            with contextlib.suppress(MissionRawError):
                self.mission.cancel_mission_upload()
            raise
        self._show(outcome, shown, n, progress)
        result = next(r for kind, r in outcome if kind == "done")
        if result != MissionRawResult.SUCCESS:
            raise self._fail(MissionRawError(result, "upload_mission()"), "upload", since, n)
        return TransferResult("upload", 0, list(items), time.perf_counter() - t0)

    @staticmethod
    def _show(outcome: list, shown: int, n: int, progress: ProgressFn | None) -> int:
        for kind, value in list(outcome[shown:]):
            shown += 1
            if kind == "progress":
                report(progress, value, n, f"upload item {value - 1}")
        return shown

    def _download_once(self) -> TransferResult:
        from mavsdk.plugins.mission_raw import MissionRawError

        t0 = time.perf_counter()
        since = self._begin()
        try:
            raw = self.mission.download_mission()
        except MissionRawError as exc:
            raise self._fail(exc, "download", since) from None
        items = [from_mavsdk(r) for r in raw]
        return TransferResult("download", 0, items, time.perf_counter() - t0)

    # ------------------------------------------------------------------ progress
    def _on_progress(self, data: Any, _user: Any = None) -> None:
        with self._progress_lock:
            self._progress = (int(data.current), int(data.total))

    def mission_progress(self) -> tuple[int, int] | None:
        """MAVSDK's latest mission progress ``(current, total)``, None before the first."""
        with self._progress_lock:
            return self._progress

    def mission_finished(self) -> bool:
        """MAVSDK's ``is_mission_finished``."""
        from mavsdk.plugins.mission_raw import MissionRawError

        try:
            return bool(self.mission.is_mission_finished())
        except MissionRawError as exc:
            raise _mission_error(exc, "mission progress") from None

    # ------------------------------------------------------------------ commands
    def _action(self, name: str) -> None:
        from mavsdk.plugins.action import ActionError

        since = _logged[0]
        try:
            getattr(self.action, name)()
        except ActionError as exc:
            raise _command_error(exc, name, since) from None

    def arm(self) -> None:
        self._action("arm")

    def hold(self, quick: bool = False) -> None:
        """HOLD (PX4) / the autopilot's loiter mode; ends offboard control if it is on.
        (``quick`` is accepted for the common interface: MAVSDK keeps its own timeouts.)"""
        from mavsdk.plugins.offboard import OffboardError

        with contextlib.suppress(OffboardError):
            if self.offboard.is_active():
                self.offboard.stop()  # MAVSDK stops its setpoint stream and holds
                return
        self._action("hold")

    def return_to_launch(self) -> None:
        """RTL (MAVSDK's ``return_to_launch``)."""
        self._action("return_to_launch")

    def start_mission(self) -> None:
        from mavsdk.plugins.mission_raw import MissionRawError

        since = _logged[0]
        try:
            self.mission.start_mission()
        except MissionRawError as exc:
            raise _command_error(exc, "start_mission", since) from None

    def start_offboard(self) -> None:
        from mavsdk.plugins.offboard import OffboardError

        since = _logged[0]
        try:
            self.offboard.start()
        except OffboardError as exc:
            raise _command_error(exc, "offboard start", since) from None

    def send_setpoint(self, sp: Setpoint) -> None:
        """Position + velocity feed-forward (MAVSDK's ``set_position_velocity_ned``)."""
        from mavsdk.plugins.offboard import OffboardError, PositionNedYaw, VelocityNedYaw

        yaw = sp.yaw_deg
        try:
            self.offboard.set_position_velocity_ned(
                PositionNedYaw(sp.north, sp.east, sp.down, yaw),
                VelocityNedYaw(sp.v_north, sp.v_east, sp.v_down, yaw),
            )
        except OffboardError as exc:
            raise _command_error(exc, "offboard setpoint") from None
