"""Mission protocol on the wire: transfers, retries, replace-on-accept, MockLink faults."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.geo import GeoFrame
from sitl.mission_server import (
    FAULTS,
    ITEM_TIMEOUT,
    MAX_RETRIES,
    UPLOAD_PATIENCE,
    Item,
    MissionServer,
)

M = mavlink
FENCE, RALLY = M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY


def _items(n: int, mission_type: int = 0, command: int = M.MAV_CMD_NAV_WAYPOINT) -> list[Item]:
    frame = GeoFrame()
    out = []
    for i in range(n):
        lat, lon = frame.domain_to_geodetic(0.1 + 0.01 * (i % 10), 0.1 + 0.01 * (i // 10))
        out.append(
            Item(
                i, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, int(i == 0), 1,
                float(i % 3), 1.5, 0.0, 0.0, round(float(lat) * 1e7),
                round(float(lon) * 1e7), 0.0, mission_type,
            )
        )  # fmt: skip
    return out


def _fence_squares(count: int, kind: int = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION):
    """``count`` square polygons (4 vertex items each) side by side, 0.05 units wide."""
    frame = GeoFrame()
    out = []
    for k in range(count):
        x0 = 0.2 + 0.1 * k
        for dx, dy in ((0, 0), (0.05, 0), (0.05, 0.05), (0, 0.05)):
            lat, lon = frame.domain_to_geodetic(x0 + dx, 0.2 + dy)
            seq = len(out)
            out.append(
                Item(
                    seq, M.MAV_FRAME_GLOBAL_INT, kind, int(seq == 0), 1, 4.0, 0.0, 0.0, 0.0,
                    round(float(lat) * 1e7), round(float(lon) * 1e7), 0.0, FENCE,
                )
            )  # fmt: skip
    return out


def _same(a: Item, b: Item) -> bool:
    fa, fb = a.__dict__, b.__dict__
    return all(
        fa[k] == fb[k] or (isinstance(fa[k], float) and math.isnan(fa[k]) and math.isnan(fb[k]))
        for k in fa
    )


def _upload(b, items, mission_type=0, legacy=False):
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    for _ in range(len(items)):
        req = b.expect("MISSION_REQUEST_INT")
        assert req.mission_type == mission_type
        b.gcs.send(items[req.seq].to_msg((1, 1), legacy=legacy))
    return b.expect("MISSION_ACK")


def _download(b, mission_type=0, legacy=False):
    b.gcs.send(M.MAVLink_mission_request_list_message(1, 1, mission_type))
    count = b.expect("MISSION_COUNT")
    assert count.mission_type == mission_type
    kind = "MISSION_ITEM" if legacy else "MISSION_ITEM_INT"
    out = []
    for seq in range(count.count):
        if legacy:
            b.gcs.send(M.MAVLink_mission_request_message(1, 1, seq, mission_type))
        else:
            b.gcs.send(M.MAVLink_mission_request_int_message(1, 1, seq, mission_type))
        out.append(Item.from_msg(b.expect(kind)))
    b.gcs.send(M.MAVLink_mission_ack_message(1, 1, 0, mission_type))
    b.steps(1)
    return out


@pytest.mark.parametrize(
    ("change", "result"),
    [
        ({"param1": 5.0}, M.MAV_MISSION_INVALID_PARAM1),  # says 5 vertices, 4 follow
        ({"param1": 2.0}, M.MAV_MISSION_INVALID_PARAM1),  # fewer than 3
        ({"command": M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}, M.MAV_MISSION_INVALID_PARAM1),
    ],
)
def test_a_malformed_fence_is_refused_and_the_old_one_kept(bench, change, result):
    good = _fence_squares(2)
    assert _upload(bench, good, FENCE).type == M.MAV_MISSION_ACCEPTED
    bad = _fence_squares(2)
    bad[2] = Item(**{**bad[2].__dict__, **change})
    assert _upload(bench, bad, FENCE).type == result
    assert bench.vehicle.mission.plans[FENCE] == good
    assert len(bench.vehicle.fence.regions) == 2


def test_a_self_crossing_fence_polygon_is_refused(bench):
    bad = _fence_squares(1)
    bad[1], bad[2] = bad[2], bad[1]  # a bow tie
    bad = [Item(**{**it.__dict__, "seq": k}) for k, it in enumerate(bad)]
    assert _upload(bench, bad, FENCE).type == M.MAV_MISSION_INVALID


@pytest.mark.parametrize("mission_type", [0, FENCE, RALLY])
def test_upload_download_round_trip_for_every_type(bench, mission_type):
    command = {
        0: M.MAV_CMD_NAV_WAYPOINT,
        FENCE: M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        RALLY: M.MAV_CMD_NAV_RALLY_POINT,
    }[mission_type]
    items = _fence_squares(3) if mission_type == FENCE else _items(12, mission_type, command)
    items[5] = Item(**{**items[5].__dict__, "param4": math.nan})  # NaN survives the trip
    assert _upload(bench, items, mission_type).type == M.MAV_MISSION_ACCEPTED
    back = _download(bench, mission_type)
    assert len(back) == 12 and all(_same(a, b) for a, b in zip(items, back, strict=True))
    assert not bench.vehicle.mission.busy
    for other in {0, FENCE, RALLY} - {mission_type}:
        assert bench.vehicle.mission.plans[other] == []


def test_legacy_mission_item_and_request_are_served(bench):
    items = _items(4)
    assert _upload(bench, items, legacy=True).type == M.MAV_MISSION_ACCEPTED
    stored = bench.vehicle.mission.plans[0]
    # MISSION_ITEM carries float32 degrees: the vehicle keeps what arrived, to 1e-7 degrees
    f32 = [
        (round(float(np.float32(i.lat)) * 1e7), round(float(np.float32(i.lon)) * 1e7))
        for i in items
    ]
    assert all(
        abs(s.x - x) <= 1 and abs(s.y - y) <= 1 for s, (x, y) in zip(stored, f32, strict=True)
    )
    back = _download(bench, legacy=True)
    assert all(
        abs(a.x - b.x) <= 200 and abs(a.y - b.y) <= 200 for a, b in zip(back, items, strict=True)
    )


def test_int_and_float_global_frames_give_the_same_target(bench):
    v = bench.vehicle
    base = _items(1)[0]
    for frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        item = Item(**{**base.__dict__, "frame": frame})
        assert _upload(bench, [item]).type == M.MAV_MISSION_ACCEPTED
        v.runner.load(v.mission.plans[0])
        guidance, _ = v.runner.update(0.0, v.model.position, v.home, 2.0)
        assert guidance.position[:2] == pytest.approx([10.0, 10.0], abs=1e-2)  # 1e-7 degrees


def test_clear_and_count_zero(bench):
    _upload(bench, _items(3))
    assert _upload(bench, _fence_squares(2), FENCE).type == M.MAV_MISSION_ACCEPTED
    bench.gcs.send(M.MAVLink_mission_clear_all_message(1, 1, 0))
    ack = bench.expect("MISSION_ACK")
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, 0)
    assert bench.vehicle.mission.plans[0] == [] and len(bench.vehicle.mission.plans[FENCE]) == 8
    bench.gcs.send(M.MAVLink_mission_clear_all_message(1, 1, M.MAV_MISSION_TYPE_ALL))
    assert bench.expect("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert bench.vehicle.mission.plans[FENCE] == [] and not bench.vehicle.fence
    _upload(bench, _items(3))
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, 0, 0))
    assert bench.expect("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert bench.vehicle.mission.plans[0] == []


def test_set_current_answers_with_mission_current(bench):
    _upload(bench, _items(5))
    bench.gcs.clear()
    bench.gcs.send(M.MAVLink_mission_set_current_message(1, 1, 3))
    assert bench.expect("MISSION_CURRENT").seq == 3
    assert bench.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 2) == M.MAV_RESULT_ACCEPTED
    assert bench.vehicle.runner.current == 2
    assert bench.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 9) == M.MAV_RESULT_DENIED


def test_error_mid_upload_keeps_the_old_plan(bench):
    old = _items(3)
    _upload(bench, old)
    bad = _items(4)
    bad[2] = Item(**{**bad[2].__dict__, "frame": M.MAV_FRAME_LOCAL_NED})
    ack = _upload_until_ack(bench, bad)
    assert ack.type == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert bench.vehicle.mission.plans[0] == old
    unknown = _items(2)
    unknown[1] = Item(**{**unknown[1].__dict__, "command": M.MAV_CMD_DO_SET_SERVO})
    assert _upload_until_ack(bench, unknown).type == M.MAV_MISSION_UNSUPPORTED
    jump = _items(2)
    jump[1] = Item(**{**jump[1].__dict__, "command": M.MAV_CMD_DO_JUMP, "param1": 7.0})
    assert _upload_until_ack(bench, jump).type == M.MAV_MISSION_INVALID_PARAM1
    assert bench.vehicle.mission.plans[0] == old


def _upload_until_ack(b, items, mission_type=0):
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    for _ in range(len(items) + 1):
        b.steps(1)
        acks = b.gcs.take("MISSION_ACK")
        if acks:
            return acks[0]
        req = b.expect("MISSION_REQUEST_INT")
        b.gcs.send(items[req.seq].to_msg((1, 1)))
    return b.expect("MISSION_ACK")


def test_vehicle_rerequests_then_cancels_after_retries(bench):
    """Vehicle-side timeouts: 250 ms per item, 5 retries, then OPERATION_CANCELLED."""
    steps_per_timeout = round(ITEM_TIMEOUT / bench.vehicle.clock.dt)
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    assert bench.expect("MISSION_REQUEST_INT").seq == 0
    bench.steps(steps_per_timeout + 1)
    assert [r.seq for r in bench.gcs.take("MISSION_REQUEST_INT")] == [0]  # re-requested
    bench.steps((steps_per_timeout + 1) * MAX_RETRIES)
    ack = bench.expect("MISSION_ACK")
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert len(bench.gcs.take("MISSION_REQUEST_INT")) == MAX_RETRIES - 1
    assert not bench.vehicle.mission.busy and bench.vehicle.mission.plans[0] == []


def test_item_wait_follows_the_round_trip(bench_factory):
    """Once it has timed its requests, the vehicle asks again for an item only after three
    smoothed round trips: on a 400 ms round trip (200 ms each way) it asks for no item twice
    for want of patience, except before its first measurement (the spec's 250 ms)."""
    b = bench_factory(latency_ms=200.0)
    items = _items(8)
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, len(items), 0))
    answered: list[int] = []
    for _ in range(len(items)):  # a ground station that answers each request once
        req = b.expect("MISSION_REQUEST_INT", max_steps=400, where=lambda m: m.seq not in answered)
        answered.append(req.seq)
        b.gcs.send(items[req.seq].to_msg((1, 1)))
    assert b.expect("MISSION_ACK", max_steps=400).type == M.MAV_MISSION_ACCEPTED
    assert answered == list(range(len(items)))
    assert {r.seq for r in b.gcs.take("MISSION_REQUEST_INT")} <= {0}  # before it had timed one
    assert b.vehicle.mission.item_wait() == pytest.approx(3 * 0.4, abs=0.15)
    assert b.vehicle.mission.plans[0] == items


