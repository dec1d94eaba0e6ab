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
import itertools
import logging
import threading
import time
from typing import Any

from dcs_gcs.errors import Cancelled, LinkError
from dcs_gcs.link.commands import CommandDenied, CommandError, CommandTimeout, Setpoint
from dcs_gcs.link.connection import ConnectionUrl, MavConnection, NoHeartbeat, parse_target
from dcs_gcs.link.mission_client import (
    AckTimeout,
    MissingRequests,
    MissionError,
    MissionRejected,
    MissionState,
    MissionTypeMismatch,
    RequestRangeError,
    TransferResult,
    UploadResult,
    compare_missions,
    result_name,
)
from dcs_gcs.link.roundtrip import MIN_TIMEOUT
from dcs_gcs.mission.items import MissionItem
from dcs_gcs.mission.wire import from_wire, to_wire
from dcs_gcs.progress import ProgressFn, report

log = logging.getLogger("dcs_gcs.mavsdk")
log.addHandler(logging.NullHandler())
log.propagate = False  # MAVSDK's warnings go into error messages, not onto the console
#: MAVSDK's latest warnings and errors, newest last (their words end our error messages).
_recent: collections.deque[str] = collections.deque(maxlen=8)

#: Mission messages of the vehicle watched on a shared link.
_WATCHED = frozenset({"MISSION_ACK", "MISSION_REQUEST_INT", "MISSION_REQUEST"})
#: Seconds an upload may go without news (a request, or MAVSDK's result) before it is given
#: up: MAVSDK's own timeouts end a stalled transfer long before (5 x its timeout).
STALL_TIMEOUT = 30.0
#: MAVSDK's own timeout (s), used for commands and until a round trip is measured.
MAVSDK_TIMEOUT = 0.5
#: MAVSDK's timeout during mission transfers, in measured round trips (at least MIN_TIMEOUT).
ROUND_TRIPS = 3.0
#: MAVSDK's timeout during an upload, in multiples of its default (see ``_transfer_timeout``).
UPLOAD_PATIENCE = 2.0
#: Downloads that check an accepted upload are started again up to this many times at least:
#: MAVSDK gives an item up after 5 requests, which at 20 % loss each way ends about 45 % of
#: 100-item downloads; the vehicle has just shown it answers, so asking again is worth it.
CHECK_ATTEMPTS = 10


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
        # silence from the start (no request ever came) is reported at once
        return exc.state != MissionState.WAIT_REQUEST.value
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

    return RawItem(*to_wire(item))


