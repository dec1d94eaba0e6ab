"""Vehicle side of the MAVLink mission protocol: upload, download, clear, set-current.

One transfer runs at a time, for any of the mission, fence and rally types. Items travel as
MISSION_ITEM_INT (legacy MISSION_ITEM / MISSION_REQUEST from a client are served too, but the
vehicle itself only ever requests with MISSION_REQUEST_INT). Timeouts follow the protocol
spec and run on the clock the caller passes as ``now`` (the vehicle's link clock: wall time
when free-running, simulation time in lockstep): 1500 ms waiting for a request or an ACK,
5 retries, then the transfer is cancelled (MISSION_ACK ``MAV_MISSION_OPERATION_CANCELLED`` on
upload). Waiting for an item it has requested, the vehicle asks again after 250 ms until it
has timed a few requests, then after :data:`ROUND_TRIPS` smoothed round trips (at least
:data:`MIN_ITEM_TIMEOUT`): on a fast link a lost item costs tens of milliseconds, and on a
slow one (a radio, 400 ms round trip) no item is requested twice for want of patience.
Only requests answered at the first try are timed. The upload is cancelled once an item
was asked for 5 times again and :data:`UPLOAD_PATIENCE` (1.5 s) passed without progress.
Out-of-sequence requests are served again, not errors. An upload replaces the stored plan
only when every item has arrived and been accepted; any error leaves it unchanged.

The final MISSION_ACK of an upload is sent again for a repeated final item (the spec's
recovery). MAVSDK never repeats its final item: it waits and fails when that ACK is lost
(about one upload in ten at 10 % loss). ``ack_copies > 1`` puts that many copies of the final
ACK in one datagram, each lost independently; MAVSDK ignores the extra ones, except that a
new transfer started within microseconds of the ACK may take a copy as its own (measured: 1
in 200 back-to-back uploads ends in a protocol error), so it is meant for lossy links only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from pymavlink.dialects.v20 import common as mavlink

from sitl.fence import check_fence_items

ITEM_TIMEOUT = 0.25  #: seconds to wait for an item before requesting it again (unmeasured)
MIN_ITEM_TIMEOUT = 0.03  #: the shortest such wait once the round trip is measured
ROUND_TRIPS = 3.0  #: the wait in smoothed round trips
DEFAULT_TIMEOUT = 1.5  #: seconds to wait for any other reply
MAX_RETRIES = 5
#: An upload is cancelled after MAX_RETRIES requests for an item *and* this many seconds
#: without progress (the spec's 6 x 250 ms item bound): with a measured, shorter wait the
#: vehicle asks more often within it, rather than giving up sooner on a lossy link.
UPLOAD_PATIENCE = (MAX_RETRIES + 1) * ITEM_TIMEOUT
MAX_ITEMS = 2000  #: per mission type; more is MAV_MISSION_NO_SPACE

MISSION_TYPES = (
    mavlink.MAV_MISSION_TYPE_MISSION,
    mavlink.MAV_MISSION_TYPE_FENCE,
    mavlink.MAV_MISSION_TYPE_RALLY,
)

#: MockLink-style failure modes (CLI ``--mission-fault NAME``).
FAULTS = (
    "read-request-list-no-response",  # no MISSION_COUNT for MISSION_REQUEST_LIST
    "read-request-list-first-response",  # ignore the first MISSION_REQUEST_LIST only
    "read-request0-no-response",  # no item for a request of item 0
    "read-request1-no-response",  # no item for a request of item 1
    "read-request1-first-response",  # ignore the first request of item 1 only
    "read-request0-incorrect-sequence",  # answer the request of item 0 with item 1
    "read-request1-incorrect-sequence",  # answer the request of item 1 with item 2
    "read-request0-error-ack",  # answer the request of item 0 with an error MISSION_ACK
    "read-request1-error-ack",  # answer the request of item 1 with an error MISSION_ACK
    "write-mission-count-no-response",  # never request items after MISSION_COUNT
    "write-mission-count-first-response",  # ignore the first MISSION_COUNT only
    "write-request1-no-response",  # never request item 1
    "write-request0-incorrect-sequence",  # request item 1 when item 0 is wanted
    "write-request1-incorrect-sequence",  # request item 2 when item 1 is wanted
    "write-request0-error-ack",  # error MISSION_ACK instead of requesting item 0
    "write-request1-error-ack",  # error MISSION_ACK instead of requesting item 1
    "write-final-ack-no-response",  # store the plan but send no final MISSION_ACK
    "write-final-ack-error-ack",  # error as the final MISSION_ACK (plan not stored)
    "write-final-ack-missing-requests",  # ACCEPTED after 3 items (plan not stored)
)

GLOBAL_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
#: Frames whose altitude is above mean sea level (the others are relative to home).
AMSL_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT})
_LOCAL_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_LOCAL_NED,
        mavlink.MAV_FRAME_LOCAL_ENU,
        mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_NED,
        mavlink.MAV_FRAME_BODY_OFFSET_NED,
    }
)

#: Commands with a location (need a global frame) and without, per mission type.
NAV_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_NAV_WAYPOINT,
        mavlink.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink.MAV_CMD_NAV_LOITER_TIME,
        mavlink.MAV_CMD_NAV_LAND,
        mavlink.MAV_CMD_NAV_TAKEOFF,
    }
)
DO_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        mavlink.MAV_CMD_NAV_DELAY,
        mavlink.MAV_CMD_DO_JUMP,
        mavlink.MAV_CMD_DO_CHANGE_SPEED,
    }
)
#: Camera and gimbal items (MAVSDK's mission plugin emits them): accepted, done at once.
PAYLOAD_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_DO_DIGICAM_CONTROL,
        mavlink.MAV_CMD_DO_MOUNT_CONTROL,
        mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
        mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
        mavlink.MAV_CMD_IMAGE_START_CAPTURE,
        mavlink.MAV_CMD_IMAGE_STOP_CAPTURE,
        mavlink.MAV_CMD_VIDEO_START_CAPTURE,
        mavlink.MAV_CMD_VIDEO_STOP_CAPTURE,
    }
)
FENCE_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT,
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    }
)
RALLY_COMMANDS = frozenset({mavlink.MAV_CMD_NAV_RALLY_POINT})


@dataclass(frozen=True)
class Item:
    """One stored mission item, exactly as MISSION_ITEM_INT carries it."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION

    @classmethod
    def from_msg(cls, msg) -> Item:
        """From MISSION_ITEM_INT, or from legacy MISSION_ITEM (float x/y converted)."""
        if msg.get_type() == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        else:
            x, y = _float_to_int(msg.frame, msg.x), _float_to_int(msg.frame, msg.y)
        return cls(
            int(msg.seq),
            int(msg.frame),
            int(msg.command),
            int(msg.current),
            int(msg.autocontinue),
            float(msg.param1),
            float(msg.param2),
            float(msg.param3),
            float(msg.param4),
            x,
            y,
            float(msg.z),
            int(getattr(msg, "mission_type", 0)),
        )

    @property
    def lat(self) -> float:
        return self.x * 1e-7

    @property
    def lon(self) -> float:
        return self.y * 1e-7

    def to_msg(self, target: tuple[int, int], legacy: bool = False):
        """MISSION_ITEM_INT (or MISSION_ITEM with ``legacy``) addressed to ``target``."""
        if legacy:
            return mavlink.MAVLink_mission_item_message(
                *target, self.seq, self.frame, self.command, self.current, self.autocontinue,
                self.param1, self.param2, self.param3, self.param4,
                _int_to_float(self.frame, self.x), _int_to_float(self.frame, self.y), self.z,
                self.mission_type,
            )  # fmt: skip
        return mavlink.MAVLink_mission_item_int_message(
            *target, self.seq, self.frame, self.command, self.current, self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z,
            self.mission_type,
        )  # fmt: skip


