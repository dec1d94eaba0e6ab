"""The mission client against the built-in SITL: as a child process (``python -m sitl``)
for upload + download-compare, ArduPilot's home item, signing and 20 % packet loss; as a
vehicle thread (``sitl.launcher.start_vehicle``, same UDP link, milliseconds to start) for
every MockLink-style mission fault, each ending in its named error within the protocol's
time bounds with the vehicle keeping its previous mission."""

from __future__ import annotations

import socket
import time

import pytest

from dcs_gcs.link.connection import MavConnection, SigningMismatch, mavlink
from dcs_gcs.link.mission_client import (
    AckTimeout,
    ItemMismatch,
    MaxRetryExceeded,
    MissingRequests,
    MissionClient,
    MissionRejected,
)
from dcs_gcs.mission import plan_to_mission
from dcs_gcs.mission.items import MissionItem
from sitl.launcher import SitlProcess, start_vehicle
from sitl.vehicle import SitlConfig
from tests.sitl.helpers import FAR_FUTURE, forged, signing_now
from tests.timing import LATE

SPEEDUP = 10.0  # the vehicle thread's protocol timeouts run on its clock: 10x faster than spec
TIMEOUT, ITEM_TIMEOUT, RETRIES = 1.5 / SPEEDUP, 0.25 / SPEEDUP, 5
KEY = "a5" * 32


def listen(signing_key: str | None = None, port: int = 0) -> MavConnection:
    """A ground-station link listening on ``port`` (0: a free one the system picks)."""
    return MavConnection(f"udpin:127.0.0.1:{port}", signing_key=signing_key).open()


class Sitl:
    """A SITL child process sending to a ground-station link; ``connect()`` opens another
    link on the same port after the first was closed.

    Its mission protocol keeps the wall clock (the default): at 10x its re-request waits would
    be 10x shorter than the spec's, shorter than a busy machine's scheduling delays, and the
    upload would end in MaxRetryExceeded for want of CPU, not of a working protocol.
    """

    def __init__(self, *args: str, signing_key: str | None = None, gcs_key: str | None = None):
        self.first = listen(gcs_key)
        self.port = self.first.local_port
        argv = ["--connect", f"udpout:127.0.0.1:{self.port}", "--speedup", str(SPEEDUP)]
        argv += list(args)
        if signing_key:
            argv += ["--signing-key", signing_key]
        self.process = SitlProcess(argv).start()
        self.gcs_key = gcs_key

    def connect(self, timeout: float = 10.0) -> MavConnection:
        conn, self.first = self.first, None
        if conn is None:
            conn = listen(self.gcs_key, self.port)
        try:
            conn.wait_heartbeat(timeout)
        except BaseException:
            conn.close()
            raise
        return conn

    def stop(self) -> None:
        if self.first is not None:
            self.first.close()
        self.process.stop()


@pytest.fixture
def sitl():
    started: list[Sitl] = []

    def start(*args: str, **kwargs) -> Sitl:
        started.append(Sitl(*args, **kwargs))
        return started[-1]

    try:
        yield start
    finally:
        for s in started:
            s.stop()


@pytest.fixture
def vehicle_thread():
    """Start an in-process SITL vehicle with ``SitlConfig`` fields; returns a ground-station
    link to it that has heard its heartbeat (closed at the end)."""
    started = []

    def start(**config) -> MavConnection:
        conn = listen()
        started.append(conn)
        cfg = SitlConfig(
            connect=f"udpout:127.0.0.1:{conn.local_port}",
            speedup=SPEEDUP,
            link_clock="sim",
            **config,
        )
        started.append(start_vehicle(cfg))
        conn.wait_heartbeat(10.0)
        return conn

    try:
        yield start
    finally:
        for thing in reversed(started):  # vehicles first, then links
            if isinstance(thing, MavConnection):
                thing.close()
            else:
                thing.stop()


def client(conn, **kwargs) -> MissionClient:
    return MissionClient(
        conn, timeout=TIMEOUT, item_timeout=ITEM_TIMEOUT, retries=RETRIES, **kwargs
    )


def items(plan_factory, n: int, autopilot: str = "px4") -> list[MissionItem]:
    mission = plan_to_mission(plan_factory(autopilot=autopilot, spacing=3.0))
    return mission.items[:n]


