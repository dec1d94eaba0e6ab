"""The non-blocking start sequence (one command at a time, ACKs, retries, refusals) and the
mission progress (sensing waypoints, completion) from REACHED and MISSION_CURRENT."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from dcs_gcs.mavproxy.flight import (
    MISSION_STATE_ACTIVE,
    MISSION_STATE_COMPLETE,
    FlightError,
    MissionProgress,
    StartSequence,
    Step,
)

ARM, MODE, START = (
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
    mavlink.MAV_CMD_DO_SET_MODE,
    mavlink.MAV_CMD_MISSION_START,
)


def sequence(sent: list[str]) -> StartSequence:
    steps = [
        Step(name, cmd, lambda n=name: sent.append(n))
        for name, cmd in (("ARM", ARM), ("mode MISSION", MODE), ("MISSION_START", START))
    ]
    return StartSequence(steps, 0.0, mavlink, ack_timeout=1.0, retries=2)


def ack(command, result=mavlink.MAV_RESULT_ACCEPTED):
    return mavlink.MAVLink_command_ack_message(command, result, 0, 0, 255, 0)


def test_each_command_waits_for_its_ack():
    sent: list[str] = []
    seq = sequence(sent)
    assert sent == ["ARM"]
    assert seq.on_ack(ack(START), 0.1) is None  # not the command in flight
    assert seq.on_ack(ack(ARM, mavlink.MAV_RESULT_IN_PROGRESS), 0.2) is None
    assert seq.on_ack(ack(ARM), 0.3) == "ARM"
    assert sent == ["ARM", "mode MISSION"]
    assert seq.on_ack(ack(MODE), 0.4) == "mode MISSION"
    assert seq.on_ack(ack(START), 0.5) == "MISSION_START"
    assert seq.done and sent == ["ARM", "mode MISSION", "MISSION_START"]
    assert seq.accepted == ["ARM", "mode MISSION", "MISSION_START"]


def test_refusal_is_named():
    seq = sequence([])
    seq.on_ack(ack(ARM), 0.1)
    with pytest.raises(FlightError, match="refused mode MISSION: MAV_RESULT_DENIED"):
        seq.on_ack(ack(MODE, mavlink.MAV_RESULT_DENIED), 0.2)


def test_unanswered_command_is_resent_then_given_up():
    sent: list[str] = []
    seq = sequence(sent)
    seq.poll(0.5)
    assert sent == ["ARM"]
    seq.poll(1.1)
    seq.poll(2.2)
    assert sent == ["ARM"] * 3
    with pytest.raises(FlightError, match="no COMMAND_ACK for ARM after 3 tries"):
        seq.poll(3.3)


def test_progress_from_reached_and_current():
    p = MissionProgress(10, [3, 6])
    assert p.on_current(9, MISSION_STATE_COMPLETE) == []  # before the start: not ours
    assert p.on_current(2, MISSION_STATE_ACTIVE) == []
    assert p.on_reached(3) == [("sensing", 1, 3)]
    assert p.on_reached(3) == []
    # REACHED for 4..7 lost: MISSION_CURRENT moving to 8 says 6 was passed.
    assert p.on_current(8, MISSION_STATE_ACTIVE) == [("sensing", 2, 6)]
    assert p.on_current(8, MISSION_STATE_ACTIVE) == []
    assert p.on_reached(9) == [("complete",)]
    assert p.complete and p.on_current(9, MISSION_STATE_COMPLETE) == []


def test_progress_complete_from_mission_state_alone():
    p = MissionProgress(5, [1, 2])
    assert p.on_current(0, MISSION_STATE_ACTIVE) == []
    assert p.on_current(4, MISSION_STATE_COMPLETE) == [
        ("sensing", 1, 1),
        ("sensing", 2, 2),
        ("complete",),
    ]


def test_progress_without_mission_state_uses_reached_only():
    p = MissionProgress(3, [1])
    assert p.on_current(2, 0) == []  # MAVLink 1 or an old autopilot: no state, no trust
    assert p.on_reached(1) == [("sensing", 1, 1)]
    assert p.on_reached(2) == [("complete",)]