def _float_to_int(frame: int, value: float) -> int:
    if frame in GLOBAL_FRAMES:
        return round(value * 1e7)
    if frame in _LOCAL_FRAMES:
        return round(value * 1e4)
    return round(value)


def _int_to_float(frame: int, value: int) -> float:
    if frame in GLOBAL_FRAMES:
        return value * 1e-7
    if frame in _LOCAL_FRAMES:
        return value * 1e-4
    return float(value)


def check_item(item: Item, mission_type: int, ardupilot_home: bool = False) -> int:
    """MAV_MISSION_RESULT for one item of a ``mission_type`` upload (ACCEPTED if usable).

    ``ardupilot_home``: the item is ArduPilot's item 0 (home), accepted as it is.
    """
    if ardupilot_home:
        return mavlink.MAV_MISSION_ACCEPTED
    allowed = {
        mavlink.MAV_MISSION_TYPE_MISSION: NAV_COMMANDS | DO_COMMANDS | PAYLOAD_COMMANDS,
        mavlink.MAV_MISSION_TYPE_FENCE: FENCE_COMMANDS,
        mavlink.MAV_MISSION_TYPE_RALLY: RALLY_COMMANDS,
    }[mission_type]
    if item.command not in allowed:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if item.command not in DO_COMMANDS | PAYLOAD_COMMANDS:
        if item.frame not in GLOBAL_FRAMES:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        if not -90e7 <= item.x <= 90e7:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X
        if not -180e7 <= item.y <= 180e7:
            return mavlink.MAV_MISSION_INVALID_PARAM6_Y
        if not math.isfinite(item.z):
            return mavlink.MAV_MISSION_INVALID_PARAM7
    for i, value in enumerate((item.param1, item.param2, item.param3, item.param4)):
        # NaN means "unchanged / default" for many commands; only infinities are invalid.
        if math.isinf(value):
            return mavlink.MAV_MISSION_INVALID_PARAM1 + i
    return mavlink.MAV_MISSION_ACCEPTED


