"""Connection URLs, targets, signing keys, heartbeats and signing on real UDP sockets."""

from __future__ import annotations

import os
import select
import socket
import subprocess
import sys
import time

import pytest

from dcs_gcs.link.connection import (
    ConnectionFailed,
    ConnectionUrl,
    ConnectionUrlError,
    MavConnection,
    NoHeartbeat,
    SigningKeyError,
    SigningMismatch,
    connect,
    mavlink,
    parse_signing_key,
    parse_target,
)
from tests.sitl.helpers import FAR_FUTURE, Gcs, forged, signing_now
from tests.timing import LATE

KEY = bytes(range(32))


@pytest.mark.parametrize(
    "url, kind, host, port, pymav, mavsdk",
    [
        (
            "udpin:0.0.0.0:14550",
            "udpin",
            "0.0.0.0",
            14550,
            "udpin:0.0.0.0:14550",
            "udpin://0.0.0.0:14550",
        ),
        (
            "udpout:127.0.0.1:14540",
            "udpout",
            "127.0.0.1",
            14540,
            "udpout:127.0.0.1:14540",
            "udpout://127.0.0.1:14540",
        ),
        (
            "tcp:10.0.0.2:5760",
            "tcp",
            "10.0.0.2",
            5760,
            "tcp:10.0.0.2:5760",
            "tcpout://10.0.0.2:5760",
        ),
        (
            "tcpin:0.0.0.0:5760",
            "tcpin",
            "0.0.0.0",
            5760,
            "tcpin:0.0.0.0:5760",
            "tcpin://0.0.0.0:5760",
        ),
        (
            "udpin://127.0.0.1:14540",
            "udpin",
            "127.0.0.1",
            14540,
            "udpin:127.0.0.1:14540",
            "udpin://127.0.0.1:14540",
        ),
        (
            "udpin://:14540",
            "udpin",
            "0.0.0.0",
            14540,
            "udpin:0.0.0.0:14540",
            "udpin://0.0.0.0:14540",
        ),
        (
            "udpout://192.168.1.5:14550",
            "udpout",
            "192.168.1.5",
            14550,
            "udpout:192.168.1.5:14550",
            "udpout://192.168.1.5:14550",
        ),
        (
            "tcp://127.0.0.1:5760",
            "tcp",
            "127.0.0.1",
            5760,
            "tcp:127.0.0.1:5760",
            "tcpout://127.0.0.1:5760",
        ),
        (
            "tcpout://127.0.0.1:5760",
            "tcp",
            "127.0.0.1",
            5760,
            "tcp:127.0.0.1:5760",
            "tcpout://127.0.0.1:5760",
        ),
        ("udp://:14540", "udpin", "0.0.0.0", 14540, "udpin:0.0.0.0:14540", "udpin://0.0.0.0:14540"),
    ],
)
def test_socket_urls_convert_both_ways(url, kind, host, port, pymav, mavsdk):
    parsed = ConnectionUrl.parse(url)
    assert (parsed.kind, parsed.host, parsed.port) == (kind, host, port)
    assert parsed.pymavlink() == pymav and parsed.mavsdk() == mavsdk
    assert ConnectionUrl.parse(parsed.mavsdk()) == parsed == ConnectionUrl.parse(parsed.pymavlink())


@pytest.mark.parametrize(
    "url, baud, device, rate",
    [
        ("/dev/ttyUSB0", None, "/dev/ttyUSB0", 57600),
        ("/dev/ttyUSB0", 921600, "/dev/ttyUSB0", 921600),
        ("/dev/ttyACM0:115200", 57600, "/dev/ttyACM0", 115200),
        ("/dev/ttyACM0,115200", None, "/dev/ttyACM0", 115200),
        ("serial:///dev/ttyS1:57600", None, "/dev/ttyS1", 57600),
    ],
)
def test_serial_urls(url, baud, device, rate):
    parsed = ConnectionUrl.parse(url, baud)
    assert (parsed.kind, parsed.host, parsed.baud) == ("serial", device, rate)
    assert parsed.pymavlink() == device
    assert parsed.mavsdk() == f"serial://{device}:{rate}"
    assert ConnectionUrl.parse(parsed.mavsdk()) == parsed


