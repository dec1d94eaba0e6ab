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

Timeouts adapt to the link. The spec's waits (``timeout`` 1.5 s, ``item_timeout`` 0.25 s
while waiting for an item, ``retries`` 5) bound how long a wait lasts: a wait fails once
``retries`` resends went unanswered *and* ``(retries + 1) x max(spec wait, RTO)`` seconds
have passed, so a silent vehicle is reported within the spec's bound (9 s for MISSION_COUNT).
Within that time the request is resent after the link's retransmission timeout (the
:class:`~dcs_gcs.link.roundtrip.RoundTrip` of the connection, measured on every exchange
answered at the first try: ``srtt + 4 rttvar``, doubled per resend up to the larger of the
spec's wait and the RTO). A loss on a fast link thus costs a few round trips, not 250 ms or
1.5 s, and a slow link (a radio, 400 ms round trip) waits long enough that nothing is sent
twice for want of patience. Before anything is measured the spec's waits are used. While
the vehicle requests the items (SendingItems) the last item is sent again once after the
RTO (our item may be lost; the SITL and ArduPilot then ask at once) and after that only at
the spec's wait: the vehicle's own re-requests drive the upload.

Repeated and out-of-order MISSION_REQUEST_INT are re-served (the legacy MISSION_REQUEST is
answered with a MISSION_ITEM), except, on a link whose round trip exceeds 50 ms, a repeat
that arrives less than 3/4 of a smoothed round trip after the item was sent: the vehicle
asked again before our item could have reached it (an impatient vehicle on a slow link,
e.g. 250 ms against a 400 ms round trip), and answering would only echo (counted as
``crossed``). A vehicle that keeps re-requesting served items without ever asking for a
new one (more than 2 x (retries + 1) times) is a stalled exchange. Stale items (a seq not
requested) and a stale ACCEPTED ack before any request (from an earlier transfer) are
ignored, and so are the echoes of an upload's final error ACK: each extra copy of the last
item sent may be rejected again after the upload ended (arriving in the next transfer on the
link, it would reject that one); at most that many ACKs of that result, within 4 RTOs.
A transfer that fails after the vehicle had answered (lost mid-way, or cancelled by the
vehicle) is started again up to ``attempts`` times in all; silence from the start is
reported at once. When the final MISSION_ACK of an upload never comes (waited for as for
an item, since the download settles it), the mission is downloaded and compared: if the
vehicle holds it, the upload succeeded (``final_ack`` is False); else it is started again.
When the upload was accepted but the download that checks it fails, the result says so
(``verified`` False, ``verify_error``) instead of failing: the vehicle did store the new
mission.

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
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from dcs_gcs.errors import Cancelled, LinkError
from dcs_gcs.link.connection import MavConnection, mavlink
from dcs_gcs.link.roundtrip import MIN_TIMEOUT, RoundTrip
from dcs_gcs.mission.items import COMPARED_FIELDS, MissionItem, first_difference
from dcs_gcs.mission.wire import from_message, to_legacy, to_wire
from dcs_gcs.progress import ProgressFn, report

