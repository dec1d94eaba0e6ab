"""The MAVLink mission protocol on the ground side: upload, download, clear, set current.

Each operation runs as an explicit state machine in the style of QGroundControl's
MissionManager, following https://mavlink.io/en/services/mission.html:

=============  ==============================================  ==============================
state          waiting for                                     on timeout: resend (timeout)
=============  ==============================================  ==============================
Idle           (nothing)
WaitRequest    first MISSION_REQUEST_INT after MISSION_COUNT   MISSION_COUNT (default)
SendingItems   the next MISSION_REQUEST_INT                    the last item sent (default)
WaitFinalAck   MISSION_ACK after every item was requested      the last item sent (default)
WaitCount      MISSION_COUNT after MISSION_REQUEST_LIST        MISSION_REQUEST_LIST (default)
Downloading    MISSION_ITEM_INT of the requested seq           MISSION_REQUEST_INT (items)
WaitClearAck   MISSION_ACK after MISSION_CLEAR_ALL             MISSION_CLEAR_ALL (default)
WaitCurrent    MISSION_CURRENT after MISSION_SET_CURRENT       MISSION_SET_CURRENT (default)
Done / Failed  (final)
=============  ==============================================  ==============================

Timeouts are ``timeout`` (default 1.5 s) and ``item_timeout`` (0.25 s, while waiting for an
item); a wait is retried ``retries`` (5) times, then the transfer is cancelled (MISSION_ACK
MAV_MISSION_OPERATION_CANCELLED) and an error raised. The retry count resets whenever the
transfer makes progress. Repeated and out-of-order MISSION_REQUEST_INT are re-served (the
legacy MISSION_REQUEST is answered with a MISSION_ITEM), but a vehicle that keeps
re-requesting served items without ever asking for a new one (more than 2 x (retries + 1)
times) is a stalled exchange. Stale items (a seq not requested) and a stale ACCEPTED ack
before any request (from an earlier transfer) are ignored. With ``attempts > 1`` a transfer
that failed transiently is started again (see :class:`MissionClient`).

Errors (all :class:`MissionError`, a :class:`~dcs_gcs.errors.LinkError`, exit code 3):

- :class:`AckTimeout`: no reply to MISSION_COUNT / MISSION_REQUEST_LIST / MISSION_CLEAR_ALL /
  MISSION_SET_CURRENT, or no final MISSION_ACK, after all retries.
- :class:`MaxRetryExceeded`: the item exchange stalled mid-transfer after all retries.
- :class:`MissionRejected`: the vehicle answered with an error MISSION_ACK (``result`` holds
  the MAV_MISSION_RESULT name, e.g. ``MAV_MISSION_NO_SPACE``); the vehicle keeps its old plan.
- :class:`MissionTypeMismatch`: a reply for another mission type (mission/fence/rally).
- :class:`RequestRangeError`: the vehicle requested a seq outside the mission.
- :class:`MissingRequests`: the vehicle accepted the upload without requesting every item.
- :class:`ItemMismatch`: the mission downloaded after an upload differs (names seq and field).
"""

from __future__ import annotations

import contextlib
import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from dcs_gcs.errors import Cancelled, LinkError
from dcs_gcs.link.connection import MavConnection, mavlink
from dcs_gcs.mission.items import COMPARED_FIELDS, MissionItem, first_difference
from dcs_gcs.mission.wire import from_message, to_legacy, to_wire
from dcs_gcs.progress import ProgressFn, report

DEFAULT_TIMEOUT = 1.5
ITEM_TIMEOUT = 0.25
MAX_RETRIES = 5

MISSION_TYPE_NAMES = {
    mavlink.MAV_MISSION_TYPE_MISSION: "mission",
    mavlink.MAV_MISSION_TYPE_FENCE: "fence",
    mavlink.MAV_MISSION_TYPE_RALLY: "rally",
}
_PROTOCOL_MESSAGES = (
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_ACK",
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ITEM",
    "MISSION_CURRENT",
)


# --------------------------------------------------------------------------- errors
class MissionError(LinkError):
    """A mission-protocol failure; ``state`` is where the machine was when it failed."""

    def __init__(self, message: str, state: str = "", retries: int = 0):
        super().__init__(message)
        self.state = state
        self.retries = retries


