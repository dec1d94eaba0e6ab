"""The UDP link: addresses, signing, loss and latency injection."""

import dataclasses
import select
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl.link import Link, LinkConfigError, parse_signing_key, parse_url
from sitl.vehicle import SitlConfig, SitlError, Vehicle
from tests.sitl.helpers import FAR_FUTURE, Gcs, forged, item, signing_now

M = mavlink
KEY = bytes(range(32))


def test_parse_url():
    assert parse_url("udpout:127.0.0.1:14540") == ("udpout", "127.0.0.1", 14540)
    assert parse_url("udpin://0.0.0.0:0") == ("udpin", "0.0.0.0", 0)
    for bad in ("tcp:1.2.3.4:5", "udpout:127.0.0.1", "udpout:127.0.0.1:x", "udpout:h:0"):
        with pytest.raises(LinkConfigError):
            parse_url(bad)
    assert parse_signing_key(KEY.hex()) == KEY
    with pytest.raises(LinkConfigError, match="32 bytes"):
        parse_signing_key("abcd")
    with pytest.raises(LinkConfigError, match="hexadecimal"):
        parse_signing_key("zz" * 32)


def test_bad_configuration_is_a_sitl_error():
    with pytest.raises(SitlError, match="udpout"):
        Vehicle(SitlConfig(connect="serial:/dev/ttyS0"))
    with pytest.raises(SitlError, match="loss"):
        Vehicle(SitlConfig(loss=1.5))
    with pytest.raises(SitlError, match="outside the flow domain"):
        Vehicle(SitlConfig(start=(5.0, 0.5)))
    with pytest.raises(SitlError, match="sysid"):
        Vehicle(SitlConfig(sysid=0))


def test_udpin_answers_the_peer_it_heard(bench_factory):
    b = bench_factory()
    listen = Link("udpin:127.0.0.1:0", 3, 1)
    try:
        port = listen.local_address[1]
        assert port > 0
        b.gcs.target = ("127.0.0.1", port)
        b.gcs.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        msgs = listen.receive(0.0)
        assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
        listen.send(M.MAVLink_heartbeat_message(11, 12, 0, 0, 0, 3), 0.0)
        b.gcs.poll()
        assert any(m.get_srcSystem() == 3 for m in b.gcs.take("HEARTBEAT"))
    finally:
        listen.close()


def test_signing_rejects_and_counts_unsigned_commands(bench_factory):
    b = bench_factory(signing_key=KEY, gcs_key=KEY)
    v = b.vehicle
    arm = M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    b.gcs.send_unsigned(arm)
    b.none("COMMAND_ACK", 5)
    assert not v.armed and v.link.stats.rejected_unsigned == 1
    b.gcs.send(arm)  # signed with the right key
    assert b.expect("COMMAND_ACK").result == M.MAV_RESULT_ACCEPTED
    assert v.armed
    assert b.gcs.mav.signing.goodsig_count > 0  # the vehicle signs what it sends
    wrong = bench_factory(signing_key=KEY, gcs_key=bytes(32 * [7]))
    wrong.gcs.send(arm)
    wrong.none("COMMAND_ACK", 5)
    assert wrong.vehicle.link.stats.rejected_bad_signature == 1
    assert not wrong.vehicle.armed


WRONG_KEY = bytes(32 * [7])
INBOUND = ("received", "dropped_in", "parse_errors", "rejected_unsigned")


@pytest.mark.parametrize("ahead", [None, 100.0], ids=["2^48-2", "now+100s"])
def test_a_forged_future_timestamp_changes_nothing(bench_factory, ahead):
    """A HEARTBEAT claiming the GCS's ids on link 0, signed with a wrong key and stamped in
    the future, is counted and reported and leaves the GCS's stream as it was."""
    b = bench_factory(signing_key=KEY, gcs_key=KEY)
    v = b.vehicle
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED  # a stream
    streams = dict(v.link.mav.signing.stream_timestamps)
    before = dataclasses.asdict(v.link.stats)
    stamp = FAR_FUTURE if ahead is None else signing_now(ahead)
    b.gcs.write(forged(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), WRONG_KEY, stamp))
    text = b.expect("STATUSTEXT", where=lambda m: "wrongly signed" in m.text)
    assert text.text == "Rejected 0 unsigned, 1 wrongly signed msgs"
    after = dataclasses.asdict(v.link.stats)
    assert after["rejected_bad_signature"] == before["rejected_bad_signature"] + 1
    assert {k: after[k] for k in INBOUND} == {k: before[k] for k in INBOUND}
    assert v.link.mav.signing.stream_timestamps == streams
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_ACCEPTED
    assert b.upload([item(0, xy=(0.2, 0.2)), item(1, xy=(0.3, 0.2))]) == M.MAV_MISSION_ACCEPTED


def test_udpin_answers_no_forger():
    """A listening link adds a peer only for a packet that passes the signature check."""
    listen = Link("udpin:127.0.0.1:0", 1, 1, signing_key=KEY)
    gcs = Gcs(signing_key=KEY)
    forger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        forger.bind(("127.0.0.1", 0))
        forger.setblocking(False)
        hb = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
        forger.sendto(forged(hb, WRONG_KEY, FAR_FUTURE), listen.local_address)
        gcs.target = listen.local_address
        gcs.send(hb)
        got = []
        deadline = time.monotonic() + 5.0
        while not got and time.monotonic() < deadline:  # both are on the loopback already
            got = listen.receive(0.0)
        assert [m.get_srcSystem() for m in got] == [255]
        assert listen.stats.rejected_bad_signature == 1
        listen.send(M.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3), 0.0)
        deadline = time.monotonic() + 5.0
        heard = []
        while not heard and time.monotonic() < deadline:
            select.select([gcs.sock], [], [], 0.1)
            heard = gcs.take("HEARTBEAT")
        assert heard  # the signed peer is answered, the forger is not:
        with pytest.raises(BlockingIOError):
            forger.recvfrom(65535)
    finally:
        forger.close()
        gcs.close()
        listen.close()


def test_loss_drops_both_directions_at_the_configured_rate(bench_factory):
    b = bench_factory(loss=0.2, seed=11)
    for _ in range(10):
        for _ in range(50):
            b.gcs.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        b.run(2.0)
    s = b.vehicle.link.stats
    assert s.received + s.dropped_in == 500  # every datagram delivered or lost
    assert s.dropped_in == pytest.approx(100, abs=30)
    sent_total = s.sent + s.dropped_out
    assert s.dropped_out / sent_total == pytest.approx(0.2, abs=0.03)


def test_latency_delays_packets_in_simulation_time(bench_factory):
    b = bench_factory(latency_ms=200.0)
    v = b.vehicle
    b.gcs.clear()
    b.gcs.send(M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    b.steps(round(0.19 / v.clock.dt))
    assert not v.armed  # not delivered yet
    b.steps(round(0.02 / v.clock.dt))
    assert v.armed
    b.steps(round(0.15 / v.clock.dt))
    assert b.gcs.take("COMMAND_ACK") == []  # the ACK is on its way back
    ack = b.expect("COMMAND_ACK", max_steps=5)
    assert ack.result == M.MAV_RESULT_ACCEPTED