DEFAULT_TIMEOUT = 1.5
ITEM_TIMEOUT = 0.25
MAX_RETRIES = 5
#: A repeated item request this fraction of a round trip after the item went out crossed it.
CROSSING = 0.75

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
    were re-served (upload) or duplicate items ignored (download); ``crossed`` repeated
    requests not served because they crossed our item on the way (upload); ``restarts``
    transfers started again after a transient failure; ``states`` the states of the last
    attempt, in order, with the seconds since its start at which each was entered.
    """

    operation: str
    mission_type: int
    items: list[MissionItem] = field(default_factory=list)
    seconds: float = 0.0
    retries: int = 0
    reserved: int = 0
    crossed: int = 0
    restarts: int = 0
    states: list[tuple[str, float]] = field(default_factory=list)

    def add_counts(self, other: TransferResult) -> None:
        """Add the resend counters of a failed attempt."""
        self.retries += other.retries
        self.reserved += other.reserved
        self.crossed += other.crossed


@dataclass
class UploadResult:
    """Outcome of :meth:`MissionClient.upload`: the upload and the download that checked it.

    ``verified``: the downloaded mission equals the uploaded one. ``verify_error``: why it
    was not checked although the vehicle accepted the upload (the download failed).
    ``final_ack``: False when the vehicle's final MISSION_ACK never came and the download
    showed that it holds the mission anyway.
    """

    items: int
    seconds: float
    retries: int
    verified: bool
    upload: TransferResult
    verify: TransferResult | None = None
    verify_error: str | None = None
    final_ack: bool = True

    @property
    def restarts(self) -> int:
        return self.upload.restarts + (self.verify.restarts if self.verify else 0)

    @property
    def resent(self) -> int:
        """Messages sent again: resends after a timeout, and re-served item requests."""
        return self.retries + self.upload.reserved

    def to_dict(self) -> dict[str, Any]:
        return {
            "items": self.items,
            "seconds": self.seconds,
            "retries": self.retries,
            "verified": self.verified,
            "verify_error": self.verify_error,
            "final_ack": self.final_ack,
            "restarts": self.restarts,
            "upload_seconds": self.upload.seconds,
            "verify_seconds": self.verify.seconds if self.verify else None,
            "reserved": self.upload.reserved,
            "resent": self.resent,
        }


# --------------------------------------------------------------------------- the machine
class _Machine:
    """One operation as an explicit state machine.

    ``handlers[state][message type]`` handle messages; ``on_timeout[state]`` is (resend,
    error class, what was awaited). Handlers move the machine with :meth:`enter`.
    """

    operation = ""
    cancellable = False  # send MISSION_ACK CANCELLED when the machine gives up
    #: States in which the vehicle drives the exchange (it requests the items): one resend
    #: after the RTO, the rest at the spec's wait. Some vehicles restart their own re-request
    #: timer on every item they get (MAVSDK's server), so resending often would delay them.
    vehicle_driven: frozenset[MissionState] = frozenset()

    def __init__(self, client: MissionClient, mission_type: int, progress: ProgressFn | None):
        self.client = client
        self.conn = client.conn
        self.rtt: RoundTrip = client.conn.round_trip
        self.mission_type = mission_type
        self.progress = progress
        self.state = MissionState.IDLE
        self.deadline = math.inf
        self.wait = client.timeout  # the spec's wait of the current state
        self.resends = 0  # of the current wait
        self.give_up = math.inf  # the current wait's bound (monotonic seconds)
        self.asked_at: float | None = None  # when the awaited reply was asked for, unresent
        self.result = TransferResult(self.operation, mission_type)
        self.t0 = time.perf_counter()
        self.handlers: dict[MissionState, dict[str, Callable[[Any], None]]] = {}
        self.on_timeout: dict[MissionState, tuple[Callable[[], None], type, str]] = {}

    # transitions
    def enter(self, state: MissionState, wait: float | None = None) -> None:
        """Move to ``state``; ``wait`` (the spec's timeout) starts a new wait for a reply to
        what was just sent, with fresh retries."""
        if state is not self.state:
            self.state = state
            self.result.states.append((state.value, time.perf_counter() - self.t0))
        if wait is not None:
            now = time.monotonic()
            rto = self.rtt.rto
            self.wait, self.resends, self.asked_at = wait, 0, now
            self.deadline = now + self.rtt.timeout(wait)
            self.give_up = now + (self.client.retries + 1) * max(
                wait, 0.0 if math.isnan(rto) else rto
            )
        if state is MissionState.DONE:
            self.deadline = math.inf

    def answered(self) -> None:
        """The awaited reply came: a round-trip sample, unless the request was resent (its
        reply could be to either copy)."""
        if self.asked_at is not None:
            self.rtt.add(time.monotonic() - self.asked_at)
            self.asked_at = None

    def timed_out(self) -> None:
        resend, error, awaited = self.on_timeout[self.state]
        now = time.monotonic()
        if self.resends >= self.client.retries and now >= self.give_up:
            text = (
                f"{self.operation}: no {awaited} after {self.resends} retries ({self.state.value})"
            )
            problem = self.conn.signing_problem()
            raise error(text + (f": {problem}" if problem else ""), self.state.value, self.resends)
        self.resends += 1
        self.result.retries += 1
        self.asked_at = None
        resend()
        if self.state in self.vehicle_driven:  # one nudge soon, then the vehicle's turn
            self.deadline = now + max(self.wait, self.rtt.timeout(self.wait))
        else:
            self.deadline = now + self.rtt.timeout(self.wait, self.resends)
        if self.resends >= self.client.retries and self.give_up > now:
            self.deadline = min(self.deadline, self.give_up)

    def check_type(self, msg: Any) -> None:
        kind = getattr(msg, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION)
        if kind != self.mission_type:
            raise MissionTypeMismatch(
                f"{self.operation}: {msg.get_type()} for mission type "
                f"{MISSION_TYPE_NAMES.get(kind, kind)}, expected "
                f"{MISSION_TYPE_NAMES.get(self.mission_type, self.mission_type)}",
                self.state.value,
                self.resends,
            )

    def error_ack(self, msg: Any) -> None:
        name = result_name(msg.type)
        verb = "cancelled" if msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED else "rejected"
        raise MissionRejected(
            f"{self.operation}: vehicle {verb} it with {name} ({self.state.value})",
            name,
            self.state.value,
            self.resends,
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
    vehicle_driven = frozenset({MissionState.SENDING_ITEMS})

    def __init__(self, client, items: list[MissionItem], mission_type, progress, settle=False):
        super().__init__(client, mission_type, progress)
        self.items = items
        # the download settles a lost final ACK: no need to wait the default's bound for it
        self.ack_wait = client.item_timeout if settle else client.timeout
        self.requested: set[int] = set()
        self.last_sent = -1
        self.last_legacy = False
        self.stalled = 0  # repeated requests since the last new one
        self.sent_at: dict[int, float] = {}  # monotonic time each item was last sent
        self.final_copies = 0  # of the last item: each may be acked by the vehicle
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
        self.sent_at[seq] = time.monotonic()
        self.final_copies += seq == len(self.items) - 1

    def crossed(self, seq: int) -> bool:
        """Whether a repeated request for ``seq`` left the vehicle before our item could
        have reached it: it came less than 3/4 of a smoothed round trip (the vehicle's
        own processing is in the round trip too) after we sent the item. Only on links
        slower than :data:`~dcs_gcs.link.roundtrip.MIN_TIMEOUT`: on a fast one a vehicle's
        timeout is far longer than the round trip, and scheduling noise would decide."""
        sent = self.sent_at.get(seq)
        srtt = self.rtt.srtt
        if sent is None or not srtt >= MIN_TIMEOUT:
            return False
        return time.monotonic() - sent < CROSSING * srtt

    def on_request(self, msg: Any) -> None:
        self.check_type(msg)
        seq = msg.seq
        if not 0 <= seq < len(self.items):
            raise RequestRangeError(
                f"upload: vehicle requested item {seq} of a {len(self.items)}-item mission",
                self.state.value,
                self.resends,
            )
        new = seq not in self.requested
        if new:
            self.stalled = 0
            self.answered()
        else:
            self.stalled += 1
            if self.stalled > 2 * (self.client.retries + 1):
                raise MaxRetryExceeded(
                    f"upload: vehicle requested served items {self.stalled} times without "
                    f"progress (last: item {seq}, {len(self.requested)} of {len(self.items)} "
                    "requested)",
                    self.state.value,
                    self.resends,
                )
            if self.crossed(seq):
                self.result.crossed += 1
                return
            self.result.reserved += 1
            self.asked_at = None  # the next request may answer either copy: no sample
        self.requested.add(seq)
        self.serve(seq, legacy=msg.get_type() == "MISSION_REQUEST")
        done = len(self.requested) == len(self.items)
        state = MissionState.WAIT_FINAL_ACK if done else MissionState.SENDING_ITEMS
        wait = self.ack_wait if done else self.client.timeout
        self.enter(state, wait if new else None)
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
                self.resends,
            )
        self.answered()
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
        self.answered()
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
        self.answered()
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
        self.answered()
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

    ``timeout`` and ``item_timeout`` are the protocol's waits in seconds and ``retries`` the
    resends of one wait (defaults from the spec: 1.5 s, 0.25 s, 5); they bound each wait,
    and the resends within it follow the link's round trip (see the module docstring).
    ``attempts``: an upload or download that fails after the vehicle had answered
    (:class:`AckTimeout` or :class:`MaxRetryExceeded` mid-way, or the vehicle cancelling
    it) is started again from the beginning up to ``attempts`` times in all (default 1:
    the bare protocol).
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
        differing seq and field. A lost final MISSION_ACK is settled by the download (see
        the module docstring); a download that fails after an accepted upload leaves the
        result unverified with ``verify_error``.
        """
        for k, it in enumerate(items):
            if it.seq != k:
                raise ValueError(f"item {k} has seq {it.seq}; items must be numbered 0..n-1")
        t0 = time.perf_counter()
        counts = TransferResult("upload", mission_type)
        for attempt in range(self.attempts):
            machine = _Upload(self, items, mission_type, progress, settle=verify)
            try:
                up = self._run(machine)
            except AckTimeout as exc:
                if verify and exc.state == MissionState.WAIT_FINAL_ACK.value:
                    held = self._holds(items, mission_type, home_item, progress)
                    if held is not None:  # every item went over; only the ACK was lost
                        machine.result.restarts = attempt
                        return self._result(items, t0, counts, machine.result, held, False)
                counts.add_counts(machine.result)
                if attempt + 1 >= self.attempts or not _transient(exc):
                    raise
                continue
            except MissionError as exc:
                counts.add_counts(machine.result)
                if attempt + 1 >= self.attempts or not _transient(exc):
                    raise
                continue
            up.restarts = attempt
            break
        if not verify:
            return self._result(items, t0, counts, up, None, True)
        try:
            down = self.download(mission_type=mission_type, progress=progress)
        except MissionError as exc:  # the vehicle accepted it: say why it is not checked
            result = self._result(items, t0, counts, up, None, True)
            result.verify_error = str(exc)
            return result
        compare_missions(items, down.items, home_item=home_item)
        return self._result(items, t0, counts, up, down, True)

    def _holds(self, items, mission_type, home_item, progress) -> TransferResult | None:
        """The download if the vehicle holds ``items``, else None (download failed, or it
        holds something else)."""
        try:
            down = self.download(mission_type=mission_type, progress=progress)
            compare_missions(items, down.items, home_item=home_item)
        except MissionError:
            return None
        return down

    @staticmethod
    def _result(items, t0, counts, up, down, final_ack) -> UploadResult:
        up.add_counts(counts)
        retries = up.retries + (down.retries if down else 0)
        seconds = time.perf_counter() - t0
        up.seconds = seconds - (down.seconds if down else 0.0)
        return UploadResult(
            len(items), seconds, retries, down is not None, up, down, final_ack=final_ack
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

    def _expect_echoes(self, machine: _Upload, result: str) -> None:
        """After ``machine`` was rejected by its final ACK (``result``): expect that ACK again
        for each extra copy of the last item, within 4 RTOs (at least 1 s). (An ACCEPTED
        echo needs no such care: no transfer takes one before it asked for anything, and
        expecting it would hide a vehicle that accepts too early.)"""
        extra = machine.final_copies - 1
        rto = machine.rtt.rto
        patience = max(1.0, 4 * (0.0 if math.isnan(rto) else rto))
        code = getattr(mavlink, result, None)
        if extra <= 0 or code is None:
            _ECHOES.pop(self.conn, None)
            return
        until = time.monotonic() + patience
        _ECHOES[self.conn] = _Echoes(extra, machine.mission_type, code, until)

    def _transfer(self, make: Callable[[], _Machine]) -> TransferResult:
        """Run a transfer, starting it again after transient failures (see ``attempts``)."""
        t0 = time.perf_counter()
        counts = None
        for attempt in range(self.attempts):
            machine = make()
            counts = counts or TransferResult(machine.operation, machine.mission_type)
            try:
                result = self._run(machine)
            except MissionError as exc:
                counts.add_counts(machine.result)
                if attempt + 1 >= self.attempts or not _transient(exc):
                    raise
                continue
            result.add_counts(counts)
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
                    echoes = _ECHOES.get(self.conn)
                    if echoes is not None and echoes.take(msg):
                        machine.result.reserved += 1  # an echo of the last final ACK
                        continue
                    handler = machine.handlers.get(machine.state, {}).get(msg.get_type())
                    if handler is not None:
                        handler(msg)
            except (MissionError, Cancelled, KeyboardInterrupt) as exc:
                if machine.cancellable and not isinstance(exc, MissionRejected):
                    with contextlib.suppress(LinkError, OSError):
                        machine.cancel()
                machine.enter(MissionState.FAILED)
                final = MissionState.WAIT_FINAL_ACK.value
                if isinstance(exc, MissionRejected) and exc.state == final:
                    self._expect_echoes(machine, exc.result)
                raise
        machine.result.seconds = time.perf_counter() - machine.t0
        return machine.result


@dataclass
class _Echoes:
    """Up to ``count`` repeats of a final MISSION_ACK (``mission_type``, ``result``) until
    ``until`` (monotonic seconds): the vehicle's answers to the extra copies of the last item."""

    count: int
    mission_type: int
    result: int
    until: float

    def take(self, msg: Any) -> bool:
        """Whether ``msg`` is one of them (then one fewer is expected)."""
        if self.count <= 0 or time.monotonic() > self.until or msg.get_type() != "MISSION_ACK":
            return False
        kind = getattr(msg, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION)
        if (kind, msg.type) != (self.mission_type, self.result):
            return False
        self.count -= 1
        return True


#: The echoes expected on each link (any client on it may receive them).
_ECHOES: weakref.WeakKeyDictionary[MavConnection, _Echoes] = weakref.WeakKeyDictionary()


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


#: The first wait of a transfer: a vehicle silent through all of it is not answering.
_FIRST_WAITS = (MissionState.WAIT_REQUEST.value, MissionState.WAIT_COUNT.value)


def _transient(exc: MissionError) -> bool:
    """Failures a fresh transfer may not meet again: a transfer lost mid-way, or the vehicle
    giving up. Silence from the start is no loss (the resends follow the round trip): it is
    reported at once, within the spec's bound."""
    if isinstance(exc, AckTimeout | MaxRetryExceeded):
        return exc.state not in _FIRST_WAITS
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