class AckTimeout(MissionError):
    """No acknowledgement-type reply after all retries."""


class MaxRetryExceeded(MissionError):
    """The item exchange stalled mid-transfer after all retries."""


class MissionRejected(MissionError):
    """The vehicle answered with an error MISSION_ACK; ``result`` is its MAV_MISSION_RESULT name."""

    def __init__(self, message: str, result: str, state: str = "", retries: int = 0):
        super().__init__(message, state, retries)
        self.result = result


class MissionTypeMismatch(MissionError):
    """A reply for another mission type than the one being transferred."""


class RequestRangeError(MissionError):
    """The vehicle requested an item seq outside the mission."""


class MissingRequests(MissionError):
    """The vehicle accepted the upload without requesting every item; ``missing`` seqs."""

    def __init__(self, message: str, missing: list[int], state: str = "", retries: int = 0):
        super().__init__(message, state, retries)
        self.missing = missing


class ItemMismatch(MissionError):
    """The downloaded mission differs from the uploaded one (``seq``, ``field``)."""

    def __init__(self, message: str, seq: int | None, field_name: str, sent: Any, got: Any):
        super().__init__(message, "Verify")
        self.seq = seq
        self.field = field_name
        self.sent = sent
        self.got = got


def result_name(code: int) -> str:
    """MAV_MISSION_RESULT name of ``code`` (``MAV_MISSION_RESULT_<n>`` if unknown)."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT_{code}"


# --------------------------------------------------------------------------- results
class MissionState(enum.Enum):
    """States of the protocol machine (see the module docstring)."""

    IDLE = "Idle"
    WAIT_REQUEST = "WaitRequest"
    SENDING_ITEMS = "SendingItems"
    WAIT_FINAL_ACK = "WaitFinalAck"
    WAIT_COUNT = "WaitCount"
    DOWNLOADING = "Downloading"
    WAIT_CLEAR_ACK = "WaitClearAck"
    WAIT_CURRENT = "WaitCurrent"
    DONE = "Done"
    FAILED = "Failed"


@dataclass
class TransferResult:
    """Outcome of one protocol operation.

    ``retries`` counts timeouts that led to a resend; ``reserved`` repeated requests that
    were re-served (upload) or duplicate items ignored (download); ``restarts`` transfers
    started again after a transient failure; ``states`` the states of the last attempt, in
    order, with the seconds since its start at which each was entered.
    """

    operation: str
    mission_type: int
    items: list[MissionItem] = field(default_factory=list)
    seconds: float = 0.0
    retries: int = 0
    reserved: int = 0
    restarts: int = 0
    states: list[tuple[str, float]] = field(default_factory=list)


@dataclass
class UploadResult:
    """Outcome of :meth:`MissionClient.upload`: the upload and the download that checked it."""

    items: int
    seconds: float
    retries: int
    verified: bool
    upload: TransferResult
    verify: TransferResult | None = None

    @property
    def restarts(self) -> int:
        return self.upload.restarts + (self.verify.restarts if self.verify else 0)

    def to_dict(self) -> dict[str, Any]:
        return {
            "items": self.items,
            "seconds": self.seconds,
            "retries": self.retries,
            "verified": self.verified,
            "restarts": self.restarts,
            "upload_seconds": self.upload.seconds,
            "verify_seconds": self.verify.seconds if self.verify else None,
            "reserved": self.upload.reserved,
        }


# --------------------------------------------------------------------------- the machine
class _Machine:
    """One operation as an explicit state machine.

    ``handlers[state][message type]`` handle messages; ``on_timeout[state]`` is (resend,
    error class, what was awaited). Handlers move the machine with :meth:`enter`.
    """

    operation = ""
    cancellable = False  # send MISSION_ACK CANCELLED when the machine gives up

    def __init__(self, client: MissionClient, mission_type: int, progress: ProgressFn | None):
        self.client = client
        self.conn = client.conn
        self.mission_type = mission_type
        self.progress = progress
        self.state = MissionState.IDLE
        self.deadline = math.inf
        self.attempts = 0
        self.result = TransferResult(self.operation, mission_type)
        self.t0 = time.perf_counter()
        self.handlers: dict[MissionState, dict[str, Callable[[Any], None]]] = {}
        self.on_timeout: dict[MissionState, tuple[Callable[[], None], type, str]] = {}

    # transitions
    def enter(self, state: MissionState, timeout: float | None = None) -> None:
        """Move to ``state``; a new wait of ``timeout`` seconds starts with fresh retries."""
        if state is not self.state:
            self.state = state
            self.result.states.append((state.value, time.perf_counter() - self.t0))
        if timeout is not None:
            self.attempts = 0
            self.deadline = time.monotonic() + timeout
        if state is MissionState.DONE:
            self.deadline = math.inf

    def timed_out(self) -> None:
        resend, error, awaited = self.on_timeout[self.state]
        if self.attempts >= self.client.retries:
            text = (
                f"{self.operation}: no {awaited} after {self.attempts} retries ({self.state.value})"
            )
            problem = self.conn.signing_problem()
            raise error(text + (f": {problem}" if problem else ""), self.state.value, self.attempts)
        self.attempts += 1
        self.result.retries += 1
        resend()
        self.deadline = time.monotonic() + self.current_timeout()

    def current_timeout(self) -> float:
        return (
            self.client.item_timeout
            if self.state is MissionState.DOWNLOADING
            else self.client.timeout
        )

    def check_type(self, msg: Any) -> None:
        kind = getattr(msg, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION)
        if kind != self.mission_type:
            raise MissionTypeMismatch(
                f"{self.operation}: {msg.get_type()} for mission type "
                f"{MISSION_TYPE_NAMES.get(kind, kind)}, expected "
                f"{MISSION_TYPE_NAMES.get(self.mission_type, self.mission_type)}",
                self.state.value,
                self.attempts,
            )

    def error_ack(self, msg: Any) -> None:
        name = result_name(msg.type)
        verb = "cancelled" if msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED else "rejected"
        raise MissionRejected(
            f"{self.operation}: vehicle {verb} it with {name} ({self.state.value})",
            name,
            self.state.value,
            self.attempts,
        )

    # sending helpers
    def send(self, encode: str, *args: Any) -> None:
        t_sys, t_comp = self.conn.target
        self.conn.send(getattr(self.conn.mav, encode)(t_sys, t_comp, *args))

    def cancel(self) -> None:
        self.send("mission_ack_encode", mavlink.MAV_MISSION_OPERATION_CANCELLED, self.mission_type)

    def start(self) -> None:
        raise NotImplementedError


class _Upload(_Machine):
    operation = "upload"
    cancellable = True

    def __init__(self, client, items: list[MissionItem], mission_type, progress):
        super().__init__(client, mission_type, progress)
        self.items = items
        self.requested: set[int] = set()
        self.last_sent = -1
        self.last_legacy = False
        self.stalled = 0  # repeated requests since the last new one
        self.result.items = items
        serve = {"MISSION_REQUEST_INT": self.on_request, "MISSION_REQUEST": self.on_request}
        acks = {"MISSION_ACK": self.on_ack}
        self.handlers = {
            MissionState.WAIT_REQUEST: {**serve, **acks},
            MissionState.SENDING_ITEMS: {**serve, **acks},
            MissionState.WAIT_FINAL_ACK: {**serve, **acks},
        }
        self.on_timeout = {
            MissionState.WAIT_REQUEST: (self.send_count, AckTimeout, "MISSION_REQUEST"),
            MissionState.SENDING_ITEMS: (self.resend_last, MaxRetryExceeded, "MISSION_REQUEST"),
            MissionState.WAIT_FINAL_ACK: (self.resend_last, AckTimeout, "final MISSION_ACK"),
        }

    def start(self) -> None:
        self.send_count()
        self.enter(MissionState.WAIT_REQUEST, self.client.timeout)

    def send_count(self) -> None:
        self.send("mission_count_encode", len(self.items), self.mission_type)

    def resend_last(self) -> None:
        self.serve(self.last_sent, legacy=self.last_legacy)

    def serve(self, seq: int, legacy: bool) -> None:
        item = self.items[seq]
        if legacy:
            self.send("mission_item_encode", *to_legacy(item, self.mission_type))
        else:
            self.send("mission_item_int_encode", *to_wire(item, self.mission_type))
        self.last_sent = seq
        self.last_legacy = legacy

    def on_request(self, msg: Any) -> None:
        self.check_type(msg)
        seq = msg.seq
        if not 0 <= seq < len(self.items):
            raise RequestRangeError(
                f"upload: vehicle requested item {seq} of a {len(self.items)}-item mission",
                self.state.value,
                self.attempts,
            )
        new = seq not in self.requested
        if new:
            self.stalled = 0
        else:
            self.result.reserved += 1
            self.stalled += 1
            if self.stalled > 2 * (self.client.retries + 1):
                raise MaxRetryExceeded(
                    f"upload: vehicle requested served items {self.stalled} times without "
                    f"progress (last: item {seq}, {len(self.requested)} of {len(self.items)} "
                    "requested)",
                    self.state.value,
                    self.attempts,
                )
        self.requested.add(seq)
        self.serve(seq, legacy=msg.get_type() == "MISSION_REQUEST")
        done = len(self.requested) == len(self.items)
        state = MissionState.WAIT_FINAL_ACK if done else MissionState.SENDING_ITEMS
        self.enter(state, self.client.timeout if new else None)
        if new:
            report(self.progress, len(self.requested), len(self.items), f"upload item {seq}")

    def on_ack(self, msg: Any) -> None:
        self.check_type(msg)
        if msg.type != mavlink.MAV_MISSION_ACCEPTED:
            self.error_ack(msg)
        if self.state is MissionState.WAIT_REQUEST and self.items:
            return  # a stale ACK of an earlier transfer: no vehicle accepts unseen items
        missing = sorted(set(range(len(self.items))) - self.requested)
        if missing:
            raise MissingRequests(
                f"upload: vehicle accepted without requesting items {_span(missing)}",
                missing,
                self.state.value,
                self.attempts,
            )
        self.enter(MissionState.DONE)


class _Download(_Machine):
    operation = "download"
    cancellable = True

    def __init__(self, client, mission_type, progress):
        super().__init__(client, mission_type, progress)
        self.count = -1
        self.items: list[MissionItem] = []
        self.handlers = {
            MissionState.WAIT_COUNT: {"MISSION_COUNT": self.on_count, "MISSION_ACK": self.on_ack},
            MissionState.DOWNLOADING: {
                "MISSION_ITEM_INT": self.on_item,
                "MISSION_ITEM": self.on_item,
                "MISSION_ACK": self.on_ack,
            },
        }
        self.on_timeout = {
            MissionState.WAIT_COUNT: (self.send_list, AckTimeout, "MISSION_COUNT"),
            MissionState.DOWNLOADING: (self.request_next, MaxRetryExceeded, "MISSION_ITEM_INT"),
        }

    def start(self) -> None:
        self.send_list()
        self.enter(MissionState.WAIT_COUNT, self.client.timeout)

    def send_list(self) -> None:
        self.send("mission_request_list_encode", self.mission_type)

    def request_next(self) -> None:
        self.send("mission_request_int_encode", len(self.items), self.mission_type)

    def on_count(self, msg: Any) -> None:
        self.check_type(msg)
        self.count = msg.count
        if self.count == 0:
            self.finish()
            return
        self.request_next()
        self.enter(MissionState.DOWNLOADING, self.client.item_timeout)

    def on_item(self, msg: Any) -> None:
        self.check_type(msg)
        if msg.seq != len(self.items):
            self.result.reserved += 1  # a duplicate or stale item: the request stands
            return
        self.items.append(from_message(msg))
        report(self.progress, len(self.items), self.count, f"download item {msg.seq}")
        if len(self.items) == self.count:
            self.finish()
        else:
            self.request_next()
            self.enter(MissionState.DOWNLOADING, self.client.item_timeout)

    def on_ack(self, msg: Any) -> None:
        self.check_type(msg)
        if msg.type != mavlink.MAV_MISSION_ACCEPTED:
            self.error_ack(msg)

    def finish(self) -> None:
        self.send("mission_ack_encode", mavlink.MAV_MISSION_ACCEPTED, self.mission_type)
        self.result.items = self.items
        self.enter(MissionState.DONE)


class _Clear(_Machine):
    operation = "clear"

    def __init__(self, client, mission_type, progress):
        super().__init__(client, mission_type, progress)
        self.handlers = {MissionState.WAIT_CLEAR_ACK: {"MISSION_ACK": self.on_ack}}
        self.on_timeout = {
            MissionState.WAIT_CLEAR_ACK: (self.send_clear, AckTimeout, "MISSION_ACK")
        }

    def start(self) -> None:
        self.send_clear()
        self.enter(MissionState.WAIT_CLEAR_ACK, self.client.timeout)

    def send_clear(self) -> None:
        self.send("mission_clear_all_encode", self.mission_type)

    def on_ack(self, msg: Any) -> None:
        self.check_type(msg)
        if msg.type != mavlink.MAV_MISSION_ACCEPTED:
            self.error_ack(msg)
        self.enter(MissionState.DONE)


class _SetCurrent(_Machine):
    operation = "set_current"

    def __init__(self, client, seq: int, progress):
        super().__init__(client, mavlink.MAV_MISSION_TYPE_MISSION, progress)
        self.seq = seq
        self.handlers = {MissionState.WAIT_CURRENT: {"MISSION_CURRENT": self.on_current}}
        self.on_timeout = {
            MissionState.WAIT_CURRENT: (self.send_set, AckTimeout, f"MISSION_CURRENT {seq}")
        }

    def start(self) -> None:
        self.send_set()
        self.enter(MissionState.WAIT_CURRENT, self.client.timeout)

    def send_set(self) -> None:
        self.send("mission_set_current_encode", self.seq)

    def on_current(self, msg: Any) -> None:
        if msg.seq == self.seq:
            self.enter(MissionState.DONE)


# --------------------------------------------------------------------------- the client
class MissionClient:
    """Mission protocol operations over an open :class:`MavConnection`.

    ``timeout`` and ``item_timeout`` are the protocol's waits in seconds, ``retries`` the
    resends of one wait before giving up (defaults from the spec: 1.5 s, 0.25 s, 5).
    ``attempts``: an upload or download that fails transiently (:class:`AckTimeout`,
    :class:`MaxRetryExceeded`, or the vehicle cancelling it) is started again from the
    beginning up to ``attempts`` times in all (default 1: the bare protocol). On a lossy link
    both sides' 5 retries still lose a long transfer now and then (at 20 % loss about 1 in 3
    for 100 items and their download); restarting makes that rare.
    """

    def __init__(
        self,
        conn: MavConnection,
        *,
        timeout: float = DEFAULT_TIMEOUT,
        item_timeout: float = ITEM_TIMEOUT,
        retries: int = MAX_RETRIES,
        attempts: int = 1,
    ):
        if attempts < 1:
            raise ValueError("attempts must be >= 1")
        self.conn = conn
        self.timeout = float(timeout)
        self.item_timeout = float(item_timeout)
        self.retries = int(retries)
        self.attempts = int(attempts)

    def upload(
        self,
        items: list[MissionItem],
        *,
        mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION,
        verify: bool = True,
        home_item: bool = False,
        progress: ProgressFn | None = None,
    ) -> UploadResult:
        """Upload ``items`` (seq 0..n-1) and, with ``verify``, download them back and compare.

        ``home_item``: item 0 is an ArduPilot home, whose position the vehicle replaces with
        its own, so its x/y/z are not compared. Raises :class:`ItemMismatch` naming the first
        differing seq and field.
        """
        for k, it in enumerate(items):
            if it.seq != k:
                raise ValueError(f"item {k} has seq {it.seq}; items must be numbered 0..n-1")
        t0 = time.perf_counter()
        up = self._transfer(lambda: _Upload(self, items, mission_type, progress))
        if not verify:
            return UploadResult(len(items), time.perf_counter() - t0, up.retries, False, up)
        down = self.download(mission_type=mission_type, progress=progress)
        compare_missions(items, down.items, home_item=home_item)
        return UploadResult(
            len(items), time.perf_counter() - t0, up.retries + down.retries, True, up, down
        )

    def download(
        self,
        *,
        mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION,
        progress: ProgressFn | None = None,
    ) -> TransferResult:
        """Download the vehicle's plan of ``mission_type``; the items are in ``.items``."""
        return self._transfer(lambda: _Download(self, mission_type, progress))

    def clear(self, *, mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION) -> TransferResult:
        """Clear the vehicle's plan of ``mission_type``."""
        return self._run(_Clear(self, mission_type, None))

    def set_current(self, seq: int) -> TransferResult:
        """Make item ``seq`` the current one (MISSION_SET_CURRENT, confirmed by MISSION_CURRENT)."""
        return self._run(_SetCurrent(self, seq, None))

    def _transfer(self, make: Callable[[], _Machine]) -> TransferResult:
        """Run a transfer, starting it again after transient failures (see ``attempts``)."""
        t0 = time.perf_counter()
        retries = reserved = 0
        for attempt in range(self.attempts):
            machine = make()
            try:
                result = self._run(machine)
            except MissionError as exc:
                retries += machine.result.retries
                reserved += machine.result.reserved
                if attempt + 1 >= self.attempts or not _transient(exc):
                    raise
                continue
            result.retries += retries
            result.reserved += reserved
            result.restarts = attempt
            result.seconds = time.perf_counter() - t0
            return result
        raise AssertionError("unreachable")

    def _run(self, machine: _Machine) -> TransferResult:
        own = (self.conn.source_system, self.conn.source_component)
        with self.conn.subscribe(_PROTOCOL_MESSAGES) as sub:
            try:
                machine.start()
                while machine.state is not MissionState.DONE:
                    left = machine.deadline - time.monotonic()
                    msg = sub.get(left) if left > 0 else None
                    if msg is None:
                        if time.monotonic() >= machine.deadline:
                            machine.timed_out()
                        continue
                    if not _addressed_to(msg, own):
                        continue
                    handler = machine.handlers.get(machine.state, {}).get(msg.get_type())
                    if handler is not None:
                        handler(msg)
            except (MissionError, Cancelled, KeyboardInterrupt) as exc:
                if machine.cancellable and not isinstance(exc, MissionRejected):
                    with contextlib.suppress(LinkError, OSError):
                        machine.cancel()
                machine.enter(MissionState.FAILED)
                raise
        machine.result.seconds = time.perf_counter() - machine.t0
        return machine.result


