"""The vehicle's flow clock on the ground: the mapping from its reports, the start check
against the plan's t0, and arrivals against the schedule (real MAVLink messages, packed and
parsed by pymavlink)."""

from __future__ import annotations

import pytest

from dcs_gcs.flow.clock import FlowClock, parse_utc
from dcs_gcs.link.connection import mavlink
from dcs_gcs.link.flow_clock import (
    FlightClock,
    OffSchedule,
    VehicleFlowClock,
    check_start,
)
from dcs_gcs.link.samples import SampleExtractor
from dcs_gcs.mission import plan_to_mission

MAV = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
EPOCH = "2016-02-01T06:00:00Z"


def sent(msg):
    msg.pack(MAV)  # as received: with the vehicle's header
    return msg


def report(s: float, t: float, rate: float) -> list:
    ms = round(s * 1000)
    return [
        sent(mavlink.MAVLink_named_value_float_message(ms, b"FLOW_T", t)),
        sent(mavlink.MAVLink_named_value_float_message(ms, b"FLOW_RATE", rate)),
    ]


def held_then_running(t0=2.0, release=5.5, end=12, rate=0.1) -> list:
    """Reports once a second, held at t0, running from ``release`` (and one report then)."""
    msgs = []
    for k in range(end):
        if k < release:
            msgs += report(k, t0, 0.0)
        if k == int(release) + 1:
            msgs += report(release, t0, rate)
        if k > release:
            msgs += report(k, t0 + rate * (k - release), rate)
    return msgs


def feed(clock, msgs):
    for m in msgs:
        clock.add(m)
    return clock


def test_the_mapping_from_the_vehicles_reports():
    clock = feed(VehicleFlowClock(), held_then_running())
    t, held = clock.flow_times([0.0, 3.2, 5.5, 6.0, 9.25, 30.0])
    assert t.tolist() == pytest.approx([2.0, 2.0, 2.0, 2.05, 2.375, 4.45], abs=1e-6)
    assert held.tolist() == [True, True, False, False, False, False]
    rows = clock.breakpoints()
    assert [r[0] for r in rows] == [0.0, 5.5, 11.0]  # held from 0, running from 5.5, the last
    assert not VehicleFlowClock().known
    with pytest.raises(ValueError, match="no flow clock"):
        VehicleFlowClock().flow_times([1.0])


def test_a_vehicle_with_another_epoch_is_converted_to_the_plans_flow_time():
    plan_clock = FlowClock(EPOCH, 1.0, "flow")
    clock = VehicleFlowClock(plan_clock)
    vehicle_epoch = parse_utc(EPOCH) - 3600  # its flow time 0 is an hour earlier
    clock.add(sent(mavlink.MAVLink_named_value_int_message(0, b"FLOW_EPOCH", int(vehicle_epoch))))
    feed(clock, report(0.0, 3600.0, 0.0))
    assert clock.flow_times([0.0])[0][0] == pytest.approx(0.0)  # = the plan's t0
    assert clock.offset == -3600.0


def _held_at(t: float, seconds: float = 2.0, rate: float = 0.0) -> VehicleFlowClock:
    clock = VehicleFlowClock()
    feed(clock, report(0.0, t, rate))
    clock.add(sent(mavlink.MAVLink_system_time_message(0, round(seconds * 1000))))
    return clock


def test_start_checks(plan_factory):
    plan = plan_factory()  # t0 = 0, time_scale 10, tolerance 5 s
    on = check_start(plan, _held_at(0.2))
    assert on.on_time and on.held and on.offset == pytest.approx(2.0)
    assert "on time (+2.0 s, tolerance 5 s)" in on.describe()
    late = check_start(plan, _held_at(5.0))
    assert late.late and not late.can_wait and late.offset == pytest.approx(50.0)
    assert late.retime_target(20.0) == 5.0  # a held clock starts where it is held
    assert "50.0 s late" in late.describe() and "re-time the plan to t0 = 5" in late.options()
    with pytest.raises(OffSchedule, match=r"refused \(nothing started\): re-time the plan"):
        raise OffSchedule(late)
    # a running clock one flow unit (10 s) early: waiting brings the start
    early = check_start(plan, _held_at(-1.0, seconds=0.0, rate=0.1), speedup=10.0)
    assert early.early and early.can_wait and early.wait_seconds == pytest.approx(10.0)
    assert early.retime_target(2.0) == pytest.approx(-1.0 + 0.1 * 10.0 * 2.0)
    assert "wait 10.0 s" in early.options()
    # the same clock checked 10 vehicle seconds ahead (lead) is on time
    assert check_start(plan, _held_at(-1.0, rate=0.1), lead=10.0).on_time
    assert not check_start(plan, _held_at(0.0), tolerance=0.0).late  # exactly on t0


