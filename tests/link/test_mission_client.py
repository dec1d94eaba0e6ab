"""The mission client against MAVSDK's MissionRawServer (an independent implementation of
the protocol), against a silent vehicle (timeouts), and against scripted corner cases."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.errors import Cancelled, LinkError
from dcs_gcs.link.connection import MavConnection, connect
from dcs_gcs.link.mission_client import (
    AckTimeout,
    MaxRetryExceeded,
    MissingRequests,
    MissionClient,
    MissionError,
    MissionRejected,
    MissionTypeMismatch,
    RequestRangeError,
)
from dcs_gcs.mission import plan_to_mission
from dcs_gcs.mission.items import MissionItem
from tests.timing import LATE, wait_until


def hundred_items(plan_factory, autopilot="px4"):
    mission = plan_to_mission(plan_factory(autopilot=autopilot, spacing=3.0))
    assert len(mission) >= 100
    return mission.items[:100]


def vehicle_items(vehicle) -> list[dict]:
    line = vehicle.next_line(5.0)
    assert line is not None, "MAVSDK reported no incoming mission"
    report = json.loads(line)
    assert report["result"] == "SUCCESS"
    return report["items"]


def assert_identical(ours: list[MissionItem], theirs: list[dict]) -> None:
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs, strict=True):
        for name, value in b.items():
            mine = getattr(a, name)
            if name.startswith("param") or name == "z":
                mine = float(np.float32(mine))
                mine = None if math.isnan(mine) else mine
            assert mine == value, f"seq {a.seq} {name}: sent {mine!r}, MAVSDK got {value!r}"


@pytest.fixture(scope="module")
def link(mavsdk_vehicle):
    conn = connect(mavsdk_vehicle.url, timeout=10.0)
    try:
        yield conn
    finally:
        conn.close()


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_upload_to_mavsdk_items_identical(link, mavsdk_vehicle, plan_factory, autopilot):
    items = hundred_items(plan_factory, autopilot)
    result = MissionClient(link).upload(items, home_item=autopilot == "ardupilot")
    assert result.verified and result.items == 100
    assert_identical(items, vehicle_items(mavsdk_vehicle))
    assert [i.seq for i in result.verify.items] == list(range(100))


def test_upload_over_tcp(start_mavsdk_vehicle, plan_factory):
    vehicle = start_mavsdk_vehicle(tcp=True)
    with connect(vehicle.url, timeout=10.0) as conn:
        items = hundred_items(plan_factory)
        assert MissionClient(conn).upload(items).verified
    assert_identical(items, vehicle_items(vehicle))


def test_progress_states_download_and_clear(link, mavsdk_vehicle, plan_factory):
    items = hundred_items(plan_factory)[:20]
    calls = []
    client = MissionClient(link)
    result = client.upload(items, progress=lambda d, t, label: calls.append((d, t, label)))
    vehicle_items(mavsdk_vehicle)
    uploads = [c for c in calls if c[2].startswith("upload")]
    downloads = [c for c in calls if c[2].startswith("download")]
    assert [d for d, _, _ in uploads] == list(range(1, 21)) and all(t == 20 for _, t, _ in uploads)
    assert [d for d, _, _ in downloads] == list(range(1, 21))
    assert [s for s, _ in result.upload.states] == [
        "WaitRequest",
        "SendingItems",
        "WaitFinalAck",
        "Done",
    ]
    assert [s for s, _ in result.verify.states] == ["WaitCount", "Downloading", "Done"]
    client.set_current(3)
    client.clear()
    assert client.download().items == []


def test_cancel_from_progress_keeps_previous_mission(link, mavsdk_vehicle, plan_factory):
    items = hundred_items(plan_factory)
    client = MissionClient(link)
    client.upload(items[:10])
    vehicle_items(mavsdk_vehicle)

    def stop_at_5(done, total, label):
        if done == 5:
            raise Cancelled("operator stop")

    with pytest.raises(Cancelled):
        client.upload([it.with_seq(k) for k, it in enumerate(items[10:60])], progress=stop_at_5)
    kept = client.download().items
    assert [(i.x, i.y) for i in kept] == [(i.x, i.y) for i in items[:10]]


def test_mission_types_are_kept_apart(link, mavsdk_vehicle):
    client = MissionClient(link)
    vertex = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    fence = [
        MissionItem(k, mavlink.MAV_FRAME_GLOBAL_INT, vertex, param1=4, x=x, y=y, mission_type=1)
        for k, (x, y) in enumerate([(0, 0), (0, 100), (100, 100), (100, 0)])
    ]
    try:
        result = client.upload(fence, mission_type=mavlink.MAV_MISSION_TYPE_FENCE)
    except MissionRejected as exc:
        pytest.skip(f"MAVSDK's server rejects fences: {exc.result}")
    assert result.verified


# ---------------------------------------------------------------- a silent vehicle
@pytest.mark.parametrize(
    "operation, awaited",
    [
        ("upload", "MISSION_COUNT"),
        ("download", "MISSION_REQUEST_LIST"),
        ("clear", "MISSION_CLEAR_ALL"),
    ],
)
def test_silent_vehicle_times_out_within_bounds(scripted_peer, operation, awaited):
    peer = scripted_peer()  # heartbeats, never answers the mission protocol
    timeout, retries = 0.1, 3
    with connect(peer.url, timeout=5.0) as conn:
        client = MissionClient(conn, timeout=timeout, retries=retries)
        call = {
            "upload": lambda: client.upload([MissionItem(0, 6, 16, x=1, y=2)]),
            "download": client.download,
            "clear": client.clear,
        }[operation]
        t0 = time.monotonic()
        with pytest.raises(AckTimeout) as err:
            call()
        elapsed = time.monotonic() - t0
    assert (retries + 1) * timeout <= elapsed < (retries + 1) * timeout + LATE
    assert err.value.retries == retries
    wait_until(lambda: len(peer.of_type(awaited)) >= retries + 1, what=f"{awaited} x{retries + 1}")
    assert len(peer.of_type(awaited)) == retries + 1
    cancels = [m for m in peer.of_type("MISSION_ACK") if m.type == 15]
    assert len(cancels) == (0 if operation == "clear" else 1)


# ---------------------------------------------------------------- scripted corner cases
def _serve(count_reply):
    """A vehicle script: on MISSION_COUNT call ``count_reply(peer, msg)``; afterwards each
    item received is answered by ``peer.next(peer, item)``."""

    def script(peer, msg):
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            count_reply(peer, msg)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and hasattr(peer, "next"):
            peer.next(peer, msg)

    return script


def _items(n):
    return [
        MissionItem(k, 6, 16, param2=2.0, x=212850000 + k, y=-1578400000, z=10.0) for k in range(n)
    ]


def test_legacy_repeated_and_out_of_order_requests_are_served(scripted_peer):
    order = [0, 0, 2, 1, 2, 3]  # repeat 0, jump ahead to 2, back to 1

    def start(peer, msg):
        peer.todo = list(order)
        peer.mav.mission_ack_send(255, 190, 0, 0)  # a stale ACK of an earlier upload
        peer.mav.mission_request_send(255, 190, peer.todo.pop(0), 0)  # legacy request

    def next_(peer, item):
        if peer.todo:
            peer.mav.mission_request_int_send(255, 190, peer.todo.pop(0), 0)
        else:
            peer.mav.mission_ack_send(255, 190, 0, 0)

    peer = scripted_peer(_serve(start))
    peer.next = next_
    with connect(peer.url) as conn:
        result = MissionClient(conn, timeout=0.5).upload(_items(4), verify=False)
    assert result.upload.reserved == 2
    legacy = peer.of_type("MISSION_ITEM")
    assert len(legacy) == 1 and legacy[0].x == pytest.approx(21.285, abs=1e-4)
    assert legacy[0].frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert [m.seq for m in peer.of_type("MISSION_ITEM_INT")] == [0, 2, 1, 2, 3]


@pytest.mark.parametrize(
    "reply, error, check",
    [
        (
            lambda p, m: p.mav.mission_ack_send(255, 190, 4, 0),
            MissionRejected,
            lambda e: e.result == "MAV_MISSION_NO_SPACE",
        ),
        (
            lambda p, m: p.mav.mission_request_int_send(255, 190, 0, 1),
            MissionTypeMismatch,
            lambda e: "fence" in str(e),
        ),
        (
            lambda p, m: p.mav.mission_request_int_send(255, 190, 7, 0),
            RequestRangeError,
            lambda e: "item 7" in str(e),
        ),
        (
            lambda p, m: (
                setattr(p, "next", lambda p, item: p.mav.mission_ack_send(255, 190, 0, 0)),
                p.mav.mission_request_int_send(255, 190, 0, 0),
            ),
            MissingRequests,
            lambda e: e.missing == [1, 2],
        ),
        (
            lambda p, m: (
                setattr(p, "next", lambda p, item: p.mav.mission_request_int_send(255, 190, 0, 0)),
                p.mav.mission_request_int_send(255, 190, 0, 0),
            ),
            MaxRetryExceeded,
            lambda e: "without progress" in str(e),
        ),
    ],
)
def test_protocol_errors_are_named(scripted_peer, reply, error, check):
    peer = scripted_peer(_serve(reply))
    with connect(peer.url) as conn, pytest.raises(error) as err:
        MissionClient(conn, timeout=0.5).upload(_items(3))
    assert isinstance(err.value, MissionError) and isinstance(err.value, LinkError)
    assert err.value.exit_code == 3
    assert check(err.value)
    time.sleep(0.05)
    cancels = [m for m in peer.of_type("MISSION_ACK") if m.type == 15]
    assert len(cancels) == (0 if error is MissionRejected else 1)


def test_stalled_item_exchange_is_max_retry_exceeded(scripted_peer):
    def start(peer, msg):
        peer.mav.mission_request_int_send(255, 190, 0, 0)  # then never asks for item 1

    peer = scripted_peer(_serve(start))
    with connect(peer.url) as conn:
        t0 = time.monotonic()
        with pytest.raises(MaxRetryExceeded) as err:
            MissionClient(conn, timeout=0.1, retries=2).upload(_items(3))
        elapsed = time.monotonic() - t0
        bound = 3 * max(0.1, conn.round_trip.rto)  # (retries + 1) waits of the spec or the RTO
    assert bound <= elapsed < bound + LATE
    assert err.value.state == "SendingItems" and err.value.retries >= 2
    wanted = 1 + err.value.retries
    wait_until(lambda: len(peer.of_type("MISSION_ITEM_INT")) >= wanted, 2.0, "the resent items")
    assert {m.seq for m in peer.of_type("MISSION_ITEM_INT")} == {0}  # item 0, on every timeout


def test_items_must_be_numbered(link):
    with pytest.raises(ValueError, match="seq"):
        MissionClient(link).upload([MissionItem(3, 6, 16)])


def test_closed_link_is_a_link_error(plan_factory):
    conn = MavConnection("udpout:127.0.0.1:9")
    with pytest.raises(LinkError):
        MissionClient(conn).download()


def test_transient_failure_restarts_the_transfer(scripted_peer):
    def start(peer, msg):
        peer.counts = getattr(peer, "counts", 0) + 1
        peer.mav.mission_request_int_send(255, 190, 0, 0)

    def next_(peer, item):
        if peer.counts == 1:  # the vehicle gives up on the first transfer
            peer.mav.mission_ack_send(255, 190, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0)
        elif item.seq + 1 < 3:
            peer.mav.mission_request_int_send(255, 190, item.seq + 1, 0)
        else:
            peer.mav.mission_ack_send(255, 190, 0, 0)

    peer = scripted_peer(_serve(start))
    peer.next = next_
    with connect(peer.url) as conn:
        with pytest.raises(MissionRejected) as err:
            MissionClient(conn).upload(_items(3), verify=False)
        assert err.value.result == "MAV_MISSION_OPERATION_CANCELLED"
        peer.counts = 0
        result = MissionClient(conn, attempts=2).upload(_items(3), verify=False)
    assert result.upload.restarts == 1 and result.restarts == 1
    assert len(peer.of_type("MISSION_COUNT")) == 3


def test_an_echo_of_the_final_error_ack_does_not_reject_the_next_download(scripted_peer):
    """The race under load: the vehicle was slow to reject the last item, we sent it again, it
    rejected both copies; the second MISSION_ACK arrives once our download has started."""

    def script(peer, msg):
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            peer.copies = 0
            peer.mav.mission_request_int_send(255, 190, 0, 0)
        elif kind == "MISSION_ITEM_INT":
            peer.copies += 1
            if peer.copies == 2:  # answers the second copy, as if late for the first
                peer.mav.mission_ack_send(255, 190, mavlink.MAV_MISSION_ERROR, 0)
        elif kind == "MISSION_REQUEST_LIST" and not hasattr(peer, "listed"):
            peer.listed = True
            for _ in range(peer.copies - 1):  # the echoes: one per extra copy answered
                peer.mav.mission_ack_send(255, 190, mavlink.MAV_MISSION_ERROR, 0)
            peer.mav.mission_count_send(255, 190, 0, 0)
        elif kind == "MISSION_REQUEST_LIST":  # a real rejection, later
            peer.mav.mission_ack_send(255, 190, mavlink.MAV_MISSION_ERROR, 0)

    peer = scripted_peer(script)
    with connect(peer.url) as conn:
        client = MissionClient(conn, timeout=0.2, item_timeout=0.05)
        with pytest.raises(MissionRejected, match="MAV_MISSION_ERROR"):
            client.upload(_items(1), verify=False)
        assert len(peer.of_type("MISSION_ITEM_INT")) >= 2
        other = MissionClient(conn, timeout=0.2)  # the link expects the echoes, any client
        assert other.download().items == []  # an echo is taken as one, not as a rejection
        with pytest.raises(MissionRejected):  # only as many as there were extra copies
            client.download()


def test_an_early_accept_after_a_resent_last_item_is_still_missing_requests(scripted_peer):
    """No ACCEPTED is taken for an echo: the vehicle that accepts the next upload too early is
    caught, whatever the upload before it sent twice."""

    def script(peer, msg):
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            peer.count, peer.copies = msg.count, 0
            peer.mav.mission_request_int_send(255, 190, 0, 0)
        elif kind == "MISSION_ITEM_INT" and peer.count == 1:
            peer.copies += 1
            if peer.copies == 2:  # the first upload: answers the second copy of its one item
                peer.mav.mission_ack_send(255, 190, mavlink.MAV_MISSION_ACCEPTED, 0)
        elif kind == "MISSION_ITEM_INT" and not peer.copies:  # the second: accepts, once,
            peer.copies = 1  # after item 0 of 3
            peer.mav.mission_ack_send(255, 190, mavlink.MAV_MISSION_ACCEPTED, 0)

    peer = scripted_peer(script)
    with connect(peer.url) as conn:
        client = MissionClient(conn, timeout=0.2, item_timeout=0.05)
        assert client.upload(_items(1), verify=False).items == 1
        with pytest.raises(MissingRequests) as err:
            client.upload(_items(3), verify=False)
    assert err.value.missing == [1, 2]
