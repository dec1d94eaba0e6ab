"""Starting a mission through MAVProxy's master link: arm, mission mode, MISSION_START.

:class:`StartSequence` sends one command at a time and moves on when the vehicle's
COMMAND_ACK accepts it; it never waits: :meth:`StartSequence.on_ack` takes the vehicle's
acknowledgements and :meth:`StartSequence.poll` resends a command whose ACK did not come
within ``ack_timeout`` seconds (``retries`` times, as MAVLink's command protocol asks),
then gives up. Both raise :class:`FlightError` with a one-line reason.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from dcs_gcs.errors import LinkError

#: The mission mode's name (as pymavlink's mode mappings spell it) per autopilot.
MISSION_MODE = {"px4": "MISSION", "ardupilot": "AUTO"}


class FlightError(LinkError):
    """The vehicle refused a start command or stopped answering."""


@dataclass
class Step:
    """One command: its name, MAV_CMD number and the function that sends it."""

    name: str
    command: int
    send: Callable[[], None]


class StartSequence:
    """Send ``steps`` in order, each acknowledged before the next is sent."""

    def __init__(
        self,
        steps: list[Step],
        now: float,
        mavlink: Any,
        ack_timeout: float = 1.5,
        retries: int = 3,
    ):
        if not steps:
            raise ValueError("a start sequence needs at least one step")
        self.steps = steps
        self.mavlink = mavlink
        self.ack_timeout = ack_timeout
        self.retries = retries
        self.index = 0
        self.attempts = 0
        self.sent_at = now
        self.accepted: list[str] = []
        self._send(now)

    @property
    def step(self) -> Step | None:
        return self.steps[self.index] if self.index < len(self.steps) else None

    @property
    def done(self) -> bool:
        return self.index >= len(self.steps)

    def _send(self, now: float) -> None:
        self.attempts += 1
        self.sent_at = now
        self.steps[self.index].send()

    def on_ack(self, msg: Any, now: float) -> str | None:
        """Take a COMMAND_ACK; returns the name of a step it completed, else None."""
        step = self.step
        if step is None or msg.command != step.command:
            return None
        if msg.result == self.mavlink.MAV_RESULT_IN_PROGRESS:
            self.sent_at = now
            return None
        if msg.result != self.mavlink.MAV_RESULT_ACCEPTED:
            raise FlightError(f"vehicle refused {step.name}: {self.result_name(msg.result)}")
        self.accepted.append(step.name)
        self.index += 1
        self.attempts = 0
        if not self.done:
            self._send(now)
        return step.name

    def poll(self, now: float) -> None:
        """Resend an unacknowledged command, or raise once its retries are used up."""
        step = self.step
        if step is None or now - self.sent_at < self.ack_timeout:
            return
        if self.attempts > self.retries:
            raise FlightError(
                f"no COMMAND_ACK for {step.name} after {self.attempts} tries (link lost?)"
            )
        self._send(now)

    def result_name(self, value: int) -> str:
        entry = self.mavlink.enums.get("MAV_RESULT", {}).get(value)
        return entry.name if entry is not None else f"MAV_RESULT {value}"


def start_steps(master: Any, mavlink: Any, autopilot: str) -> list[Step]:
    """Arm, switch to the mission mode of ``autopilot`` and start the mission, through
    pymavlink's own helpers on MAVProxy's ``master`` connection."""
    mode = MISSION_MODE[autopilot]
    mapping = master.mode_mapping() or {}
    if mode not in mapping:
        raise FlightError(
            f"the vehicle has no {mode} mode (its modes: {', '.join(sorted(mapping)) or 'none'})"
        )

    def mission_start() -> None:
        master.mav.command_long_send(
            master.target_system,
            master.target_component,
            mavlink.MAV_CMD_MISSION_START,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
        )

    return [
        Step("ARM", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, master.arducopter_arm),
        Step(f"mode {mode}", mavlink.MAV_CMD_DO_SET_MODE, lambda: master.set_mode(mode)),
        Step("MISSION_START", mavlink.MAV_CMD_MISSION_START, mission_start),
    ]


#: MISSION_CURRENT.mission_state values (MAVLink MISSION_STATE).
MISSION_STATE_ACTIVE = 3
MISSION_STATE_COMPLETE = 5


class MissionProgress:
    """Sensing waypoints passed and the end of a linear mission of ``count`` items.

    Fed with MISSION_ITEM_REACHED (sent once per item: item ``seq`` and all before it are
    done) and with the periodic MISSION_CURRENT (items before the current one are done;
    ``mission_state`` COMPLETE means all are), so a REACHED lost on a busy UDP link costs
    nothing. MISSION_CURRENT counts only once one has said ACTIVE, so a report from before
    the start (of a previous flight) is not taken for progress. Each call returns the new
    events: ``("sensing", k, seq)`` for the k-th sensing waypoint (from 1), then
    ``("complete",)``.
    """

    def __init__(self, count: int, sensing: list[int]):
        self.count = count
        self.sensing = list(sensing)
        self.done_through = -1
        self.active_seen = False
        self.complete = False

    def on_reached(self, seq: int) -> list[tuple]:
        return self._done(int(seq))

    def on_current(self, seq: int, state: int) -> list[tuple]:
        if state == MISSION_STATE_ACTIVE:
            self.active_seen = True
        if not self.active_seen:
            return []
        if state == MISSION_STATE_COMPLETE:
            return self._done(self.count - 1)
        return self._done(int(seq) - 1)

    def _done(self, through: int) -> list[tuple]:
        if self.complete or through <= self.done_through:
            return []
        events = [
            ("sensing", k + 1, s)
            for k, s in enumerate(self.sensing)
            if self.done_through < s <= through
        ]
        self.done_through = through
        if through >= self.count - 1:
            self.complete = True
            events.append(("complete",))
        return events
