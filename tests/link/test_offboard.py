"""The offboard streamer: the vehicle clock, setpoints from the plan through the geo frame,
and streaming against the built-in SITL (track within the acceptance radius, setpoint rate
measured on the vehicle's own clock, operator stop, lost vehicle)."""

from __future__ import annotations

import gc
import threading
import time
from itertools import pairwise

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from dcs_gcs.link.commands import POSITION_VELOCITY_MASK, is_mode
from dcs_gcs.link.connection import connect, mavlink
from dcs_gcs.link.offboard import OffboardStreamer, VehicleClock, VehicleLost
from dcs_gcs.link.samples import SampleExtractor, SampleRecorder
from dcs_gcs.link.tlog import read_tlog
from dcs_gcs.plan import Plan, Trajectory, track_offset
from dcs_gcs.spec import MissionSpec
from sitl.launcher import start_vehicle
from sitl.vehicle import SitlConfig
from tests.timing import LATE


def rest_plan(points=((0.1, 0.1), (0.35, 0.3), (0.6, 0.2)), speed=0.3, nodes=6) -> Plan:
    """A plan through ``points`` at ``speed`` (domain units per flow time), at rest at both
    ends (a clamped cubic spline)."""
    points = np.asarray(points, dtype=float)
    spec = MissionSpec()
    legs = np.linalg.norm(np.diff(points, axis=0), axis=1)
    tp = np.concatenate([[0.0], np.cumsum(legs / speed)])
    curve = CubicSpline(tp, points, bc_type="clamped")
    t = np.concatenate(
        [*(np.linspace(a, b, nodes, endpoint=False) for a, b in pairwise(tp)), tp[-1:]]
    )
    xy = curve(t)
    xy[::nodes] = points
    traj = Trajectory(t, xy, curve(t, 1), np.arange(points.shape[0]) * nodes)
    n = points.shape[0] - 2
    return Plan(spec, points[1:-1], np.arange(n), list(range(n)), traj, {"D": tp[-1]})


# --------------------------------------------------------------------------- the clock
def test_vehicle_clock_rate_and_offset():
    clock = VehicleClock(window=2.0)
    rng = np.random.default_rng(1)
    wall0, speedup = 1000.0, 20.0
    for k in range(200):  # 10 Hz of vehicle time, arrivals delayed by up to 3 ms
        vehicle = 5.0 + 0.1 * k
        clock.add(vehicle, wall0 + (vehicle - 5.0) / speedup + rng.uniform(0, 0.003))
    assert clock.ready
    assert clock.rate == pytest.approx(speedup, rel=0.01)
    wall = wall0 + 1.0
    assert clock.now(wall) == pytest.approx(5.0 + speedup * 1.0, abs=0.07)
    assert clock.wall_at(clock.now(wall)) == pytest.approx(wall, abs=1e-9)


def test_vehicle_clock_needs_stamps_and_restarts_on_reboot():
    clock = VehicleClock()
    with pytest.raises(VehicleLost, match="time-stamped"):
        clock.now()
    for k in range(10):
        clock.add(100.0 + k * 0.1, k * 0.1)
    clock.add(0.5, 1.1)  # the vehicle rebooted: its clock starts again
    clock.add(0.8, 1.4)
    assert clock.now(1.4) == pytest.approx(0.8)


# --------------------------------------------------------------------------- setpoints
def test_setpoints_follow_the_plan_through_the_geo_frame():
    plan = rest_plan()
    plan.spec.mission.altitude = 7.0
    geo = plan.spec.geo
    streamer = OffboardStreamer(None, plan, control=object())  # no link needed
    before = streamer.setpoint_at(3.0)
    x0, y0 = plan.trajectory.xy[0]
    assert (before.north, before.east) == pytest.approx(
        (y0 * geo.length_scale, x0 * geo.length_scale)
    )
    assert (before.v_north, before.v_east, before.down) == (0.0, 0.0, -7.0)
    streamer._follow_from = 10.0
    mid_t = plan.trajectory.t[-1] / 2
    sp = streamer.setpoint_at(10.0 + float(geo.to_seconds(mid_t)))
    pos, vel = plan.trajectory.at(mid_t)
    north, east = geo.domain_to_ned(*pos)
    vn, ve = geo.flow_to_ned(*vel)
    assert (sp.north, sp.east, sp.v_north, sp.v_east) == pytest.approx((north, east, vn, ve))
    assert sp.time_boot_ms == round((10.0 + float(geo.to_seconds(mid_t))) * 1000)
    after = streamer.setpoint_at(10.0 + streamer.duration + 5.0)
    gx, gy = plan.trajectory.xy[-1]
    assert (after.north, after.east) == pytest.approx(
        (gy * geo.length_scale, gx * geo.length_scale)
    )
    assert (after.v_north, after.v_east) == (0.0, 0.0)


