"""The UDP link: addresses, signing, loss and latency injection."""

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl.link import Link, LinkConfigError, parse_signing_key, parse_url
from sitl.vehicle import SitlConfig, SitlError, Vehicle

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


def test_loss_drops_both_directions_at_the_configured_rate(bench_factory):
    b = bench_factory(loss=0.2, seed=11)
    for _ in range(10):
        for _ in range(50):
            b.gcs.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        b.run(2.0)
    s = b.vehicle.link.stats
    assert s.received == 500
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