def test_without_a_vehicle_flow_clock(plan_factory):
    plan = plan_factory()
    start = check_start(plan, VehicleFlowClock())
    assert start.source == "start" and start.on_time  # no epoch: the start is t0
    plan.clock = FlowClock(EPOCH, plan.spec.geo.time_scale, "flow")
    clock = VehicleFlowClock(plan.clock)
    unix = parse_utc(EPOCH) + 120.0  # the vehicle says it is two minutes after t0
    clock.add(sent(mavlink.MAVLink_system_time_message(round(unix * 1e6), 3000)))
    utc = check_start(plan, clock)
    assert utc.source == "utc" and utc.late and utc.offset == pytest.approx(120.0)
    assert utc.utc == "2016-02-01T06:02:00Z"


def test_arrivals_against_the_schedule(plan_factory):
    plan = plan_factory()
    mission = plan_to_mission(plan)
    flight = FlightClock(plan, mission)
    feed(flight, report(0.0, 0.0, 0.1))  # running from t0 at vehicle second 0
    planned = float(plan.schedule[1])
    late_by = 3.0  # vehicle seconds
    s = planned * 10.0 + late_by
    flight.add(sent(mavlink.MAVLink_system_time_message(0, round(s * 1000))))
    flight.add(sent(mavlink.MAVLink_mission_item_reached_message(mission.sensing_seq[0])))
    status = flight.status()
    assert status.last.waypoint == 1 and status.last.behind == pytest.approx(late_by, abs=1e-3)
    assert status.window == plan.window and status.source == "vehicle"
    assert "wp 1: 3.0 s behind" in status.line() and "plan 0-" in status.line()
    flight.add(sent(mavlink.MAVLink_mission_item_reached_message(mission.sensing_seq[2])))
    assert len(flight.status().arrivals) == 1  # in visiting order only
    # a lost REACHED: an active mission's MISSION_CURRENT past the waypoint tells it too
    past = mission.sensing_seq[1] + 1
    idle = mavlink.MAVLink_mission_current_message(past, len(mission), 1, 0)  # not active
    flight.add(sent(idle))
    assert len(flight.status().arrivals) == 1
    flight.add(sent(mavlink.MAVLink_mission_current_message(past, len(mission), 3, 0)))
    assert [a.waypoint for a in flight.status().arrivals] == [1, 2]


def test_offboard_arrivals_by_proximity(plan_factory):
    plan = plan_factory()
    flight = FlightClock(plan)  # no mission: within the acceptance radius of the next
    feed(flight, report(0.0, 0.0, 0.1))
    geo = plan.spec.geo
    x, y = plan.ordered_waypoints[0]
    far = geo.domain_to_geodetic(x + 0.1, y)
    near = geo.domain_to_geodetic(x + 0.01, y)  # 1 m, inside the 2 m radius
    for s, (lat, lon) in ((5.0, far), (6.0, near)):
        flight.add(
            sent(
                mavlink.MAVLink_global_position_int_message(
                    round(s * 1000), round(lat * 1e7), round(lon * 1e7), 0, 0, 0, 0, 0, 0
                )
            )
        )
    arrivals = flight.status().arrivals
    assert len(arrivals) == 1 and arrivals[0].actual == pytest.approx(0.6)


def test_samples_in_the_vehicles_flow_time_and_the_held_ones_left_out(plan_factory):
    plan = plan_factory()
    geo = plan.spec.geo
    extractor = SampleExtractor(geo, t0=0.0, clock=plan.clock)
    lat, lon = geo.domain_to_geodetic(0.5, 0.5)
    for m in held_then_running(t0=1.0, release=5.5, end=12):
        extractor.add(m)
    for k in range(0, 110, 2):
        s = 0.1 * k
        extractor.add(
            sent(
                mavlink.MAVLink_global_position_int_message(
                    round(s * 1000), round(lat * 1e7), round(lon * 1e7), 0, 0, 0, 0, 0, 0
                )
            )
        )
    for k in range(1, 100, 2):
        s = 0.1 * k
        wind = mavlink.MAVLink_wind_cov_message(round(s * 1e6), 0, 0, 0, 0, 0, 0, 0, 0)
        extractor.add(sent(wind))
    samples = extractor.samples()
    assert extractor.mapping_used == "vehicle"
    assert extractor.held == 27 and len(samples) == 50 - 27  # those before s = 5.5 dropped
    assert samples.t.min() == pytest.approx(1.0)  # the sample at the start itself
    assert samples.t.max() == pytest.approx(1.0 + 0.1 * (9.9 - 5.5), abs=1e-6)
    # the plan-aligned track ignores the clock: vehicle second 5.5 is the plan's t0
    assert extractor.aligned_track(5.5).t[0] == pytest.approx(-0.55)
