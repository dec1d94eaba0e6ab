"""The lossy relay: it drops what it is told to, never delivers early, and forwards both
ways between one ground station and one vehicle."""

from __future__ import annotations

import select
import socket
import time

import pytest

from sitl.relay import LossyRelay


def _socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock


def _receive(sock: socket.socket, count: int, timeout: float) -> list:
    """Up to ``count`` datagrams within ``timeout`` s: (data, sender, arrival time)."""
    got = []
    deadline = time.monotonic() + timeout
    while len(got) < count and (left := deadline - time.monotonic()) > 0:
        if select.select([sock], [], [], left)[0]:
            data, sender = sock.recvfrom(65535)
            got.append((data, sender, time.monotonic()))
    return got


def test_both_ways_never_early():
    with (
        _socket() as vehicle,
        _socket() as gcs,
        LossyRelay(vehicle.getsockname(), latency=0.1) as relay,
    ):
        sent = time.monotonic()
        gcs.sendto(b"up", ("127.0.0.1", relay.port))
        [(data, relay_side, arrived)] = _receive(vehicle, 1, 5.0)
        assert data == b"up" and arrived - sent >= 0.1
        vehicle.sendto(b"down", relay_side)  # the vehicle answers where it heard from
        [(data, sender, _)] = _receive(gcs, 1, 5.0)
        assert data == b"down" and sender == ("127.0.0.1", relay.port)


def test_loss_drops_about_the_given_share():
    relay_args = {"loss": 0.3, "seed": 5}
    with (
        _socket() as vehicle,
        _socket() as gcs,
        LossyRelay(vehicle.getsockname(), **relay_args) as relay,
    ):
        got = []
        for batch in range(10):  # in batches: 400 at once would overflow the socket buffers
            for k in range(40):
                gcs.sendto(b"%d" % (40 * batch + k), ("127.0.0.1", relay.port))
            deadline = time.monotonic() + 5.0
            while relay.dropped + len(got) < 40 * (batch + 1) and time.monotonic() < deadline:
                got += _receive(vehicle, 1, 0.1)
    assert relay.dropped + len(got) == 400
    assert len(got) == pytest.approx(280, abs=40)


def test_bad_settings():
    with pytest.raises(ValueError, match="loss"):
        LossyRelay(("127.0.0.1", 9), loss=1.0)
    with pytest.raises(ValueError, match="latency"):
        LossyRelay(("127.0.0.1", 9), latency=-1.0)