def test_upload_and_download_compare(sitl, plan_factory):
    mission = plan_to_mission(plan_factory(spacing=3.0))
    vehicle = sitl()
    with vehicle.connect() as conn:
        result = client(conn).upload(mission.items)
        assert result.verified
        again = client(conn).download()
    assert len(again.items) == len(mission.items)
    for a, b in zip(mission.items, again.items, strict=True):
        assert (a.frame, a.command, a.x, a.y) == (b.frame, b.command, b.x, b.y)


def test_ardupilot_home_item_is_replaced_by_the_vehicle(sitl, plan_factory):
    mission = plan_to_mission(plan_factory(autopilot="ardupilot", spacing=10.0))
    vehicle = sitl("--autopilot", "ardupilot", "--start", "0.5", "0.4")
    with vehicle.connect() as conn:
        with pytest.raises(ItemMismatch) as err:
            client(conn).upload(mission.items)  # item 0 comes back as the vehicle's home
        assert (err.value.seq, err.value.field) == (0, "x")
        result = client(conn).upload(mission.items, home_item=True)
    assert result.verified
    home = result.verify.items[0]
    assert home.frame == mavlink.MAV_FRAME_GLOBAL and home.x != mission.items[0].x


def test_signing(sitl, plan_factory):
    few = items(plan_factory, 10)
    vehicle = sitl(signing_key=KEY, gcs_key=KEY)
    with vehicle.connect() as conn:
        assert conn.last_heartbeat.get_signed()
        assert client(conn).upload(few).verified
    vehicle.gcs_key = "5a" * 32  # a wrong key: the vehicle's signed messages are rejected
    with pytest.raises(SigningMismatch, match="signs with another key"):
        vehicle.connect(timeout=0.5)
    vehicle.gcs_key = None  # no key: we hear the vehicle, it ignores our unsigned messages
    with vehicle.connect() as conn, pytest.raises(AckTimeout, match="vehicle signs"):
        t0 = time.monotonic()
        client(conn).download()
    assert time.monotonic() - t0 < (RETRIES + 1) * TIMEOUT + SLACK  # the spec's bound


@pytest.mark.parametrize("ahead", [None, 100.0], ids=["2^48-2", "now+100s"])
def test_a_forged_packet_does_not_jam_signed_uploads(sitl, plan_factory, ahead):
    """The attack: a HEARTBEAT claiming our ids on link 0, signed with a wrong key and a
    future timestamp. The vehicle reports it and keeps taking our signed uploads."""
    few = items(plan_factory, 10)
    vehicle = sitl(signing_key=KEY, gcs_key=KEY)
    stamp = FAR_FUTURE if ahead is None else signing_now(ahead)
    packet = forged(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), bytes(32 * [7]), stamp)
    with vehicle.connect() as conn, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as forger:
        mc = client(conn)
        assert mc.upload(few).verified
        with conn.subscribe(["STATUSTEXT"]) as sub:
            forger.sendto(packet, ("127.0.0.1", vehicle.process.local_port))
            text = None
            deadline = time.monotonic() + 10.0
            while text is None and time.monotonic() < deadline:
                msg = sub.get(deadline - time.monotonic())
                if msg is not None and "wrongly signed" in msg.text:
                    text = msg.text
        assert text == "Rejected 0 unsigned, 1 wrongly signed msgs"
        result = mc.upload([it.with_seq(k) for k, it in enumerate(reversed(few))])
        assert result.verified
    vehicle.stop()
    assert any("bad-signature 1;" in line for line in vehicle.process.stderr_tail)


def _lossy_runs(sitl, plan_factory, runs: int) -> list:
    hundred = items(plan_factory, 100)
    vehicle = sitl("--loss", "0.2", "--seed", "7")
    results = []
    with vehicle.connect() as conn:
        mc = client(conn, attempts=5)
        for _ in range(runs):
            results.append(mc.upload(hundred))
    for r in results:
        assert r.verified and r.items == 100
    assert sum(r.retries for r in results) > 0  # loss is real, the client reports it
    return results


def test_upload_under_20_percent_loss(sitl, plan_factory):
    _lossy_runs(sitl, plan_factory, 2)