def test_a_measured_wait_asks_more_often_within_the_same_bound(bench):
    """After a timed upload the vehicle asks again every few round trips, and still cancels
    only after the spec's 1.5 s without progress (not after 5 short waits)."""
    assert _upload(bench, _items(3)).type == M.MAV_MISSION_ACCEPTED
    wait = bench.vehicle.mission.item_wait()
    assert wait < ITEM_TIMEOUT
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    assert bench.expect("MISSION_REQUEST_INT").seq == 0
    started = bench.vehicle.clock.now
    ack = bench.expect("MISSION_ACK", max_steps=round(3.0 / bench.vehicle.clock.dt))
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert bench.vehicle.clock.now - started >= UPLOAD_PATIENCE
    again = bench.gcs.take("MISSION_REQUEST_INT")
    assert len(again) > MAX_RETRIES and {r.seq for r in again} == {0}
    assert bench.vehicle.mission.plans[0] == _items(3)  # the previous plan is kept


def test_duplicates_and_out_of_order_are_recovered(bench):
    items = _items(3)
    bench.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    assert bench.expect("MISSION_REQUEST_INT").seq == 0
    bench.gcs.send(items[2].to_msg((1, 1)))  # out of order: the vehicle asks again for 0
    assert bench.expect("MISSION_REQUEST_INT").seq == 0
    bench.gcs.send(items[0].to_msg((1, 1)))
    assert bench.expect("MISSION_REQUEST_INT").seq == 1
    bench.gcs.send(items[0].to_msg((1, 1)))  # duplicate: asks for 1 again
    assert bench.expect("MISSION_REQUEST_INT").seq == 1
    bench.gcs.send(items[1].to_msg((1, 1)))
    assert bench.expect("MISSION_REQUEST_INT").seq == 2
    bench.gcs.send(items[2].to_msg((1, 1)))
    assert bench.expect("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    bench.gcs.send(items[2].to_msg((1, 1)))  # final item again (our ACK was "lost")
    assert bench.expect("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    # download: requests in any order are served
    bench.gcs.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    bench.expect("MISSION_COUNT")
    for seq in (2, 0, 1, 1):
        bench.gcs.send(M.MAVLink_mission_request_int_message(1, 1, seq, 0))
        assert bench.expect("MISSION_ITEM_INT").seq == seq
    bench.gcs.send(M.MAVLink_mission_request_int_message(1, 1, 5, 0))
    assert bench.expect("MISSION_ACK").type == M.MAV_MISSION_INVALID_SEQUENCE


def test_ack_copies_in_one_datagram(bench_factory):
    b = bench_factory(ack_copies=3)
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, 1, 0))
    b.expect("MISSION_REQUEST_INT")
    b.gcs.send(_items(1)[0].to_msg((1, 1)))
    b.steps(2)
    acks = b.gcs.take("MISSION_ACK")
    assert len(acks) == 3 and len({a.get_seq() for a in acks}) == 1