# --------------------------------------------------------------------------- on the SITL
def test_streamer_follows_the_plan_within_the_acceptance_radius(flight_sitl, tmp_path):
    plan = rest_plan()
    proc = flight_sitl(speedup=5.0)
    log = tmp_path / "off.tlog"
    with connect(proc.gcs_url, timeout=10.0, tlog=log) as conn:
        extractor = SampleExtractor(plan.spec.geo)
        frozen = []  # objects out of the collector's scans while following
        with SampleRecorder(conn, extractor):
            streamer = OffboardStreamer(
                conn, plan, progress=lambda *_: frozen.append(gc.get_freeze_count())
            )
            result = streamer.run()
        hb = conn.last_heartbeat
        assert is_mode(hb, "hold")  # left in HOLD at the goal
    states = [s for s, _ in result.states]
    assert states == [
        "Sync", "Prestream", "Arming", "RequestOffboard", "ToStart", "Following", "Holding", "Done"
    ]  # fmt: skip
    assert 0 < streamer.clock.rate <= 5.0 * 1.1  # measured; a busy machine slows the SITL
    assert min(frozen) > 10_000 and gc.get_freeze_count() == 0  # frozen while streaming only
    extractor.time_origin = result.start_time  # plan-aligned
    t, dist = track_offset(plan, extractor.track())
    assert t.size > 0.9 * plan.trajectory.duration * plan.spec.geo.time_scale * 10  # 10 Hz
    # within the acceptance radius while the stream keeps its rate; a busy machine that holds
    # our sender back for a while lets the vehicle run on that much further (measured gap)
    geo = plan.spec.geo
    speed = np.linalg.norm(plan.trajectory.velocity, axis=1).max() * geo.length_scale
    stall = max(0.0, result.max_gap * streamer.clock.rate - 1.0 / streamer.rate)  # vehicle s
    assert dist.max() < plan.spec.mission.acceptance_radius + speed / geo.time_scale * stall
    # on the wire: position + velocity, local NED, stamped with the vehicle time they are for
    sent = [m for _, m in read_tlog(log) if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert len(sent) == result.setpoints
    assert {(m.type_mask, m.coordinate_frame) for m in sent} == {
        (POSITION_VELOCITY_MASK, mavlink.MAV_FRAME_LOCAL_NED)
    }
    stamps = np.array([m.time_boot_ms for m in sent])
    assert np.all(np.diff(stamps) > 0) and np.median(np.diff(stamps)) == 50
    # the longest gap between sends, as the log's own stamps (taken as each was sent) show it
    logged = np.array(
        [t for t, m in read_tlog(log) if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    )
    assert result.max_gap > 0.5 / (20 * 5)  # at least half a period (20 Hz at 5x)
    assert result.max_gap == pytest.approx(np.diff(logged).max(), abs=0.006)


def test_setpoint_rate_on_the_vehicle_clock():
    """Setpoints as the vehicle receives them, on its own clock (in-process SITL)."""
    plan = rest_plan(points=((0.1, 0.1), (0.3, 0.2), (0.45, 0.1)))
    cfg = SitlConfig(connect="udpin:127.0.0.1:0", speedup=4.0)
    vehicle = start_vehicle(cfg)
    arrivals: list[float] = []
    accept = vehicle.offboard.accept

    def record(setpoint, now):
        arrivals.append(vehicle.clock.now)  # the simulation clock, whatever ``now`` is
        accept(setpoint, now)

    vehicle.offboard.accept = record
    try:
        with connect(f"udpout:127.0.0.1:{vehicle.local_address[1]}", timeout=10.0) as conn:
            result = OffboardStreamer(conn, plan).run()
    finally:
        vehicle.stop()
    a = np.array(arrivals)
    a = a[(a >= result.start_time) & (a <= result.end_time)]
    rate = (a.size - 1) / (a[-1] - a[0])
    assert rate == pytest.approx(20.0, rel=0.1)


def test_operator_stop_holds(flight_sitl):
    plan = rest_plan()
    proc = flight_sitl()
    stop = threading.Event()

    def progress(done, total, label):
        if done > total // 4:
            stop.set()

    with connect(proc.gcs_url, timeout=10.0) as conn:
        result = OffboardStreamer(conn, plan, stop_event=stop, progress=progress).run()
        time.sleep(0.3)
        assert is_mode(conn.last_heartbeat, "hold")
    assert result.aborted == "stopped by the operator"
    assert [s for s, _ in result.states][-3:] == ["Following", "Aborting", "Aborted"]


def test_lost_vehicle_fails_within_the_heartbeat_timeout(flight_sitl):
    plan = rest_plan()
    proc = flight_sitl()
    failed_at = []

    def progress(done, total, label):
        if done > 20 and proc.returncode is None:
            proc.stop()
            failed_at.append(time.monotonic())

    with connect(proc.gcs_url, timeout=10.0) as conn:
        streamer = OffboardStreamer(conn, plan, heartbeat_timeout=1.0, progress=progress)
        with pytest.raises(VehicleLost, match="no heartbeat from vehicle 1:1 for 1 s"):
            streamer.run()
    assert time.monotonic() - failed_at[0] < 1.0 + 1.5 + LATE  # timeout + a quick HOLD try
    assert [s for s, _ in streamer.result.states][-2:] == ["Aborting", "Failed"]