@pytest.mark.slow
def test_upload_under_20_percent_loss_10_of_10(sitl, plan_factory):
    results = _lossy_runs(sitl, plan_factory, 10)
    print(
        "retries per run:", [r.retries for r in results], "restarts:", [r.restarts for r in results]
    )


# ---------------------------------------------------------------- MockLink-style faults
A = 3  # items of the previous mission (a size the fault lets through, where one exists)
B = 6  # items of the new mission the fault breaks

# fault -> (error, state it fails in, time bound, previous mission size or None). A bound
# (WAITS, spec) is one wait's patience: retries + 1 times the spec's wait or the link's RTO.
WAITS = RETRIES + 1
WRITE_FAULTS = {
    "write-mission-count-no-response": (AckTimeout, "WaitRequest", (WAITS, TIMEOUT), 0),
    "write-request1-no-response": (MissionRejected, "SendingItems", WAITS * TIMEOUT, 1),
    "write-request0-incorrect-sequence": (MaxRetryExceeded, "SendingItems", TIMEOUT, 0),
    "write-request1-incorrect-sequence": (MaxRetryExceeded, "SendingItems", TIMEOUT, 1),
    "write-request0-error-ack": (MissionRejected, "WaitRequest", TIMEOUT, 0),
    "write-request1-error-ack": (MissionRejected, "SendingItems", TIMEOUT, 1),
    "write-final-ack-error-ack": (MissionRejected, "WaitFinalAck", TIMEOUT, 0),
    "write-final-ack-missing-requests": (MissingRequests, "SendingItems", TIMEOUT, A),
    "write-final-ack-no-response": (AckTimeout, "WaitFinalAck", (WAITS, TIMEOUT), 0),
}
READ_FAULTS = {
    "read-request-list-no-response": (AckTimeout, "WaitCount", (WAITS, TIMEOUT)),
    "read-request0-no-response": (MaxRetryExceeded, "Downloading", (WAITS, ITEM_TIMEOUT)),
    "read-request1-no-response": (MaxRetryExceeded, "Downloading", (WAITS, ITEM_TIMEOUT)),
    "read-request0-incorrect-sequence": (MaxRetryExceeded, "Downloading", (WAITS, ITEM_TIMEOUT)),
    "read-request1-incorrect-sequence": (MaxRetryExceeded, "Downloading", (WAITS, ITEM_TIMEOUT)),
    "read-request0-error-ack": (MissionRejected, "Downloading", TIMEOUT),
    "read-request1-error-ack": (MissionRejected, "Downloading", TIMEOUT),
}
SLACK = LATE  # seconds of scheduling slack on a loaded machine


def seconds(bound, conn: MavConnection) -> float:
    """A bound in seconds: a number as it is, (waits, spec) as the patience of the wait that
    failed (the link's RTO is the one it started with: the failed wait measured nothing)."""
    if isinstance(bound, tuple):
        waits, spec = bound
        return waits * max(spec, conn.round_trip.rto)
    return bound


@pytest.mark.parametrize("fault", sorted(WRITE_FAULTS))
def test_write_fault_named_error_and_previous_mission_kept(vehicle_thread, plan_factory, fault):
    error, state, bound, previous = WRITE_FAULTS[fault]
    mission = items(plan_factory, B)
    with vehicle_thread(mission_fault=fault) as conn:
        mc = client(conn)
        before = mission[:previous]
        # the set-up and the check around the fault may start again: the vehicle thread's
        # protocol runs at 10x, and a busy machine can outwait its patience
        if previous:
            client(conn, attempts=3).upload(before)  # a mission the fault does not touch
        t0 = time.monotonic()
        with pytest.raises(error) as err:
            mc.upload(mission, verify=False)
        elapsed = time.monotonic() - t0
        bound = seconds(bound, conn)
        kept = client(conn, attempts=3).download().items
    assert err.value.state == state
    assert elapsed < bound + SLACK
    if error is MissionRejected:
        expected = (
            "MAV_MISSION_OPERATION_CANCELLED" if "no-response" in fault else "MAV_MISSION_ERROR"
        )
        assert err.value.result == expected
    if fault == "write-final-ack-no-response":
        # the SITL (like QGC's MockLink) stores the plan and only withholds the ACK
        assert [i.x for i in kept] == [i.x for i in mission]
    else:
        assert [(i.seq, i.x, i.y) for i in kept] == [(i.seq, i.x, i.y) for i in before]


