"""Plan items as MAVProxy wp-module messages: exact on the wire; the upload watcher."""

from __future__ import annotations

import numpy as np
import pytest
from MAVProxy.modules.lib.mission_item_protocol import MissionItemProtocolModule
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from dcs_gcs.mavproxy.upload import UploadError, UploadWatch, degrees_for, wp_items
from dcs_gcs.mission import first_difference, plan_to_mission

SOURCE = (255, 0)


class WireConversion:
    """MAVProxy's own MISSION_ITEM -> MISSION_ITEM_INT conversion (its unbound methods)."""

    has_location = MissionItemProtocolModule.has_location
    to_int = MissionItemProtocolModule.wp_to_mission_item_int


def test_degrees_truncate_to_the_planned_integer():
    rng = np.random.default_rng(0)
    values = np.concatenate(
        [rng.integers(-1_800_000_000, 1_800_000_000, 20_000), [0, 1, -1, 212850000, -1578400000]]
    )
    naive_misses = 0
    for e7 in map(int, values):
        assert int(degrees_for(e7) * 1.0e7) == e7
        naive_misses += int((e7 / 1e7) * 1.0e7) != e7
    assert naive_misses > 0  # the plain division would be off by one for some of them


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_wp_items_reach_the_wire_unchanged(plan_factory, autopilot, monkeypatch):
    monkeypatch.setattr(mavutil, "mavlink", mavlink)  # MAVProxy runs MAVLink 2 ardupilotmega
    mission = plan_to_mission(plan_factory(autopilot=autopilot, hold_time=1.5))
    conv = WireConversion()
    msgs = wp_items(mission, mavlink, (1, 1), conv.has_location)
    assert len(msgs) == len(mission)
    for item, msg in zip(mission.items, msgs, strict=True):
        assert msg.get_type() == "MISSION_ITEM"
        wire = conv.to_int(msg)
        assert (wire.target_system, wire.target_component) == (1, 1)
        assert first_difference(item, wire) is None, (item, wire)
        assert wire.seq == item.seq and wire.current == item.current


def _request(seq, target=SOURCE, mission_type=0):
    msg = mavlink.MAVLink_mission_request_int_message(*target, seq, mission_type)
    msg._header = mavlink.MAVLink_header(msg.id, srcSystem=1, srcComponent=1)
    return msg


def _ack(result, target=SOURCE, mission_type=0):
    return mavlink.MAVLink_mission_ack_message(*target, result, mission_type)


def test_watch_accepts_a_complete_upload():
    watch = UploadWatch(3, 0.0, mavlink, SOURCE)
    for seq in (0, 1, 1, 2):  # a repeated request is fine
        assert watch.on_packet(_request(seq), 0.1) is None
    assert watch.on_packet(_ack(mavlink.MAV_MISSION_ACCEPTED), 0.2) == "ok"


def test_watch_names_a_rejection_and_an_early_ack():
    watch = UploadWatch(3, 0.0, mavlink, SOURCE)
    with pytest.raises(UploadError, match="rejected the mission: MAV_MISSION_NO_SPACE"):
        watch.on_packet(_ack(mavlink.MAV_MISSION_NO_SPACE), 0.1)
    watch = UploadWatch(3, 0.0, mavlink, SOURCE)
    watch.on_packet(_request(0), 0.1)
    with pytest.raises(UploadError, match="after 1 of 3 items"):
        watch.on_packet(_ack(mavlink.MAV_MISSION_ACCEPTED), 0.2)


def test_watch_ignores_other_transfers_and_retries_silence():
    watch = UploadWatch(2, 0.0, mavlink, SOURCE, timeout=2.0, attempts=2)
    assert watch.on_packet(_ack(mavlink.MAV_MISSION_ERROR, mission_type=1), 1.0) is None  # fence
    assert watch.on_packet(_ack(mavlink.MAV_MISSION_ERROR, target=(254, 191)), 1.0) is None
    assert watch.on_packet(_request(0, target=(254, 191)), 1.0) is None
    assert watch.check(1.9) is None
    assert watch.check(2.1) == "no answer from the vehicle for 2 s after 0 of 2 items"
    watch.restart(2.1)
    assert watch.check(4.0) is None
    with pytest.raises(UploadError, match="for 2 s after 0 of 2 items; gave up after 2 attempts"):
        watch.check(4.2)


def test_watch_starts_again_after_a_vehicle_cancel():
    watch = UploadWatch(3, 0.0, mavlink, SOURCE, attempts=2)
    watch.on_packet(_request(0), 0.1)
    reason = watch.on_packet(_ack(mavlink.MAV_MISSION_OPERATION_CANCELLED), 0.2)
    assert reason.startswith("the vehicle cancelled the transfer after 1 of 3 items")
    watch.wait_before_restart(1.2)
    assert watch.on_packet(_request(2), 0.3) is None  # a late request of the failed attempt
    assert watch.on_packet(_ack(mavlink.MAV_MISSION_OPERATION_CANCELLED), 0.3) is None
    assert watch.check(10.0) is None  # no timeout while waiting
    assert not watch.restart_due(1.1) and watch.restart_due(1.2)
    watch.restart(1.2)
    assert watch.requested == set() and watch.attempt == 2
    for seq in range(3):
        watch.on_packet(_request(seq), 1.3)
    assert watch.on_packet(_ack(mavlink.MAV_MISSION_ACCEPTED), 1.4) == "ok"
    watch = UploadWatch(3, 0.0, mavlink, SOURCE, attempts=1)
    with pytest.raises(UploadError, match=r"cancelled the transfer .*gave up after 1 attempts"):
        watch.on_packet(_ack(mavlink.MAV_MISSION_OPERATION_CANCELLED), 0.2)