# MockLink faults ------------------------------------------------------------------------
def _fault_bench(bench_factory, fault):
    b = bench_factory(mission_fault=fault, mission_fault_result=M.MAV_MISSION_DENIED)
    b.vehicle.mission.fault = None
    _upload(b, _items(5))  # a stored plan to download, and to keep on failed uploads
    b.gcs.clear()
    b.vehicle.mission.fault = fault
    return b


def test_fault_names_are_mocklinks():
    assert len(FAULTS) == 19 and "write-mission-count-no-response" in FAULTS
    with pytest.raises(ValueError, match="unknown mission fault"):
        MissionServer(lambda m, copies=1: None, fault="explode")


def test_fault_write_mission_count_no_response(bench_factory):
    b = _fault_bench(bench_factory, "write-mission-count-no-response")
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    b.none("MISSION_REQUEST_INT", 100)


def test_fault_write_mission_count_first_response(bench_factory):
    b = _fault_bench(bench_factory, "write-mission-count-first-response")
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    b.none("MISSION_REQUEST_INT", 20)
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    assert b.expect("MISSION_REQUEST_INT").seq == 0


@pytest.mark.parametrize("seq", [0, 1])
def test_fault_write_request_incorrect_sequence(bench_factory, seq):
    b = _fault_bench(bench_factory, f"write-request{seq}-incorrect-sequence")
    items = _items(3)
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    if seq == 1:
        assert b.expect("MISSION_REQUEST_INT").seq == 0
        b.gcs.send(items[0].to_msg((1, 1)))
    assert b.expect("MISSION_REQUEST_INT").seq == seq + 1  # the wrong one


