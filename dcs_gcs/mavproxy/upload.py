"""A plan's mission handed to MAVProxy's wp module, and the vehicle's answer watched.

MAVProxy keeps a mission as ``MISSION_ITEM`` messages (x, y in degrees) in the wp module's
``wploader`` and sends each as ``MISSION_ITEM_INT`` with ``int(x * 1e7)`` when the vehicle
requests it. :func:`wp_items` builds those messages from :class:`dcs_gcs.mission.Mission`
items, choosing for every coordinate the double whose truncation is exactly the planned
``lat * 1e7`` integer, so the vehicle receives the items :func:`dcs_gcs.mission.plan_to_mission`
made, bit for bit. :func:`hand_to_wp` fills the loader and starts MAVProxy's own upload;
:class:`UploadWatch` follows the vehicle's requests and final MISSION_ACK and says when
to start again.
"""

from __future__ import annotations

import math
from typing import Any

from dcs_gcs.errors import LinkError
from dcs_gcs.mission import Mission, MissionItem

#: Seconds without a request or ACK from the vehicle before an upload attempt has failed:
#: the vehicle asks again after the protocol's 1.5 s up to 5 times, and MAVProxy's main loop
#: (which hands us its packets) can stall for seconds on a busy machine.
UPLOAD_TIMEOUT = 5.0
#: Tries of one upload (a vehicle's cancel or silence starts it again).
UPLOAD_ATTEMPTS = 3
#: Seconds between a failed attempt and the next: MAVProxy answers every request it reads
#: while loading, and a late re-request of the last item from the failed attempt would end
#: the next one (the wp module stops loading after serving the last item).
RESTART_DELAY = 1.0


class UploadError(LinkError):
    """The vehicle did not take the mission (rejected it or stopped answering)."""


def degrees_for(e7: int) -> float:
    """A float ``d`` with ``int(d * 1e7) == e7`` (MAVProxy truncates toward zero)."""
    d = e7 / 1e7
    toward = math.copysign(math.inf, e7)
    for _ in range(8):
        if int(d * 1.0e7) == e7:
            return d
        d = math.nextafter(d, toward)
    raise ValueError(f"no double truncates to {e7} * 1e-7")


def wp_items(
    mission: Mission, mavlink: Any, target: tuple[int, int], has_location: Any
) -> list[Any]:
    """``MISSION_ITEM`` messages (``mavlink``: MAVProxy's dialect module) for every item.

    ``has_location(command) -> bool`` is the wp module's own test of which commands carry
    degrees in x/y (so its conversion back to ``MISSION_ITEM_INT`` inverts ours).
    """
    out = []
    for item in mission.items:
        out.append(_message(item, mavlink, target, bool(has_location(item.command))))
    return out


def _message(item: MissionItem, mavlink: Any, target: tuple[int, int], located: bool) -> Any:
    if located:
        x, y = degrees_for(int(item.x)), degrees_for(int(item.y))
    else:
        x, y = item.x, item.y
    return mavlink.MAVLink_mission_item_message(
        target[0],
        target[1],
        item.seq,
        item.frame,
        item.command,
        item.current,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        x,
        y,
        item.z,
        item.mission_type,
    )


def hand_to_wp(wp: Any, mission: Mission, mavlink: Any) -> int:
    """Replace the wp module's mission with ``mission`` and start its upload (MISSION_COUNT).

    Returns the number of items. ``wp`` is MAVProxy's wp module instance.
    """
    return hand_to_module(wp, mission.items, mavlink)


def hand_to_module(module: Any, items: list[MissionItem], mavlink: Any) -> int:
    """Replace the items of a MAVProxy mission-item module (``wp``, or ``fence`` with fence
    items) and start its upload; returns the number of items."""
    loader = module.wploader
    target = (module.target_system, module.target_component)
    items = [_message(it, mavlink, target, bool(module.has_location(it.command))) for it in items]
    loader.clear()
    loader.target_system, loader.target_component = target
    for msg in items:
        loader.add(msg)
    loader.expected_count = loader.count()
    module.send_all_waypoints()
    return loader.count()