def compare_missions(
    sent: list[MissionItem], got: list[MissionItem], *, home_item: bool = False
) -> None:
    """Raise :class:`ItemMismatch` at the first seq and field where ``got`` differs."""
    if len(sent) != len(got):
        raise ItemMismatch(
            f"verify: vehicle holds {len(got)} items, {len(sent)} were uploaded",
            None,
            "count",
            len(sent),
            len(got),
        )
    for a, b in zip(sent, got, strict=True):
        fields_ = tuple(
            f for f in COMPARED_FIELDS if not (home_item and a.seq == 0 and f in ("x", "y", "z"))
        )
        name = first_difference(a, b, fields_)
        if name is not None:
            raise ItemMismatch(
                f"verify: item {a.seq} differs in {name}: uploaded {getattr(a, name)!r}, "
                f"vehicle holds {getattr(b, name)!r}",
                a.seq,
                name,
                getattr(a, name),
                getattr(b, name),
            )


def _transient(exc: MissionError) -> bool:
    """Failures a fresh transfer may not meet again: timeouts and the vehicle giving up."""
    if isinstance(exc, AckTimeout | MaxRetryExceeded):
        return True
    return isinstance(exc, MissionRejected) and exc.result == "MAV_MISSION_OPERATION_CANCELLED"


def _addressed_to(msg: Any, own: tuple[int, int]) -> bool:
    t_sys = getattr(msg, "target_system", 0)
    t_comp = getattr(msg, "target_component", 0)
    return t_sys in (0, own[0]) and t_comp in (0, own[1])


def _span(seqs: list[int]) -> str:
    """A short text for a list of seq numbers: ``3-7, 9``."""
    out, start = [], None
    for i, s in enumerate(seqs):
        if start is None:
            start = s
        if i + 1 == len(seqs) or seqs[i + 1] != s + 1:
            out.append(f"{start}" if start == s else f"{start}-{s}")
            start = None
    return ", ".join(out)