@pytest.mark.parametrize("fault", sorted(READ_FAULTS))
def test_read_fault_named_error_within_bounds(vehicle_thread, plan_factory, fault):
    error, state, bound = READ_FAULTS[fault]
    mission = items(plan_factory, B)
    with vehicle_thread(mission_fault=fault) as conn:
        mc = client(conn)
        mc.upload(mission, verify=False)
        t0 = time.monotonic()
        with pytest.raises(error) as err:
            mc.download()
        elapsed = time.monotonic() - t0
        timed = isinstance(bound, tuple)
        bound = seconds(bound, conn)
    assert err.value.state == state and elapsed < bound + SLACK
    assert elapsed >= (bound if timed else 0.0)


def test_a_lost_final_ack_is_settled_by_the_download(vehicle_thread, plan_factory):
    mission = items(plan_factory, B)
    with vehicle_thread(mission_fault="write-final-ack-no-response") as conn:
        result = client(conn).upload(mission)
    assert result.verified and not result.final_ack and result.to_dict()["final_ack"] is False
    assert [i.x for i in result.verify.items] == [i.x for i in mission]


def test_silence_is_reported_once_not_after_every_attempt(vehicle_thread, plan_factory):
    """A vehicle that never answers MISSION_COUNT is reported within one wait's bound even
    with restarts allowed (a restart cannot help a vehicle that does not answer)."""
    conn = vehicle_thread(mission_fault="write-mission-count-no-response")
    with conn:
        t0 = time.monotonic()
        with pytest.raises(AckTimeout) as err:
            client(conn, attempts=3).upload(items(plan_factory, B))
        elapsed = time.monotonic() - t0
        bound = seconds((WAITS, TIMEOUT), conn)
    assert err.value.state == "WaitRequest" and bound <= elapsed < bound + SLACK


@pytest.mark.parametrize(
    "fault, operation",
    [
        ("write-mission-count-first-response", "upload"),
        ("read-request-list-first-response", "download"),
        ("read-request1-first-response", "download"),
    ],
)
def test_first_response_faults_are_retried(vehicle_thread, plan_factory, fault, operation):
    mission = items(plan_factory, B)
    with vehicle_thread(mission_fault=fault) as conn:
        mc = client(conn)
        result = mc.upload(mission)
    transfer = result.upload if operation == "upload" else result.verify
    assert result.verified and transfer.retries == 1


def test_error_ack_result_is_named(vehicle_thread, plan_factory):
    conn = vehicle_thread(mission_fault="write-request0-error-ack", mission_fault_result=4)
    with conn, pytest.raises(MissionRejected) as err:
        client(conn).upload(items(plan_factory, B))
    assert err.value.result == "MAV_MISSION_NO_SPACE"
    assert "MAV_MISSION_NO_SPACE" in str(err.value)


def test_mission_fence_and_rally_are_kept_apart(vehicle_thread, plan_factory):
    mission = items(plan_factory, B)
    vertex = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    corners = [(212840000, -157850000), (212840000, -157830000), (212860000, -157830000)]
    fence = [
        MissionItem(k, mavlink.MAV_FRAME_GLOBAL_INT, vertex, param1=3, x=x, y=y, mission_type=1)
        for k, (x, y) in enumerate(corners)
    ]
    rally = [
        MissionItem(0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_RALLY_POINT,
                    x=212851000, y=-157839000, z=10.0, mission_type=2)
    ]  # fmt: skip
    with vehicle_thread() as conn:
        mc = client(conn)
        mc.upload(mission)
        assert mc.upload(fence, mission_type=mavlink.MAV_MISSION_TYPE_FENCE).verified
        assert mc.upload(rally, mission_type=mavlink.MAV_MISSION_TYPE_RALLY).verified
        mc.clear(mission_type=mavlink.MAV_MISSION_TYPE_FENCE)
        kept = mc.download().items
        assert mc.download(mission_type=mavlink.MAV_MISSION_TYPE_FENCE).items == []
        got_rally = mc.download(mission_type=mavlink.MAV_MISSION_TYPE_RALLY).items
    assert [(i.x, i.y) for i in kept] == [(i.x, i.y) for i in mission]
    assert [(i.x, i.y, i.mission_type) for i in got_rally] == [(212851000, -157839000, 2)]
