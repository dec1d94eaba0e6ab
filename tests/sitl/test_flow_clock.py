"""The vehicle's flow clock (lockstep, real UDP): held at t0 with the vehicle moored until
the mission or the offboard stream starts, or free from boot; reported on the wire."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from dcs_gcs.flow import GriddedFlow
from dcs_gcs.flow.clock import parse_utc
from dcs_gcs.geo import GeoFrame
from sitl.vehicle import SitlConfig, SitlError, Vehicle
from tests.sitl.helpers import item


def _named(bench, name: str) -> list:
    return [m for m in bench.gcs.take("NAMED_VALUE_FLOAT") if m.name.rstrip("\x00") == name]


def _reports(msgs) -> dict[int, dict[str, float]]:
    """{time_boot_ms: {name: value}} of the flow clock's NAMED_VALUE_FLOATs."""
    out: dict[int, dict[str, float]] = {}
    for m in msgs:
        out.setdefault(m.time_boot_ms, {})[m.name.rstrip("\x00")] = m.value
    return out


def test_held_until_the_mission_starts_then_running(bench_factory):
    b = bench_factory(t0=2.5)
    v = b.vehicle
    start = v.model.position.copy()
    b.run(30.0)  # connecting, uploading: no flow time passes, the boat stays put
    held = _reports(b.gcs.take("NAMED_VALUE_FLOAT"))
    assert len(held) >= 29 and all(r == {"FLOW_T": 2.5, "FLOW_RATE": 0.0} for r in held.values())
    assert np.array_equal(v.model.position, start) and v.flow_time == 2.5
    flow = {round(w.wind_x, 6) for w in b.gcs.take("WIND_COV")}
    assert len(flow) == 1  # the frozen flow at the start, measured again and again
    items = [item(0, xy=(0.1, 0.1)), item(1, xy=(0.5, 0.3))]
    assert b.upload(items) == M.MAV_MISSION_ACCEPTED
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    b.run(5.0)  # armed in HOLD: still held
    assert v.flow_clock.held and v.flow_time == 2.5
    assert b.command(M.MAV_CMD_MISSION_START) == M.MAV_RESULT_ACCEPTED
    text = b.expect("STATUSTEXT", where=lambda m: "Flow clock started" in m.text)
    assert text.text.startswith("Flow clock started at t=2.5")
    released = v.flow_clock.released_at
    assert released is not None and v.flow_clock.rate == pytest.approx(0.1)  # 1 / time_scale
    b.run(20.0)
    reports = _reports(b.gcs.take("NAMED_VALUE_FLOAT"))
    running = {ms: r for ms, r in reports.items() if r["FLOW_RATE"] > 0}
    assert len(running) >= 20
    for ms, r in running.items():  # flow time = t0 + (s - s_release) / time_scale
        assert r["FLOW_T"] == pytest.approx(2.5 + (ms / 1000 - released) / 10.0, abs=2e-6)
    # the first report is at the start itself
    assert min(running) == round(released * 1000)


def test_the_offboard_stream_starts_it_too(bench_factory):
    b = bench_factory()
    v = b.vehicle
    north, east = (float(c) for c in v.model.position[:2])
    sp = M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 3576, north, east, 0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    for _ in range(30):
        b.gcs.send(sp)
        b.steps(2)
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert v.flow_clock.held
    b.gcs.send(sp)
    assert b.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == M.MAV_RESULT_ACCEPTED  # PX4 OFFBOARD
    b.steps(2)
    assert not v.flow_clock.held


def test_free_runs_from_boot_and_a_disarmed_boat_drifts(bench_factory):
    b = bench_factory(t0=1.0, flow_clock="free")
    v = b.vehicle
    start = v.model.position.copy()
    b.run(20.0)
    reports = _reports(b.gcs.take("NAMED_VALUE_FLOAT"))
    assert reports and all(r["FLOW_RATE"] == pytest.approx(0.1) for r in reports.values())
    for ms, r in reports.items():
        assert r["FLOW_T"] == pytest.approx(1.0 + ms / 1000 / 10.0, abs=2e-6)
    assert np.hypot(*(v.model.position[:2] - start[:2])) > 1.0


def test_an_epoch_is_reported_and_sets_system_time(bench_factory):
    epoch = "2016-02-01T06:00:00Z"
    b = bench_factory(t0=3.0, epoch=epoch)
    b.run(2.0)
    ints = [m for m in b.gcs.take("NAMED_VALUE_INT") if m.name.rstrip("\x00") == "FLOW_EPOCH"]
    assert ints and {m.value for m in ints} == {round(parse_utc(epoch))}
    sys_time = b.gcs.take("SYSTEM_TIME")[0]
    # the vehicle's UTC at boot is the UTC of its flow time t0 (time_scale 10)
    boot = sys_time.time_unix_usec * 1e-6 - sys_time.time_boot_ms * 1e-3
    assert boot == pytest.approx(parse_utc(epoch) + 3.0 * 10.0, abs=1e-3)
    b2 = bench_factory()  # no epoch: none reported, SYSTEM_TIME the wall clock's
    b2.run(2.0)
    assert not b2.gcs.take("NAMED_VALUE_INT")


def test_request_message_answers_with_the_flow_clock(bench_factory):
    b = bench_factory(t0=4.0)
    b.run(0.1)
    b.gcs.clear()
    assert b.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT) == 0
    b.steps(1)
    assert [m.value for m in _named(b, "FLOW_T")] == [4.0]


def test_t0_outside_a_finite_record_is_refused():
    x, y, t = np.linspace(0, 2, 5), np.linspace(0, 1, 3), np.linspace(10.0, 20.0, 6)
    zeros = np.zeros((t.size, y.size, x.size))
    flow = GriddedFlow(x, y, t, zeros, zeros)
    with pytest.raises(SitlError, match=r"t0 = 0 is outside the flow record \[10, 20\]"):
        Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", t0=0.0), flow=flow)
    v = Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", t0=12.0, frame=GeoFrame()), flow=flow)
    try:
        assert v.flow_time == 12.0 and math.isclose(v.flow_clock.t0, 12.0)
    finally:
        v.stop()