@pytest.mark.parametrize("seq", [0, 1])
def test_fault_write_request_error_ack(bench_factory, seq):
    b = _fault_bench(bench_factory, f"write-request{seq}-error-ack")
    old = list(b.vehicle.mission.plans[0])
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    if seq == 1:
        assert b.expect("MISSION_REQUEST_INT").seq == 0
        b.gcs.send(_items(3)[0].to_msg((1, 1)))
    assert b.expect("MISSION_ACK").type == M.MAV_MISSION_DENIED
    assert b.vehicle.mission.plans[0] == old


def test_fault_write_request1_no_response(bench_factory):
    b = _fault_bench(bench_factory, "write-request1-no-response")
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    assert b.expect("MISSION_REQUEST_INT").seq == 0
    b.gcs.send(_items(3)[0].to_msg((1, 1)))
    b.none("MISSION_REQUEST_INT", 60)


def test_fault_write_final_ack_no_response_and_error(bench_factory):
    b = _fault_bench(bench_factory, "write-final-ack-no-response")
    new = _items(3)
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    for _ in range(3):
        b.gcs.send(new[b.expect("MISSION_REQUEST_INT").seq].to_msg((1, 1)))
    b.none("MISSION_ACK", 100)
    assert b.vehicle.mission.plans[0] == new  # accepted, only the ACK is missing
    b = _fault_bench(bench_factory, "write-final-ack-error-ack")
    old = list(b.vehicle.mission.plans[0])
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    for _ in range(3):
        b.gcs.send(new[b.expect("MISSION_REQUEST_INT").seq].to_msg((1, 1)))
    assert b.expect("MISSION_ACK").type == M.MAV_MISSION_DENIED
    assert b.vehicle.mission.plans[0] == old


