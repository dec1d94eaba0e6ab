"""Flow samples and track from a .tlog (whole or cut off) and from a live link."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink import mavutil

from dcs_gcs.flow import DoubleGyre
from dcs_gcs.geo import GeoFrame
from dcs_gcs.link.connection import MavConnection, mavlink
from dcs_gcs.link.samples import SampleExtractor, SampleRecorder, samples_from_tlog
from dcs_gcs.link.tlog import TlogWriter, packet_length

GEO = GeoFrame()
FLOW = DoubleGyre()
T0 = 2.0  # flow time at which the vehicle's clock reads 0


def path(s):
    """A straight track across the domain, vehicle seconds -> domain (x, y)."""
    s = np.asarray(s, float)
    return 0.2 + 0.01 * s, 0.3 + 0.005 * s


def vehicle_messages(n_wind=40, local=False, system=1):
    """Position fixes at 5 Hz and WIND_COV at 10 Hz offset by 0.05 s, as the vehicle sends."""
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=1)
    events = []
    for k in range(n_wind // 2 + 1):
        s = 0.2 * k
        x, y = path(s)
        north, east = GEO.domain_to_ned(x, y)
        vn, ve = GEO.flow_to_ned(0.01 * GEO.time_scale, 0.005 * GEO.time_scale)
        if local:
            msg = mavlink.MAVLink_local_position_ned_message(
                int(s * 1000), north, east, -10, vn, ve, 0
            )
        else:
            lat, lon = GEO.domain_to_geodetic(x, y, 10.0)
            msg = mavlink.MAVLink_global_position_int_message(
                round(s * 1000),
                round(lat * 1e7),
                round(lon * 1e7),
                10000,
                10000,
                round(vn * 100),
                round(ve * 100),
                0,
                0,
            )
        events.append((s, msg))
    for k in range(n_wind):
        s = 0.05 + 0.1 * k
        x, y = path(s)
        u, v = FLOW.velocity(x, y, T0 + s / GEO.time_scale)
        wn, we = GEO.flow_to_ned(u, v)
        events.append(
            (s, mavlink.MAVLink_wind_cov_message(round(s * 1e6), wn, we, 0, 0.01, 0, 10, 0, 0))
        )
    events.sort(key=lambda e: e[0])
    return [msg.pack(mav) for _, msg in events], [msg for _, msg in events]


def write_log(tmp_path, packets):
    log_path = tmp_path / "flight.tlog"
    with TlogWriter(log_path) as log:
        for p in packets:
            log.write(p)
    return log_path


def expected(n):
    s = 0.05 + 0.1 * np.arange(n)
    x, y = path(s)
    u, v = FLOW.velocity(x, y, T0 + s / GEO.time_scale)
    return T0 + s / GEO.time_scale, x, y, u, v


@pytest.mark.parametrize("local", [False, True])
def test_samples_from_a_log(tmp_path, local):
    packets, _ = vehicle_messages(local=local)
    samples, track = samples_from_tlog(write_log(tmp_path, packets), GEO, t0=T0)
    t, x, y, u, v = expected(40)
    assert len(samples) == 40 and samples.points.shape == (40, 2)
    assert np.allclose(samples.t, t, atol=1e-9)
    assert np.abs(samples.x - x).max() < 2e-4 and np.abs(samples.y - y).max() < 2e-4  # 1 cm
    assert np.allclose(samples.u, u, atol=1e-6) and np.allclose(samples.v, v, atol=1e-6)
    assert len(track) == 21 and np.allclose(track.t, T0 + 0.2 * np.arange(21) / GEO.time_scale)
    tx, ty = path(0.2 * np.arange(21))
    assert np.abs(track.x - tx).max() < 2e-4 and np.abs(track.y - ty).max() < 2e-4


def test_time_origin_and_source_filter(tmp_path):
    packets, _ = vehicle_messages()
    other, _ = vehicle_messages(system=7)
    log_path = write_log(tmp_path, packets + other)
    samples, _ = samples_from_tlog(log_path, GEO, t0=T0, time_origin=1.5)
    assert len(samples) == 40
    assert np.allclose(samples.t, expected(40)[0] - 1.5 / GEO.time_scale)
    everyone, _ = samples_from_tlog(log_path, GEO, t0=T0, source=None)
    assert len(everyone) == 80


def test_cut_log_yields_every_complete_sample(tmp_path):
    packets, msgs = vehicle_messages()
    data = write_log(tmp_path, packets).read_bytes()
    starts, offset = [], 0
    while offset < len(data):
        starts.append(offset)
        offset += 8 + packet_length(data, offset + 8)
    last_wind = max(i for i, m in enumerate(msgs) if m.get_type() == "WIND_COV")
    cut_path = tmp_path / "cut.tlog"
    for cut in (starts[last_wind] + 4, starts[last_wind] + 8 + 10):
        cut_path.write_bytes(data[:cut])
        samples, _ = samples_from_tlog(cut_path, GEO, t0=T0)
        complete = sum(m.get_type() == "WIND_COV" for m in msgs[:last_wind])
        assert len(samples) == complete == 39
        assert np.allclose(samples.u, expected(39)[3], atol=1e-6)


def test_samples_without_a_fix_are_dropped():
    _, msgs = vehicle_messages(n_wind=10)
    extractor = SampleExtractor(GEO, t0=T0, max_age=0.15)
    for m in msgs:
        if m.get_type() == "WIND_COV" or m.time_boot_ms >= 400:
            extractor.add(m)
    samples = extractor.samples()
    assert extractor.dropped == 4 and len(samples) == 6  # winds before the first fix at 0.4 s
    assert samples.t[0] == pytest.approx(T0 + 0.45 / GEO.time_scale)


def test_live_link_recording():
    receiver = MavConnection("udpin:127.0.0.1:0", heartbeat_interval=0).open()
    try:
        port = receiver.local_port
        sender = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=1, source_component=1, dialect="common"
        )
        packets, _ = vehicle_messages(n_wind=20)
        with SampleRecorder(receiver, SampleExtractor(GEO, t0=T0)) as rec:
            for p in packets:
                sender.write(p)
                time.sleep(0.001)
            deadline = time.monotonic() + 3.0
            while len(rec.samples()) < 20 and time.monotonic() < deadline:
                time.sleep(0.02)
            samples = rec.samples()
        sender.close()
    finally:
        receiver.close()
    assert len(samples) == 20
    assert np.allclose(samples.v, expected(20)[4], atol=1e-6)


def test_sitl_flow_sensor_round_trip(tmp_path):
    """The SITL's WIND_COV, logged and extracted, is the double gyre at the logged position
    and flow time: frames, units and the time origin agree end to end."""
    from sitl.launcher import SitlProcess

    log_path = tmp_path / "sitl.tlog"
    with MavConnection("udpin:127.0.0.1:0", tlog=log_path) as conn:
        args = ["--connect", f"udpout:127.0.0.1:{conn.local_port}", "--speedup", "10"]
        free = ("--flow-clock", "free")  # the flow runs from boot: the disarmed boat drifts
        with SitlProcess([*args, *free, "--flow-t0", "3.0", "--start", "0.6", "0.4"]):
            conn.wait_heartbeat(10.0)
            time.sleep(1.0)  # about 10 simulated seconds of telemetry
    samples, track = samples_from_tlog(log_path, GEO, t0=3.0)
    assert len(samples) > 30 and len(track) >= len(samples) - 2
    assert samples.t.min() >= 3.0 and np.all(np.diff(samples.t) > 0)
    u, v = FLOW.velocity(samples.x, samples.y, samples.t)
    assert np.abs(samples.u - u).max() < 1e-3 and np.abs(samples.v - v).max() < 1e-3
    assert np.hypot(samples.u, samples.v).max() > 0.01  # a real flow, not zeros


def test_the_sensor_noise_the_vehicle_reports():
    """WIND_COV var_horiz (1-STD, m/s) in domain velocity units; none reported: 0."""
    _, messages = vehicle_messages()
    extractor = SampleExtractor(GEO)
    for msg in messages:
        extractor.add(msg)
    assert extractor.sensor_noise() == pytest.approx(0.01 / GEO.speed_scale)
    silent = SampleExtractor(GEO)
    for msg in messages:
        if msg.get_type() == "WIND_COV":
            msg.var_horiz = 0.0
        silent.add(msg)
    assert len(silent) == 40 and silent.sensor_noise() == 0.0


# --------------------------------------------------------------------------- properties
FLOAT32 = st.floats(width=32)  # what a MAVLink float field can carry: NaN and inf among them
INT32 = st.integers(-(2**31), 2**31 - 1)
UINT32 = st.integers(0, 2**32 - 1)
UINT64 = st.integers(0, 2**64 - 1)
WIND = st.builds(
    mavlink.MAVLink_wind_cov_message, UINT64, FLOAT32, FLOAT32, FLOAT32, FLOAT32,
    FLOAT32, FLOAT32, FLOAT32, FLOAT32,
)  # fmt: skip
GLOBAL = st.builds(
    mavlink.MAVLink_global_position_int_message,
    UINT32, INT32, INT32, INT32, INT32, *[st.integers(-(2**15), 2**15 - 1)] * 3,
    st.integers(0, 2**16 - 1),
)  # fmt: skip
LOCAL = st.builds(mavlink.MAVLink_local_position_ned_message, UINT32, *[FLOAT32] * 6)


def _from_vehicle(msg):
    msg._header = mavlink.MAVLink_header(msg.id, srcSystem=1, srcComponent=1)
    return msg


@given(st.lists(st.one_of(WIND, GLOBAL, LOCAL), max_size=30), st.booleans())
def test_any_messages_give_finite_samples_and_track(messages, keep_first):
    """Whatever the vehicle sends (NaN winds, latitudes beyond the pole, any stamps), the
    samples and the track are finite, and what was left out is counted."""
    _, good = vehicle_messages(n_wind=6)
    extractor = SampleExtractor(GEO, t0=T0)
    for msg in (good if keep_first else []) + [_from_vehicle(m) for m in messages]:
        extractor.add(msg)
    samples, track = extractor.samples(), extractor.track()
    for array in (samples.t, samples.x, samples.y, samples.u, samples.v, track.t, track.x, track.y):
        assert np.all(np.isfinite(array))
    assert len(samples) + extractor.dropped == len(extractor)
    assert extractor.rejected + len(extractor) + len(extractor._global) + len(
        extractor._local
    ) == len(messages) + (len(good) if keep_first else 0)
    assert np.isfinite(extractor.sensor_noise()) and extractor.sensor_noise() >= 0


@given(st.binary(max_size=400), st.integers(0, 2000))
def test_any_bytes_in_a_log_read_to_the_first_bad_record(tmp_path_factory, junk, cut):
    """A log with junk spliced in reads without an exception, up to the junk."""
    packets, _ = vehicle_messages(n_wind=10)
    data = write_log(tmp_path_factory.getbasetemp(), packets).read_bytes()
    path = tmp_path_factory.getbasetemp() / "junk.tlog"
    path.write_bytes(data[:cut] + junk + data[cut:])
    samples, _ = samples_from_tlog(path, GEO, t0=T0)
    assert len(samples) <= 10 and np.all(np.isfinite(samples.u))


SIDECAR_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=4),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner, max_size=2)
    ),
    max_leaves=6,
)


@given(
    st.dictionaries(
        st.sampled_from(["mode", "via", "start_time", "end_time", "t0", "speedup", "other"]),
        SIDECAR_VALUES,
    )
    | SIDECAR_VALUES
)
def test_any_sidecar_is_read_typed_or_refused_by_name(tmp_path_factory, value):
    from dcs_gcs.errors import DcsError
    from dcs_gcs.link.fly import SIDECAR_KEYS, read_sidecar, sidecar_path

    log = tmp_path_factory.getbasetemp() / "flight.tlog"
    side = sidecar_path(log)
    side.write_text(json.dumps(value))
    try:
        data = read_sidecar(log)
    except DcsError as exc:
        assert str(exc).startswith(f"{side}: ") and "\n" not in str(exc)
        return
    assert set(data) == set(SIDECAR_KEYS)
    for key in ("start_time", "end_time", "t0", "speedup"):
        assert data[key] is None or (isinstance(data[key], float) and math.isfinite(data[key]))
    assert all(data[k] is None or isinstance(data[k], str) for k in ("mode", "via", "aborted"))
    assert data["start_time"] is None or data["start_time"] >= 0


def test_impossible_values_are_left_out_and_counted():
    _, msgs = vehicle_messages(n_wind=10)
    bad = [
        mavlink.MAVLink_wind_cov_message(500_000, math.nan, 1.0, 0, 0.01, 0, 10, 0, 0),
        mavlink.MAVLink_wind_cov_message(600_000, 1.0, math.inf, 0, 0.01, 0, 10, 0, 0),
        mavlink.MAVLink_global_position_int_message(700, 2_000_000_000, 0, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_local_position_ned_message(800, math.nan, 0, 0, 0, 0, 0),
    ]
    extractor = SampleExtractor(GEO, t0=T0)
    for msg in [*msgs, *map(_from_vehicle, bad)]:
        extractor.add(msg)
    assert extractor.rejected == 4 and len(extractor.samples()) == 10