def from_mavsdk(raw: Any) -> MissionItem:
    """The :class:`MissionItem` of a MAVSDK raw mission item."""
    return from_wire(raw)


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
        self.round_trip: float | None = None  # seconds, from the last upload's requests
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
    def _set_timeout(self, seconds: float) -> None:
        """MAVSDK's timeout for what is started next (the C library's
        ``mavsdk_set_timeout_s``: mavsdk 4.1's Python binding has no wrapper for it)."""
        import ctypes

        setter = self._mavsdk._lib.mavsdk_set_timeout_s
        setter.argtypes = [ctypes.c_void_p, ctypes.c_double]
        setter.restype = None
        with self._raw_lock:
            if self._mavsdk is not None:
                setter(self._mavsdk._handle, float(seconds))

    @contextlib.contextmanager
    def _transfer_timeout(self, driven_by_us: bool):
        """MAVSDK's timeout for one transfer from the measured round trip, and back to its
        default for commands afterwards. A download (``driven_by_us``: MAVSDK requests
        each item) then neither waits 0.5 s for a loss on a fast link nor asks twice on a
        slow one. An upload is driven by the vehicle's requests, and MAVSDK counts each of
        its own timeouts as a retry and gives up after 5: there it is twice the default, so
        that MAVSDK outwaits a vehicle that asks again every 0.5 s (MAVSDK's server) and a
        transfer the vehicle still runs after a failed attempt (measured: with the default,
        1 in 30 uploads to MAVSDK's server at 5 % loss failed three attempts in a row)."""
        wait = ROUND_TRIPS * (self.round_trip or 0.0)
        if driven_by_us and self.round_trip is not None:
            self._set_timeout(max(MIN_TIMEOUT, wait))
        elif not driven_by_us:
            self._set_timeout(max(UPLOAD_PATIENCE * MAVSDK_TIMEOUT, wait))
        try:
            yield
        finally:
            self._set_timeout(MAVSDK_TIMEOUT)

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
        after a timeout, a cancel or a protocol error, up to this many times in all; an
        upload that failed after every item was requested (MAVSDK lost the final ACK, or
        timed out) is first settled by downloading the mission: if the vehicle holds it,
        the upload succeeded (``final_ack`` False). The downloads that check are started
        again up to ``max(attempts, CHECK_ATTEMPTS)`` times; if the upload was accepted but
        they all fail, the result says so (``verify_error``)."""
        for k, it in enumerate(items):
            if it.seq != k:
                raise ValueError(f"item {k} has seq {it.seq}; items must be numbered 0..n-1")
        t0 = time.perf_counter()
        up = None
        for attempt in range(attempts):
            try:
                up = self._upload_once(items, progress)
                up.restarts = attempt
                break
            except MissionError as exc:
                if verify and _transient(exc) and not isinstance(exc, MissingRequests):
                    held = self._holds(items, home_item, max(attempts, CHECK_ATTEMPTS))
                    if held is not None:
                        upload = TransferResult("upload", 0, list(items), restarts=attempt)
                        upload.seconds = time.perf_counter() - t0 - held.seconds
                        return UploadResult(
                            len(items), time.perf_counter() - t0, 0, True, upload, held,
                            final_ack=False,
                        )  # fmt: skip
                if attempt + 1 >= attempts or not _transient(exc):
                    raise
        if not verify:
            return UploadResult(len(items), time.perf_counter() - t0, 0, False, up)
        try:
            down = self.download(attempts=max(attempts, CHECK_ATTEMPTS))
        except MissionError as exc:  # the vehicle accepted it: say why it is not checked
            result = UploadResult(len(items), time.perf_counter() - t0, 0, False, up)
            result.verify_error = str(exc)
            return result
        compare_missions(items, down.items, home_item=home_item)
        return UploadResult(len(items), time.perf_counter() - t0, 0, True, up, down)

    def _holds(self, items, home_item: bool, attempts: int) -> TransferResult | None:
        """The download if the vehicle holds ``items``, else None."""
        try:
            down = self.download(attempts=attempts)
            compare_missions(items, down.items, home_item=home_item)
        except MissionError:
            return None
        return down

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
        news = threading.Condition()
        outcome: list[Any] = []
        heard: list[float] = []  # when MAVSDK began and each new request arrived
        reported = [0, -1.0]  # items reported, MAVSDK's last progress fraction

        def on_result(result, data, _user=None) -> None:
            with news:
                if result == MissionRawResult.NEXT:
                    if data.progress > reported[1]:  # a request for the next item
                        reported[1] = data.progress
                        heard.append(time.monotonic())
                    k = min(n, round(data.progress * n))
                    if k > reported[0]:
                        reported[0] = k
                        outcome.append(("progress", k))
                else:
                    outcome.append(("done", result))
                news.notify_all()

        plan = MissionPlan([to_mavsdk(it) for it in items])
        shown = 0
        with self._transfer_timeout(driven_by_us=False):
            self.mission.upload_mission_with_progress_async(plan, on_result)
            last_news = time.monotonic()
            try:
                while True:
                    with news:
                        news.wait(0.05)
                        count = len(outcome)
                        finished = any(kind == "done" for kind, _ in outcome)
                    if count > shown:
                        last_news = time.monotonic()
                    shown = self._show(outcome, shown, n, progress)
                    if finished:
                        break
                    if time.monotonic() - last_news > STALL_TIMEOUT:
                        raise AckTimeout(
                            f"upload via MAVSDK: no news for {STALL_TIMEOUT:g} s", "MAVSDK"
                        )
            except (Cancelled, KeyboardInterrupt, AckTimeout):
                with contextlib.suppress(MissionRawError):
                    self.mission.cancel_mission_upload()
                raise
        self._learn_round_trip(heard)
        result = next(r for kind, r in outcome if kind == "done")
        if result != MissionRawResult.SUCCESS:
            error = self._fail(MissionRawError(result, "upload_mission()"), "upload", since, n)
            if isinstance(error, AckTimeout) and reported[1] <= 0:  # not one request came
                error.state = MissionState.WAIT_REQUEST.value
            raise error
        return TransferResult("upload", 0, list(items), time.perf_counter() - t0)

    def _learn_round_trip(self, heard: list[float]) -> None:
        """The round trip from the times MAVSDK reported progress (at the start, then as
        each new request arrived, one round trip after the count or the item before went
        out): the median gap, which a loss now and then does not move."""
        gaps = sorted(b - a for a, b in itertools.pairwise(heard))
        if len(gaps) >= 3:
            self.round_trip = gaps[len(gaps) // 2]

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
            with self._transfer_timeout(driven_by_us=True):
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