def test_fault_write_final_ack_missing_requests(bench_factory):
    b = _fault_bench(bench_factory, "write-final-ack-missing-requests")
    old = list(b.vehicle.mission.plans[0])
    new = _items(6)
    b.gcs.send(M.MAVLink_mission_count_message(1, 1, 6, 0))
    for _ in range(3):
        b.gcs.send(new[b.expect("MISSION_REQUEST_INT").seq].to_msg((1, 1)))
    assert b.expect("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED  # too early
    b.none("MISSION_REQUEST_INT", 50)
    assert b.vehicle.mission.plans[0] == old


def test_fault_read_request_list(bench_factory):
    b = _fault_bench(bench_factory, "read-request-list-no-response")
    b.gcs.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    b.none("MISSION_COUNT", 50)
    b = _fault_bench(bench_factory, "read-request-list-first-response")
    b.gcs.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    b.none("MISSION_COUNT", 10)
    b.gcs.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    assert b.expect("MISSION_COUNT").count == 5


@pytest.mark.parametrize("seq", [0, 1])
def test_fault_read_request_no_response_incorrect_sequence_error_ack(bench_factory, seq):
    b = _fault_bench(bench_factory, f"read-request{seq}-no-response")
    b.gcs.send(M.MAVLink_mission_request_int_message(1, 1, seq, 0))
    b.none("MISSION_ITEM_INT", 20)
    b.gcs.send(M.MAVLink_mission_request_int_message(1, 1, 2, 0))
    assert b.expect("MISSION_ITEM_INT").seq == 2  # other items are served
    b = _fault_bench(bench_factory, f"read-request{seq}-incorrect-sequence")
    b.gcs.send(M.MAVLink_mission_request_int_message(1, 1, seq, 0))
    assert b.expect("MISSION_ITEM_INT").seq == seq + 1
    b = _fault_bench(bench_factory, f"read-request{seq}-error-ack")
    b.gcs.send(M.MAVLink_mission_request_int_message(1, 1, seq, 0))
    assert b.expect("MISSION_ACK").type == M.MAV_MISSION_DENIED


def test_fault_read_request1_first_response(bench_factory):
    b = _fault_bench(bench_factory, "read-request1-first-response")
    b.gcs.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    b.expect("MISSION_COUNT")
    b.gcs.send(M.MAVLink_mission_request_int_message(1, 1, 1, 0))
    b.none("MISSION_ITEM_INT", 10)
    b.gcs.send(M.MAVLink_mission_request_int_message(1, 1, 1, 0))
    assert b.expect("MISSION_ITEM_INT").seq == 1