def check_plan(items: list[Item], mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION) -> int:
    """MAV_MISSION_RESULT for a complete plan (DO_JUMP targets must exist; a fence's
    vertices must make polygons, :func:`sitl.fence.check_fence_items`)."""
    if mission_type == mavlink.MAV_MISSION_TYPE_FENCE:
        return check_fence_items(items)
    for item in items:
        if item.command == mavlink.MAV_CMD_DO_JUMP and not (
            math.isfinite(item.param1) and 0 <= int(item.param1) < len(items)
        ):
            return mavlink.MAV_MISSION_INVALID_PARAM1
    return mavlink.MAV_MISSION_ACCEPTED


@dataclass
class _Upload:
    mission_type: int
    count: int
    partner: tuple[int, int]
    items: list[Item]
    deadline: float
    retries: int = 0
    moved: float = 0.0  #: link-clock time of the last progress (the count, an item)

    @property
    def next_seq(self) -> int:
        return len(self.items)


@dataclass
class _Download:
    mission_type: int
    partner: tuple[int, int]
    last_msg: object
    deadline: float
    retries: int = 0


@dataclass(frozen=True)
class _Finished:
    """The last completed upload, to answer a repeated final item (its ACK was lost)."""

    mission_type: int
    partner: tuple[int, int]
    last_seq: int
    result: int


