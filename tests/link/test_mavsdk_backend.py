"""The MAVSDK path against the built-in SITL: upload + download-compare (MAVSDK's own link
and a shared, recorded pymavlink link), ArduPilot's home item, the named errors of the
vehicle's mission faults, and what MAVSDK 4 cannot do (signing, other components)."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from dcs_gcs.link.connection import MavConnection, NoHeartbeat, connect, mavlink
from dcs_gcs.link.mavsdk_backend import MavsdkLink, MavsdkUnsupported, from_mavsdk, to_mavsdk
from dcs_gcs.link.mission_client import (
    AckTimeout,
    ItemMismatch,
    MissingRequests,
    MissionClient,
    MissionRejected,
)
from dcs_gcs.link.tlog import read_tlog
from dcs_gcs.mission import plan_to_mission
from dcs_gcs.mission.items import COMPARED_FIELDS, MissionItem, first_difference
from sitl.launcher import SitlProcess, start_vehicle
from sitl.vehicle import SitlConfig
from tests.timing import LATE

SPEEDUP = 10.0


@pytest.fixture
def sitl():
    """Start ``dcs-sitl`` children listening on a port they pick; yields the GCS URLs."""
    started: list[SitlProcess] = []

    def start(*args: str) -> str:
        proc = SitlProcess(["--connect", "udpin:127.0.0.1:0", "--speedup", str(SPEEDUP), *args])
        started.append(proc.start())
        return proc.gcs_url

    try:
        yield start
    finally:
        for proc in started:
            proc.stop()


@pytest.fixture
def faulty_vehicle():
    """An in-process SITL with a mission fault; yields its GCS URL."""
    vehicles = []

    def start(fault: str) -> str:
        cfg = SitlConfig(connect="udpin:127.0.0.1:0", speedup=SPEEDUP, mission_fault=fault)
        vehicles.append(start_vehicle(cfg))
        return f"udpout:127.0.0.1:{vehicles[-1].local_address[1]}"

    try:
        yield start
    finally:
        for v in vehicles:
            v.stop()


def test_items_convert_both_ways(plan_factory):
    mission = plan_to_mission(plan_factory(spacing=20.0))
    local = MissionItem(
        0, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_CMD_NAV_WAYPOINT, x=1.25, y=-3.5
    )
    for item in [*mission.items, local]:
        raw = to_mavsdk(item)
        back = from_mavsdk(raw)
        assert first_difference(item, back, COMPARED_FIELDS) is None
    assert to_mavsdk(local).x == 12500  # local metres * 1e4 on the wire, as MISSION_ITEM_INT


def test_upload_and_download_compare_native(sitl, plan_factory):
    mission = plan_to_mission(plan_factory(spacing=3.0))
    url = sitl()
    with MavsdkLink(url, timeout=10.0) as link:
        seen = []
        result = link.upload(mission.items, progress=lambda d, t, label: seen.append((d, t)))
        again = link.download()
    assert result.verified and result.items == len(mission.items) > 100
    assert seen[-1] == (len(mission.items), len(mission.items))
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    # an independent reader (the pymavlink client) finds the same items on the vehicle
    with connect(url, timeout=10.0) as conn:
        held = MissionClient(conn).download().items
    for sent, a, b in zip(mission.items, again.items, held, strict=True):
        assert first_difference(sent, a) is None and first_difference(sent, b) is None


def test_shared_link_records_mavsdk_traffic(sitl, plan_factory, tmp_path):
    mission = plan_to_mission(plan_factory(spacing=10.0))
    url = sitl()
    log = tmp_path / "up.tlog"
    conn = MavConnection(url, tlog=log, heartbeat_interval=0.0)  # only MAVSDK talks
    with conn.open(), MavsdkLink(conn=conn, timeout=10.0) as link:
        result = link.upload(mission.items)
    assert result.verified
    records = [m for _, m in read_tlog(log)]
    sent = [m for m in records if m.get_type() == "MISSION_ITEM_INT" and m.get_srcSystem() != 1]
    requests = [m for m in records if m.get_type() == "MISSION_REQUEST_INT"]
    assert {m.get_srcSystem() for m in sent} == {245}  # MAVSDK's ground-station id
    assert sorted({m.seq for m in sent}) == list(range(len(mission.items)))
    assert {m.seq for m in requests} >= set(range(len(mission.items)))
    vehicle_items = [
        m for m in records if m.get_type() == "MISSION_ITEM_INT" and m.get_srcSystem() == 1
    ]
    assert len({m.seq for m in vehicle_items}) == len(mission.items)  # the download check


def test_ardupilot_home_item(sitl, plan_factory):
    mission = plan_to_mission(plan_factory(autopilot="ardupilot", spacing=10.0))
    url = sitl("--autopilot", "ardupilot", "--start", "0.5", "0.4")
    with MavsdkLink(url, timeout=10.0) as link:
        with pytest.raises(ItemMismatch) as err:
            link.upload(mission.items)  # item 0 comes back as the vehicle's home
        assert (err.value.seq, err.value.field) == (0, "x")
        result = link.upload(mission.items, home_item=True)
    assert result.verified
    home = result.verify.items[0]
    assert home.frame == mavlink.MAV_FRAME_GLOBAL and home.x != mission.items[0].x


@pytest.mark.parametrize(
    ("fault", "error", "result"),
    [
        ("write-request0-error-ack", MissionRejected, "MAV_MISSION_ERROR"),
        ("write-final-ack-error-ack", MissionRejected, "MAV_MISSION_ERROR"),
        ("write-final-ack-missing-requests", MissingRequests, None),
        ("write-request1-incorrect-sequence", MissionRejected, "MAV_MISSION_OPERATION_CANCELLED"),
    ],
)
def test_vehicle_faults_end_in_named_errors(faulty_vehicle, plan_factory, fault, error, result):
    items = plan_to_mission(plan_factory(spacing=20.0)).items
    url = faulty_vehicle(fault)
    with connect(url, timeout=10.0) as conn, MavsdkLink(conn=conn, timeout=10.0) as link:
        t0 = time.monotonic()
        with pytest.raises(error) as err:
            link.upload(items)
        assert time.monotonic() - t0 < 1.0 + LATE  # answered at once, not a timeout
    if result is not None:
        assert err.value.result == result
    if error is MissingRequests:
        assert err.value.missing[0] == 3


def test_silent_vehicle_is_an_ack_timeout(faulty_vehicle, plan_factory):
    """Within the spec's bound (6 x 1.5 s), once: a restart cannot help a silent vehicle."""
    items = plan_to_mission(plan_factory(spacing=20.0)).items
    with MavsdkLink(faulty_vehicle("write-mission-count-no-response"), timeout=10.0) as link:
        t0 = time.monotonic()
        with pytest.raises(AckTimeout, match="TIMEOUT"):
            link.upload(items, attempts=3)
        assert time.monotonic() - t0 < 9.0 + LATE