@pytest.mark.parametrize(
    "url",
    [
        "",
        "udp",
        "udpout::14550",
        "udpout:1.2.3.4:0",
        "udpin:1.2.3.4:70000",
        "http://x:1",
        "tcp://:5760",
    ],
)
def test_bad_urls_are_one_line_link_errors(url):
    with pytest.raises(ConnectionUrlError) as err:
        ConnectionUrl.parse(url)
    assert err.value.exit_code == 3 and "\n" not in str(err.value)


def test_listening_on_port_0_picks_a_free_port():
    with MavConnection("udpin:127.0.0.1:0") as a, MavConnection("udpin:127.0.0.1:0") as b:
        assert a.local_port > 0 and b.local_port > 0 and a.local_port != b.local_port


def test_targets_and_keys():
    assert parse_target("1") == (1, 1) and parse_target("2:191") == (2, 191)
    for bad in ("", "x", "0:1", "1:300", "1:2:3"):
        with pytest.raises(ConnectionUrlError):
            parse_target(bad)
    assert parse_signing_key(KEY.hex()) == KEY == parse_signing_key("0x" + KEY.hex().upper())
    for bad in ("abc", "zz" * 32, KEY.hex()[:-2]):
        with pytest.raises(SigningKeyError):
            parse_signing_key(bad)


def test_gcs_sends_mavlink2_heartbeats_as_system_255_mission_planner():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as listener:
        listener.bind(("127.0.0.1", 0))
        listener.settimeout(2.0)
        port = listener.getsockname()[1]
        with MavConnection(f"udpout:127.0.0.1:{port}", heartbeat_interval=0.2):
            data = listener.recv(280)
            t0 = time.monotonic()
            listener.recv(280)
            gap = time.monotonic() - t0
    assert data[0] == 0xFD  # MAVLink 2 marker
    msg = mavlink.MAVLink(None).decode(bytearray(data))
    assert msg.get_type() == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_GCS
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (255, 190)
    assert 0.1 < gap < 0.5


def test_waits_for_the_target_vehicle(scripted_peer):
    peer = scripted_peer(system=2, component=1)
    with connect(peer.url, target=(2, 1), timeout=5.0) as conn:
        assert conn.last_heartbeat.autopilot == mavlink.MAV_AUTOPILOT_PX4
        assert conn.heartbeat_age() < 1.0
    t0 = time.monotonic()
    with pytest.raises(NoHeartbeat, match="system 1 component 1"):
        connect(peer.url, timeout=0.4)  # nobody answers as 1:1
    assert 0.4 <= time.monotonic() - t0 < 0.4 + LATE


def test_open_failures_are_connection_failed():
    with pytest.raises(ConnectionFailed, match="/dev/ttyDCS_NO_SUCH"):
        MavConnection("/dev/ttyDCS_NO_SUCH").open()
    with pytest.raises(ConnectionFailed):
        MavConnection("udpin:203.0.113.77:14550").open()  # not a local address


def test_signing_matching_key_talks_wrong_key_is_rejected(scripted_peer):
    peer = scripted_peer(signing_key=KEY)
    with connect(peer.url, signing_key=KEY.hex(), timeout=5.0) as conn:
        assert conn.last_heartbeat.get_signed()
        time.sleep(0.1)
        ours = [m for m in peer.received if m.get_srcSystem() == 255]
        assert ours and all(m.get_signed() for m in ours)
    wrong = MavConnection(peer.url, signing_key=bytes(32)).open()
    try:
        with pytest.raises(NoHeartbeat):
            wrong.wait_heartbeat(0.6)
        assert wrong.rejected > 0
    finally:
        wrong.close()


