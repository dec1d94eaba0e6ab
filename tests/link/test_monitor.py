"""LinkMonitor: mode, armed state, position, message rate and loss from sequence numbers."""

from __future__ import annotations

import io
import os

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.geo import GeoFrame
from dcs_gcs.link.monitor import LinkMonitor

M = mavlink


class _Vehicle:
    """Encodes real MAVLink 2 packets as component (1, comp) and decodes them again."""

    def __init__(self, comp: int = 1):
        self.enc = M.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=comp)
        self.dec = M.MAVLink(io.BytesIO())

    def packet(self, msg):
        self.enc.send(msg)  # packs with the next sequence number
        data = self.enc.file.getvalue()
        self.enc.file.seek(0)
        self.enc.file.truncate()
        return self.dec.parse_buffer(data)[0]

    def drop(self, n: int) -> None:
        self.enc.seq = (self.enc.seq + n) % 256


def _heartbeat(main: int, armed: bool):
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return M.MAVLink_heartbeat_message(
        M.MAV_TYPE_SURFACE_BOAT, M.MAV_AUTOPILOT_PX4, base, main, M.MAV_STATE_ACTIVE, 3
    )


def test_status_from_real_packets():
    geo = GeoFrame()
    v = _Vehicle()
    mon = LinkMonitor(geo, window=2.0, heartbeat_timeout=3.0, clock=lambda: 0.0)
    assert not mon.status(0.0).alive and mon.status(0.0).mode == "-"
    mon.add(v.packet(_heartbeat((4 << 16) | (4 << 24), armed=True)), now=0.0)  # AUTO.MISSION
    lat, lon = geo.domain_to_geodetic(0.5, 0.25, height=10.0)
    pos = M.MAVLink_global_position_int_message(
        0, round(lat * 1e7), round(lon * 1e7), 10_000, 10_000, 0, 0, 0, 0
    )
    for k in range(9):
        mon.add(v.packet(pos), now=0.1 * (k + 1))
    v.drop(3)
    mon.add(v.packet(M.MAVLink_mission_current_message(4, 12, 3)), now=1.0)
    s = mon.status(1.0)
    assert s.alive and s.mode == "MISSION" and s.armed
    assert s.x == pytest.approx(0.5, abs=1e-4) and s.y == pytest.approx(0.25, abs=1e-4)  # 1e-7 deg
    assert s.alt == pytest.approx(10.0)
    assert s.mission_seq == 4 and s.mission_total == 12 and s.mission_state == "ACTIVE"
    assert (s.received, s.lost) == (11, 3) and s.loss == pytest.approx(3 / 14)
    assert s.rate == pytest.approx(11 / 1.0)  # all 11 within the first second
    # the heartbeat ages out; the rate window forgets old messages
    later = mon.status(3.5)
    assert not later.alive and later.heartbeat_age == pytest.approx(3.5)
    assert later.rate == pytest.approx(0.0)
    mon.add(v.packet(_heartbeat(3 << 16, armed=False)), now=3.6)
    s = mon.status(3.6)
    assert s.alive and s.mode == "POSCTL" and not s.armed


def test_other_systems_and_reordering_are_not_loss():
    v, other = _Vehicle(), _Vehicle(comp=2)
    mon = LinkMonitor(clock=lambda: 0.0)
    gcs = M.MAVLink(io.BytesIO(), srcSystem=255, srcComponent=190)
    hb = _heartbeat(0, armed=False)
    gcs.send(hb)
    mon.add(M.MAVLink(io.BytesIO()).parse_buffer(gcs.file.getvalue())[0], now=0.0)
    assert mon.received == 0  # not the vehicle
    first = v.packet(hb)
    mon.add(first, now=0.0)
    mon.add(other.packet(hb), now=0.0)  # another component has its own sequence
    mon.add(first, now=0.0)  # a repeated packet: gap 255, not 255 lost
    assert mon.received == 3 and mon.lost == 0