class UploadWatch:
    """Follow one mission upload from the vehicle's side, over up to ``attempts`` tries.

    Feed every message from the vehicle to :meth:`on_packet` and call :meth:`check` now and
    then. ``on_packet`` returns ``"ok"`` once the vehicle acknowledges the whole mission and
    raises :class:`UploadError` when it rejects it. A transient failure (the vehicle cancels
    the transfer because items came too late, or it says nothing for ``timeout`` seconds,
    e.g. a lost MISSION_COUNT, which MAVProxy never resends) makes ``on_packet`` / ``check``
    return its reason: the caller waits (:meth:`wait_before_restart`, :meth:`restart_due`)
    until the vehicle's requests of the failed attempt are gone, then starts the upload again
    and calls :meth:`restart`, as the CLI's mission client restarts; after the last attempt
    it is an :class:`UploadError`.
    """

    def __init__(
        self,
        count: int,
        now: float,
        mavlink: Any,
        source: tuple[int, int],
        *,
        timeout: float = UPLOAD_TIMEOUT,
        attempts: int = UPLOAD_ATTEMPTS,
    ):
        self.count = count
        self.mavlink = mavlink
        self.source = source
        self.timeout = timeout
        self.attempts = attempts
        self.attempt = 1
        self.started = now
        self.last_news = now
        self.requested: set[int] = set()
        self.restart_at: float | None = None

    def wait_before_restart(self, until: float) -> None:
        """Ignore the vehicle until ``until`` (its requests of the failed attempt drain)."""
        self.restart_at = until

    def restart_due(self, now: float) -> bool:
        return self.restart_at is not None and now >= self.restart_at

    def restart(self, now: float) -> None:
        """The upload was started again."""
        self.attempt += 1
        self.restart_at = None
        self.last_news = now
        self.requested.clear()

    def on_packet(self, msg: Any, now: float) -> str | None:
        kind = msg.get_type()
        if self.restart_at is not None:
            return None
        if getattr(msg, "mission_type", 0) != self.mavlink.MAV_MISSION_TYPE_MISSION:
            return None
        if (getattr(msg, "target_system", 0), getattr(msg, "target_component", 0)) not in (
            self.source,
            (self.source[0], 0),
            (0, 0),
        ):
            return None
        if kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
            self.requested.add(int(msg.seq))
            self.last_news = now
        elif kind == "MISSION_ACK":
            self.last_news = now
            if msg.type == self.mavlink.MAV_MISSION_ACCEPTED:
                if len(self.requested) < self.count:
                    raise UploadError(
                        f"vehicle acknowledged after {len(self.requested)} of {self.count} "
                        "items (a concurrent upload?)"
                    )
                return "ok"
            if msg.type == self.mavlink.MAV_MISSION_OPERATION_CANCELLED:
                return self._transient(
                    f"the vehicle cancelled the transfer after {len(self.requested)} of "
                    f"{self.count} items (answers too slow?)"
                )
            raise UploadError(f"vehicle rejected the mission: {self.result_name(msg.type)}")
        return None

    def result_name(self, value: int) -> str:
        enum = self.mavlink.enums.get("MAV_MISSION_RESULT", {})
        entry = enum.get(value)
        return entry.name if entry is not None else f"MAV_MISSION_RESULT {value}"

    def check(self, now: float) -> str | None:
        if self.restart_at is not None or now - self.last_news <= self.timeout:
            return None
        return self._transient(
            f"no answer from the vehicle for {self.timeout:g} s after {len(self.requested)} "
            f"of {self.count} items"
        )

    def _transient(self, reason: str) -> str:
        if self.attempt >= self.attempts:
            raise UploadError(f"{reason}; gave up after {self.attempt} attempts")
        return reason