def test_import_sets_no_dialect_and_links_speak_mavlink_2(tmp_path):
    """Importing the link touches neither pymavlink's process-wide dialect nor the
    environment, the telemetry log imports on its own (no cycle), and a link opened while
    pymavlink is set to MAVLink 1 still speaks MAVLink 2."""
    code = (
        "import os, sys\n"
        "from pymavlink import mavutil\n"
        "before = mavutil.mavlink\n"
        "import dcs_gcs.link.tlog\n"
        "assert 'dcs_gcs.link.connection' not in sys.modules\n"
        "from dcs_gcs.link.connection import MavConnection\n"
        "import dcs_gcs.link.mission_client, dcs_gcs.link.mavsdk_backend\n"
        "assert mavutil.mavlink is before and 'MAVLINK20' not in os.environ\n"
        "assert before.WIRE_PROTOCOL_VERSION == '1.0'\n"
        "with MavConnection('udpin:127.0.0.1:0') as conn:\n"
        "    assert conn.mav.heartbeat_encode(6, 8, 0, 0, 4).pack(conn.mav)[0] == 0xFD\n"
        "assert mavutil.mavlink is before and 'MAVLINK20' not in os.environ\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MAVLINK20", "MAVLINK_DIALECT")}
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr


WRONG_KEY = bytes(32 * [7])


@pytest.mark.parametrize("ahead", [None, 100.0], ids=["2^48-2", "now+100s"])
def test_a_forged_packet_changes_nothing_on_our_side(ahead):
    """A packet claiming the vehicle's ids, wrongly signed with a future timestamp, is
    counted and changes nothing: the vehicle's next signed heartbeats still get through,
    and a listening link does not start answering the forger."""
    vehicle = Gcs(sysid=1, compid=1, signing_key=KEY)  # a signing peer on its own socket
    forger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    forger.bind(("127.0.0.1", 0))
    forger.setblocking(False)
    try:
        with MavConnection("udpin:127.0.0.1:0", signing_key=KEY, heartbeat_interval=0.05) as conn:
            vehicle.target = ("127.0.0.1", conn.local_port)
            hb = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)
            vehicle.send(hb)
            conn.wait_heartbeat(5.0)
            stamp = FAR_FUTURE if ahead is None else signing_now(ahead)
            forger.sendto(forged(hb, WRONG_KEY, stamp, source=(1, 1)), vehicle.target)
            with conn.subscribe(["HEARTBEAT"]) as sub:
                deadline = time.monotonic() + 5.0
                while conn.rejected == 0 and time.monotonic() < deadline:
                    time.sleep(0.01)
                vehicle.send(hb)  # later than the forged one, signed with the real key
                assert sub.get(5.0) is not None
            assert (conn.rejected, conn.rejected_bad_signature) == (1, 1)
            assert conn.signing_problem() is None  # the vehicle itself gets through
            deadline = time.monotonic() + 5.0
            heard = []
            while len(heard) < 3 and time.monotonic() < deadline:  # our own heartbeats
                select.select([vehicle.sock], [], [], 0.1)
                heard += vehicle.take("HEARTBEAT")
            assert len(heard) >= 3
        with pytest.raises(BlockingIOError):
            forger.recvfrom(65535)
    finally:
        forger.close()
        vehicle.close()


def test_signing_failures_are_named(scripted_peer):
    signing = scripted_peer(signing_key=KEY)
    with pytest.raises(SigningMismatch, match="signs with another key"):
        connect(signing.url, signing_key=bytes(32), timeout=0.6)
    plain = scripted_peer()
    with pytest.raises(SigningMismatch, match="unsigned messages from the vehicle"):
        connect(plain.url, signing_key=KEY, timeout=0.6)
    with connect(signing.url, timeout=5.0) as conn:  # we hear it, it may not hear us
        assert "the vehicle signs its messages and this link does not" in conn.signing_problem()
