"""Test helpers: a pymavlink ground station on a real UDP socket, a lockstep bench, items.

A lockstep test builds a :class:`sitl.vehicle.Vehicle` that sends to the :class:`Gcs`
socket, and advances it with ``vehicle.step()`` while the GCS sends and reads real datagrams
on 127.0.0.1, so every exchange is deterministic and fast.
"""

from __future__ import annotations

import math
import socket
import time

from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.geo import GeoFrame
from sitl.mission_server import DO_COMMANDS, PAYLOAD_COMMANDS, Item
from sitl.vehicle import Vehicle


class Gcs:
    """A minimal MAVLink 2 ground station (sysid 255, compid 190) on one UDP socket."""

    def __init__(self, sysid: int = 255, compid: int = 190, signing_key: bytes | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.target: tuple[str, int] | None = None
        self.mav = mavlink.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
            self.mav.signing.allow_unsigned_callback = lambda mav, msg_id: False
        self.inbox: list = []

    def write(self, buf: bytes) -> None:
        assert self.target is not None
        self.sock.sendto(buf, self.target)

    def send(self, msg) -> None:
        self.mav.send(msg)

    def send_unsigned(self, msg) -> None:
        """Send ``msg`` without a signature even when signing is set up."""
        sign = self.mav.signing.sign_outgoing
        self.mav.signing.sign_outgoing = False
        try:
            self.mav.send(msg)
        finally:
            self.mav.signing.sign_outgoing = sign

    def poll(self) -> None:
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            for msg in self.mav.parse_buffer(data) or ():
                if msg.get_type() != "BAD_DATA":
                    self.inbox.append(msg)

    def take(self, kind: str) -> list:
        """Remove and return the received messages of type ``kind``."""
        self.poll()
        out = [m for m in self.inbox if m.get_type() == kind]
        self.inbox = [m for m in self.inbox if m.get_type() != kind]
        return out

    def clear(self) -> None:
        self.poll()
        self.inbox = []

    def close(self) -> None:
        self.sock.close()


class Bench:
    """A lockstep vehicle wired to a :class:`Gcs`."""

    def __init__(self, vehicle: Vehicle, gcs: Gcs):
        self.vehicle = vehicle
        self.gcs = gcs

    def steps(self, n: int = 1) -> None:
        for _ in range(n):
            self.vehicle.step()
        self.gcs.poll()

    def run(self, seconds: float) -> None:
        """Step through ``seconds`` of simulation, reading the GCS socket as it goes."""
        for i in range(round(seconds / self.vehicle.clock.dt)):
            self.vehicle.step()
            if i % 10 == 9:
                self.gcs.poll()
        self.gcs.poll()

    def expect(self, kind: str, max_steps: int = 200, where=None):
        """Step until the GCS has a ``kind`` message (matching ``where``); return it."""
        for _ in range(max_steps):
            self.gcs.poll()
            for i, msg in enumerate(self.gcs.inbox):
                if msg.get_type() == kind and (where is None or where(msg)):
                    return self.gcs.inbox.pop(i)
            self.vehicle.step()
        raise AssertionError(f"no {kind} within {max_steps} steps")

    def none(self, kind: str, steps: int, where=None) -> None:
        """Step ``steps`` times and assert no ``kind`` message (matching ``where``) arrived."""
        for _ in range(steps):
            self.vehicle.step()
        got = [m for m in self.gcs.take(kind) if where is None or where(m)]
        assert not got, f"unexpected {kind}: {got[0]}"

    def command(self, command: int, *params: float, confirmation: int = 0):
        """Send COMMAND_LONG and return its COMMAND_ACK result."""
        p = list(params) + [0.0] * (7 - len(params))
        self.gcs.send(mavlink.MAVLink_command_long_message(1, 1, command, confirmation, *p))
        ack = self.expect("COMMAND_ACK", where=lambda m: m.command == command)
        return ack.result

    def upload(self, items: list[Item], mission_type: int = 0) -> int:
        """Upload ``items`` over the wire; returns the MISSION_ACK type."""
        self.gcs.send(mavlink.MAVLink_mission_count_message(1, 1, len(items), mission_type))
        for _ in range(len(items)):
            req = self.expect("MISSION_REQUEST_INT")
            self.gcs.send(items[req.seq].to_msg((1, 1)))
        return self.expect("MISSION_ACK").type


#: Signing timestamps: 10 us units since 2015-01-01.
SIGNING_EPOCH = 1420070400
#: The largest signing timestamp but one (48 bits): a forged "future" packet.
FAR_FUTURE = 2**48 - 2


def signing_now(offset: float = 0.0) -> int:
    """The signing timestamp of now + ``offset`` seconds."""
    return int((time.time() + offset - SIGNING_EPOCH) * 1e5)


def forged(
    msg,
    key: bytes,
    timestamp: int,
    source: tuple[int, int] = (255, 190),
    link_id: int = 0,
) -> bytes:
    """``msg`` packed as a signed packet from ``source`` on ``link_id`` with ``timestamp``
    and ``key`` (a forger's key: wrong unless it is the real one)."""
    mav = mavlink.MAVLink(None, srcSystem=source[0], srcComponent=source[1])
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    return bytes(msg.pack(mav))


def item(
    seq: int,
    command: int = mavlink.MAV_CMD_NAV_WAYPOINT,
    xy: tuple[float, float] | None = None,
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, math.nan),
    z: float = 0.0,
    frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
) -> Item:
    """A mission item at domain point ``xy`` (None: lat/lon 0, i.e. "here"); commands
    without a location get MAV_FRAME_MISSION."""
    x = y = 0
    if xy is not None:
        lat, lon = GeoFrame().domain_to_geodetic(*xy)
        x, y = round(float(lat) * 1e7), round(float(lon) * 1e7)
    if command in DO_COMMANDS | PAYLOAD_COMMANDS:
        frame = mavlink.MAV_FRAME_MISSION
    return Item(seq, frame, command, int(seq == 0), 1, *params, x, y, z)