class MissionServer:
    """Stores the three plans and runs the transfer state machine.

    ``send(msg, copies=1)`` sends a message (``copies`` identical packets in one datagram).
    ``on_plan(mission_type, items)`` is called when a plan is
    replaced (upload accepted, or cleared). ``on_set_current(seq)`` handles
    MISSION_SET_CURRENT. ``home_item()`` (ArduPilot) gives the item 0 to report on download.
    """

    def __init__(
        self,
        send: Callable[..., None],
        *,
        on_plan: Callable[[int, list[Item]], None] | None = None,
        on_set_current: Callable[[int], None] | None = None,
        home_item: Callable[[], Item] | None = None,
        fault: str | None = None,
        fault_result: int = mavlink.MAV_MISSION_ERROR,
        ack_copies: int = 1,
    ):
        self._send = send
        self.on_plan = on_plan
        self.on_set_current = on_set_current
        self.home_item = home_item
        self.fault = fault
        self.fault_result = fault_result
        if ack_copies < 1:
            raise ValueError(f"ack_copies must be at least 1, got {ack_copies}")
        self.ack_copies = ack_copies
        self.plans: dict[int, list[Item]] = {t: [] for t in MISSION_TYPES}
        self._tx: _Upload | _Download | None = None
        self._finished: _Finished | None = None
        self._first_attempt = True  # for the *-first-response faults
        self._srtt: float | None = None  # smoothed request -> item time (link clock)
        self._asked: tuple[int, float] | None = None  # a first request awaiting its item
        self._stretch = 1.0  # the first wait for the next item, in item waits (backoff)

    @property
    def fault(self) -> str | None:
        return self._fault

    @fault.setter
    def fault(self, name: str | None) -> None:
        if name is not None and name not in FAULTS:
            raise ValueError(f"unknown mission fault {name!r} (expected one of {FAULTS})")
        self._fault = name

    def item_wait(self, first: bool = False) -> float:
        """Seconds to wait for a requested item before asking again. ``first``: after its
        first request, stretched (doubled) for each item since the last timed one that had
        to be asked for again, so that a round trip longer than the wait still gets timed."""
        wait = (
            ITEM_TIMEOUT if self._srtt is None else max(MIN_ITEM_TIMEOUT, ROUND_TRIPS * self._srtt)
        )
        return wait * (self._stretch if first else 1.0)

    def _timed(self, seq: int, now: float) -> None:
        """An item arrived: time its request if it was asked for once."""
        if self._asked is not None and self._asked[0] == seq:
            sample = now - self._asked[1]
            self._srtt = sample if self._srtt is None else 0.75 * self._srtt + 0.25 * sample
            self._stretch = 1.0
        self._asked = None

    @property
    def busy(self) -> bool:
        """True while a transfer is in progress."""
        return self._tx is not None

    # message entry point -----------------------------------------------------------
    def handle(self, msg, now: float) -> bool:
        """Process one mission-protocol message; True if it was one."""
        kind = msg.get_type()
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "MISSION_COUNT":
            self._on_count(msg, partner, now)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(Item.from_msg(msg), partner, now)
        elif kind == "MISSION_REQUEST_LIST":
            self._on_request_list(msg, partner, now)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(msg, partner, now, legacy=kind == "MISSION_REQUEST")
        elif kind == "MISSION_ACK":
            self._on_ack(msg)
        elif kind == "MISSION_CLEAR_ALL":
            self._on_clear(msg, partner)
        elif kind == "MISSION_SET_CURRENT":
            if self.on_set_current is not None:
                self.on_set_current(int(msg.seq))
        else:
            return False
        return True

    def tick(self, now: float) -> None:
        """Run the timeouts: re-request, re-send, or cancel a stalled transfer."""
        tx = self._tx
        if tx is None or now < tx.deadline:
            return
        tx.retries += 1
        if isinstance(tx, _Upload):
            if tx.retries > MAX_RETRIES and now - tx.moved >= UPLOAD_PATIENCE:
                self._ack(tx.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED, tx.mission_type)
                self._tx = None
                return
            if self._asked is not None:  # the first request of this item went unanswered
                self._stretch = min(2.0 * self._stretch, 8.0)
            tx.deadline = now + self.item_wait()
            self._request(tx)
        else:
            if tx.retries > MAX_RETRIES:
                self._tx = None
                return
            tx.deadline = now + DEFAULT_TIMEOUT
            self._send(tx.last_msg)

    # upload ------------------------------------------------------------------------
    def _on_count(self, msg, partner, now) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        if self._fault == "write-mission-count-no-response":
            return
        if self._fault == "write-mission-count-first-response" and self._first_attempt:
            self._first_attempt = False
            return
        self._first_attempt = True
        if mission_type not in MISSION_TYPES:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        self._tx = None
        self._finished = None
        if msg.count == 0:
            self._store(mission_type, [])
            self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mission_type)
            return
        if msg.count > MAX_ITEMS:
            self._ack(partner, mavlink.MAV_MISSION_NO_SPACE, mission_type)
            return
        tx = _Upload(mission_type, int(msg.count), partner, [], now + self.item_wait(True), 0, now)
        self._tx = tx
        self._request(tx, now)

    def _request(self, tx: _Upload, first: float | None = None) -> None:
        """Request the next item, subject to the write faults; ``first``: the time of its
        first request (None: asked again, not to be timed)."""
        seq = tx.next_seq
        self._asked = None if first is None else (seq, first)
        fault = self._fault
        if fault == "write-request1-no-response" and seq == 1:
            return
        if fault == f"write-request{seq}-error-ack":
            self._ack(tx.partner, self.fault_result, tx.mission_type)
            self._tx = None
            return
        if fault == f"write-request{seq}-incorrect-sequence":
            seq += 1
        self._send(mavlink.MAVLink_mission_request_int_message(*tx.partner, seq, tx.mission_type))

    def _on_item(self, item: Item, partner, now) -> None:
        tx = self._tx
        if not isinstance(tx, _Upload) or partner != tx.partner:
            done = self._finished
            if done and done.partner == partner and item.seq == done.last_seq:
                self._ack(partner, done.result, done.mission_type)
            return
        if item.mission_type != tx.mission_type or item.seq != tx.next_seq:
            # A duplicate or an item of another type: ask again for the one wanted.
            tx.deadline = now + self.item_wait()
            self._request(tx)
            return
        self._timed(item.seq, now)
        is_home = (
            self.home_item is not None
            and item.seq == 0
            and tx.mission_type == mavlink.MAV_MISSION_TYPE_MISSION
        )
        result = check_item(item, tx.mission_type, ardupilot_home=is_home)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self._ack(partner, result, tx.mission_type)
            self._tx = None
            return
        tx.items.append(item)
        tx.retries = 0
        tx.moved = now
        tx.deadline = now + self.item_wait(True)
        if tx.next_seq < tx.count:
            if self._fault == "write-final-ack-missing-requests" and tx.next_seq == 3:
                self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, tx.mission_type)
                self._tx = None
                return
            self._request(tx, now)
            return
        self._tx = None
        result = check_plan(tx.items, tx.mission_type)
        if self._fault == "write-final-ack-error-ack":
            result = self.fault_result
        if result == mavlink.MAV_MISSION_ACCEPTED:
            self._store(tx.mission_type, tx.items)
        if self._fault != "write-final-ack-no-response":
            self._finished = _Finished(tx.mission_type, partner, tx.count - 1, result)
            ack = mavlink.MAVLink_mission_ack_message(*partner, result, tx.mission_type)
            self._send(ack, copies=self.ack_copies)

    def _store(self, mission_type: int, items: list[Item]) -> None:
        self.plans[mission_type] = list(items)
        if self.on_plan is not None:
            self.on_plan(mission_type, list(items))

    # download ----------------------------------------------------------------------
    def _on_request_list(self, msg, partner, now) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        if self._fault == "read-request-list-no-response":
            return
        if self._fault == "read-request-list-first-response" and self._first_attempt:
            self._first_attempt = False
            return
        self._first_attempt = True
        if mission_type not in MISSION_TYPES:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        self._finished = None
        count = len(self.plans[mission_type])
        reply = mavlink.MAVLink_mission_count_message(*partner, count, mission_type)
        self._tx = _Download(mission_type, partner, reply, now + DEFAULT_TIMEOUT)
        self._send(reply)

    def _on_request(self, msg, partner, now, legacy: bool) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        seq = int(msg.seq)
        items = self.plans.get(mission_type)
        if items is None or not 0 <= seq < len(items):
            self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            self._tx = None
            return
        fault = self._fault
        if fault == f"read-request{seq}-no-response":
            return
        if fault == "read-request1-first-response" and seq == 1 and self._first_attempt:
            self._first_attempt = False  # reset by the next MISSION_REQUEST_LIST
            return
        if fault == f"read-request{seq}-error-ack":
            self._ack(partner, self.fault_result, mission_type)
            self._tx = None
            return
        if fault == f"read-request{seq}-incorrect-sequence":
            wrong = self._download_item(mission_type, min(seq + 1, len(items) - 1))
            item = replace(wrong, seq=seq + 1)
        else:
            item = self._download_item(mission_type, seq)
        reply = item.to_msg(partner, legacy=legacy)
        self._tx = _Download(mission_type, partner, reply, now + DEFAULT_TIMEOUT)
        self._send(reply)

    def _download_item(self, mission_type: int, seq: int) -> Item:
        """The stored item as uploaded (ArduPilot: item 0 is the current home)."""
        if mission_type == mavlink.MAV_MISSION_TYPE_MISSION and seq == 0 and self.home_item:
            return self.home_item()
        return self.plans[mission_type][seq]

    def _on_ack(self, msg) -> None:
        if self._tx is not None and int(getattr(msg, "mission_type", 0)) == self._tx.mission_type:
            # End of a download, or the client cancelling an upload.
            self._tx = None

    # clear -------------------------------------------------------------------------
    def _on_clear(self, msg, partner) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        if mission_type == mavlink.MAV_MISSION_TYPE_ALL:
            types = MISSION_TYPES
        elif mission_type in MISSION_TYPES:
            types = (mission_type,)
        else:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        if self._tx is not None and self._tx.mission_type in types:
            self._tx = None
        for t in types:
            self._store(t, [])
        self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mission_type)

    def _ack(self, partner, result: int, mission_type: int) -> None:
        self._send(mavlink.MAVLink_mission_ack_message(*partner, result, mission_type))
