"""LinkMonitor: mode, armed state, position, message rate and loss from sequence numbers."""

from __future__ import annotations

import io

import pytest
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


def test_operator_view_from_the_sitl_battery_gps_fence_and_time_to_the_item():
    """The built-in vehicle's real telemetry through the monitor (lockstep, real UDP)."""
    from dcs_gcs.flow import DoubleGyre
    from dcs_gcs.mission import build_fence, plan_to_mission
    from sitl.mission_server import Item
    from sitl.vehicle import SitlConfig, Vehicle
    from tests.mission.conftest import make_plan
    from tests.sitl.helpers import Bench, Gcs

    def wire(it):
        return Item(
            it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1, it.param2,
            it.param3, it.param4, int(it.x), int(it.y), float(it.z), it.mission_type,
        )  # fmt: skip

    plan = make_plan()
    mission = plan_to_mission(plan)
    fence = build_fence(plan.spec, DoubleGyre())
    gcs = Gcs()
    config = SitlConfig(
        connect=f"udpout:127.0.0.1:{gcs.port}", lockstep=True, seed=0, params={"SIM_BAT_CAP": 5.0}
    )
    vehicle = Vehicle(config)
    gcs.target = ("127.0.0.1", vehicle.local_address[1])
    bench = Bench(vehicle, gcs)
    mon = LinkMonitor(plan.spec.geo, heartbeat_timeout=1e9)
    mon.set_mission(mission.items)

    def feed() -> float:
        gcs.poll()
        now = vehicle.sim_time
        for msg in gcs.inbox:
            mon.add(msg, now=now)
        gcs.inbox = []
        return now

    try:
        assert bench.upload([wire(it) for it in fence.items()], 1) == M.MAV_MISSION_ACCEPTED
        assert bench.upload([wire(it) for it in mission.items]) == M.MAV_MISSION_ACCEPTED
        assert bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert bench.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
        for _ in range(20):
            bench.run(1.0)
            now = feed()
        s = mon.status(now)
        assert s.armed and s.mission_state == "ACTIVE"
        assert 0.8 < s.battery_remaining < 1.0 and 16.0 < s.battery_voltage < 16.8
        assert s.battery_current > 5.0 / 16.8 and s.battery_state == "OK"  # above the idle
        assert 60 < s.battery_time_remaining < 5 * 3600 / 5.0  # 5 Wh, more than the 5 W idle
        assert (s.gps_fix, s.gps_satellites) == ("3D_FIX", 12)
        assert s.fence_present and s.fence_enabled and not s.fence_breached
        assert s.fence_breaches == 0
        assert 0.5 < s.ground_speed < 10 and 0 <= s.heading < 360
        assert s.distance_to_item > 0 and s.eta_to_item is not None
        assert s.home == pytest.approx((vehicle.home_lat, vehicle.home_lon), abs=1e-7)
        target, eta, start = s.mission_seq, s.eta_to_item, now
        radius = plan.spec.mission.acceptance_radius
        for _ in range(round(60 / vehicle.clock.dt)):  # until that item is reached
            vehicle.step()
            gcs.poll()
            if any(m.seq == target for m in gcs.take("MISSION_ITEM_REACHED")):
                break
        took = vehicle.sim_time - start
        # reached at the acceptance radius, a little before the centre the ETA is for
        assert abs(took - (eta - radius / s.ground_speed)) < 1.0, (took, eta)
    finally:
        vehicle.stop()
        gcs.close()
