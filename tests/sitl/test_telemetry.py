"""Telemetry: rates, SET/GET_MESSAGE_INTERVAL, and the flow sensor (WIND_COV)."""

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.flow import DoubleGyre
from dcs_gcs.geo import GeoFrame
from sitl.telemetry import Streams

M = mavlink


def test_streams_schedule_at_their_rates():
    streams = Streams({1: 10.0, 2: 1.0, 3: 0.0})
    counts = {1: 0, 2: 0, 3: 0}
    for i in range(1, 500):  # (0, 10) s at 50 Hz
        for msg_id in streams.due(i * 0.02):
            counts[msg_id] += 1
    assert counts == {1: 100, 2: 10, 3: 0}
    assert streams.set_interval(3, 500_000, now=0.0) and streams.interval_us(3) == 500_000
    assert streams.set_interval(1, -1, now=0.0) and streams.interval_us(1) == -1
    assert streams.set_interval(1, 0, now=0.0) and streams.interval_us(1) == 100_000
    assert not streams.set_interval(99, 1000, now=0.0) and streams.interval_us(99) == 0


def test_default_telemetry_set(bench):
    bench.run(2.0)
    kinds = {m.get_type() for m in bench.gcs.inbox}
    for kind in (
        "HEARTBEAT", "SYS_STATUS", "SYSTEM_TIME", "EXTENDED_SYS_STATE", "HOME_POSITION",
        "GPS_RAW_INT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE", "WIND_COV",
        "MISSION_CURRENT",
    ):  # fmt: skip
        assert kind in kinds, kind
    status = bench.gcs.take("SYS_STATUS")[-1]
    assert status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    assert bench.gcs.take("GPS_RAW_INT")[-1].fix_type == M.GPS_FIX_TYPE_3D_FIX


def test_set_message_interval_changes_the_rate_in_simulation_time(bench):
    assert bench.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 33, 50_000) == M.MAV_RESULT_ACCEPTED
    bench.gcs.clear()
    bench.run(10.0)
    assert len(bench.gcs.take("GLOBAL_POSITION_INT")) == pytest.approx(200, abs=1)
    assert bench.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 33, -1) == M.MAV_RESULT_ACCEPTED
    bench.gcs.clear()
    bench.run(2.0)
    assert bench.gcs.take("GLOBAL_POSITION_INT") == []
    assert bench.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, 33) == M.MAV_RESULT_ACCEPTED
    assert bench.expect("MESSAGE_INTERVAL").interval_us == -1
    assert bench.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 12345, 1000) == M.MAV_RESULT_DENIED


def test_position_changes_as_the_vehicle_drifts(bench_factory):
    bench = bench_factory(flow_clock="free")  # the flow runs from boot: a disarmed boat drifts
    bench.run(1.0)
    first = bench.gcs.take("GLOBAL_POSITION_INT")[-1]
    bench.run(20.0)
    last = bench.gcs.take("GLOBAL_POSITION_INT")[-1]
    assert (last.lat, last.lon) != (first.lat, first.lon)
    assert last.time_boot_ms - first.time_boot_ms == pytest.approx(20_000, abs=100)


def test_wind_cov_is_the_flow_at_the_reported_position(bench_factory):
    """Noise off: WIND_COV equals the flow at LOCAL_POSITION_NED's point and time (1e-6)."""
    b = bench_factory(t0=3.0, flow_clock="free")
    frame, flow = GeoFrame(), DoubleGyre()
    b.run(30.0)
    winds = {w.time_usec // 1000: w for w in b.gcs.take("WIND_COV")}
    positions = {p.time_boot_ms: p for p in b.gcs.take("LOCAL_POSITION_NED")}
    common = sorted(set(winds) & set(positions))
    assert len(common) >= 290
    for t_ms in common:
        w, p = winds[t_ms], positions[t_ms]
        x, y = frame.ned_to_domain(p.x, p.y)
        t = 3.0 + frame.to_flow_time(w.time_usec * 1e-6)
        vn, ve = frame.flow_to_ned(*flow.velocity(x, y, t))
        expected = np.array([float(vn), float(ve)])
        got = np.array([w.wind_x, w.wind_y])
        assert np.linalg.norm(got - expected) <= 1e-6 * np.linalg.norm(expected)
        assert (w.wind_z, w.var_horiz, w.horiz_accuracy) == (0.0, 0.0, 0.0)


def test_wind_cov_noise_has_the_configured_variance(bench_factory):
    sigma = 0.2
    b = bench_factory(params={"SIM_FLOW_NOISE": sigma}, seed=3, flow_clock="free")
    frame, flow = GeoFrame(), DoubleGyre()
    b.run(100.0)
    winds = {w.time_usec // 1000: w for w in b.gcs.take("WIND_COV")}
    positions = {p.time_boot_ms: p for p in b.gcs.take("LOCAL_POSITION_NED")}
    errors = []
    for t_ms in sorted(set(winds) & set(positions)):
        w, p = winds[t_ms], positions[t_ms]
        x, y = frame.ned_to_domain(p.x, p.y)
        vn, ve = frame.flow_to_ned(*flow.velocity(x, y, frame.to_flow_time(t_ms / 1000)))
        errors.append([w.wind_x - float(vn), w.wind_y - float(ve)])
        assert w.var_horiz == pytest.approx(sigma)
    errors = np.array(errors)
    assert len(errors) >= 990
    assert errors.std(axis=0) == pytest.approx([sigma, sigma], rel=0.1)
    assert np.abs(errors.mean(axis=0)).max() < 0.03