def test_what_mavsdk_cannot_do():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:  # nobody answers here
        silent.bind(("127.0.0.1", 0))
        url = f"udpout:127.0.0.1:{silent.getsockname()[1]}"
        with pytest.raises(MavsdkUnsupported, match="signing"):
            MavsdkLink(url, signing_key="ab" * 32)
        with pytest.raises(MavsdkUnsupported, match="component 1"):
            MavsdkLink(url, target=(1, 2))
        t0 = time.monotonic()
        with pytest.raises(NoHeartbeat, match="no autopilot"):
            MavsdkLink(url, timeout=0.3)
        assert time.monotonic() - t0 < 0.3 + LATE


def test_mission_progress_and_arming(sitl, plan_factory):
    short = np.array([[0.1, 0.1], [0.3, 0.3], [0.5, 0.25]])
    mission = plan_to_mission(plan_factory(spacing=10.0, points=short))
    url = sitl()
    with MavsdkLink(url, timeout=10.0) as link:
        link.upload(mission.items)
        link.arm()
        link.start_mission()
        deadline = time.monotonic() + 20.0
        seen = []
        while not link.mission_finished() and time.monotonic() < deadline:
            seen.append(link.mission_progress())
            time.sleep(0.05)
        assert link.mission_finished()
        current = [p[0] for p in seen if p is not None]
        assert current == sorted(current) and current[-1] >= len(mission.items) - 2
        link.hold()


def test_lost_final_ack_and_failed_check(faulty_vehicle, plan_factory):
    """MAVSDK times out waiting for a final ACK that never comes: the download shows the
    vehicle holds the mission. A vehicle that cannot serve the check: accepted, unverified."""
    items = plan_to_mission(plan_factory(spacing=20.0)).items
    with MavsdkLink(faulty_vehicle("write-final-ack-no-response"), timeout=10.0) as link:
        result = link.upload(items, attempts=3)
    assert result.verified and not result.final_ack
    assert [i.x for i in result.verify.items] == [i.x for i in items]
    with MavsdkLink(faulty_vehicle("read-request0-no-response"), timeout=10.0) as link:
        result = link.upload(items, attempts=3)
    assert not result.verified and "TIMEOUT" in result.verify_error
    assert result.to_dict()["verify_error"] == result.verify_error
