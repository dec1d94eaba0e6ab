"""``fly`` against the built-in SITL: both modes through both backends, recorded to a log
pymavlink's own tools read, nothing left running, the flight start found in the log; a
vehicle that stops answering; signing; refusals."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest
from pymavlink import mavutil

from dcs_gcs.errors import LinkError
from dcs_gcs.link.commands import is_mode
from dcs_gcs.link.connection import NoHeartbeat
from dcs_gcs.link.fly import flight_start, fly, sidecar_path
from dcs_gcs.link.mavsdk_backend import MavsdkUnsupported
from dcs_gcs.link.offboard import VehicleLost
from dcs_gcs.link.tlog import read_tlog
from tests.timing import LATE

SPEEDUP = 10.0
SHORT = np.array([[0.1, 0.1], [0.3, 0.3], [0.5, 0.25]])
KEY = "5a" * 32


def python_threads() -> set:
    """Python's threads, without its placeholders for foreign threads that called into it
    (MAVSDK's C++ threads; Python 3.11 never forgets those)."""
    return {t for t in threading.enumerate() if type(t).__name__ != "_DummyThread"}


def os_threads() -> int:
    """Threads of this process as the OS counts them (MAVSDK's included)."""
    return len(os.listdir("/proc/self/task")) if os.path.isdir("/proc/self/task") else 0


def vehicle_heartbeats(log) -> list:
    return [m for _, m in read_tlog(log) if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]


@pytest.mark.parametrize("via", ["pymavlink", "mavsdk"])
@pytest.mark.parametrize("mode", ["mission", "offboard"])
def test_fly(flight_sitl, plan_factory, tmp_path, mode, via):
    plan = plan_factory(points=SHORT, spacing=10.0)
    proc = flight_sitl(speedup=SPEEDUP)
    log = tmp_path / "flight.tlog"
    seen = []
    threads, tasks = python_threads(), os_threads()
    result = fly(
        plan, proc.gcs_url, mode=mode, via=via, log=log, progress=lambda *a: seen.append(a)
    )
    time.sleep(0.1)
    assert python_threads() <= threads and os_threads() <= tasks  # nothing left running
    assert (result.mode, result.via, result.aborted) == (mode, via, None)
    assert 0.5 * SPEEDUP < result.speedup < 1.05 * SPEEDUP  # a busy SITL slips, never gains
    planned = float(plan.spec.geo.to_seconds(plan.trajectory.duration))
    flown = result.end_time - result.start_time
    if mode == "mission":
        assert result.upload["verified"] and result.reached == result.items > 5
        assert any(label.startswith("upload:") for *_, label in seen)
        assert flown == pytest.approx(planned, rel=0.3)
        assert result.offset_mean < 10.0
    else:
        assert result.states[-1] == "Done" and result.offboard["setpoints"] > 0
        assert flown == pytest.approx(planned, abs=0.1)
        assert result.offset_mean < 3.0  # a stall of the machine shows in the max, not here
    assert seen[-1][0] == seen[-1][1]  # the last stage ran to the end
    # the log: every message in and out, readable by pymavlink's own reader
    ours = [m for _, m in read_tlog(log)]
    theirs = mavutil.mavlink_connection(str(log), dialect="common")
    count = 0
    while theirs.recv_match() is not None:
        count += 1
    assert count == len(ours) > 500
    senders = {m.get_srcSystem() for m in ours if m.get_type() == "COMMAND_LONG"}
    assert senders == {245 if via == "mavsdk" else 255}  # every command from the backend
    assert len([m for m in ours if m.get_type() == "WIND_COV"]) >= len(result.samples) > 100
    assert is_mode(vehicle_heartbeats(log)[-1], "hold")  # left in HOLD
    assert flight_start(log) == result.start_time  # from LOG.json
    sidecar_path(log).unlink()  # from the log alone: the vehicle stamp taken live, or the
    # one before (MAVSDK's setpoints carry its own clock): 10 Hz, and the reader may lag
    assert flight_start(log) == pytest.approx(result.start_time, abs=0.5)  # 50 ms wall


def test_vehicle_that_stops_answering(flight_sitl, plan_factory, tmp_path):
    plan = plan_factory(points=SHORT, spacing=10.0)
    proc = flight_sitl()
    log = tmp_path / "lost.tlog"
    killed = []

    def progress(done, total, label):
        if label.startswith("mission") and done >= 2 and not killed:
            proc.stop()
            killed.append(time.monotonic())

    with pytest.raises(
        VehicleLost, match=r"udpout:127\.0\.0\.1:\d+: no heartbeat from vehicle 1:1"
    ):
        fly(plan, proc.gcs_url, log=log, progress=progress)
    assert time.monotonic() - killed[0] < 3.0 + 1.5 + LATE  # heartbeat timeout + a HOLD try
    records = [m for _, m in read_tlog(log)]  # the log is kept, complete
    assert sum(m.get_type() == "MISSION_ITEM_REACHED" for m in records) >= 2
    assert sidecar_path(log).is_file()


def test_operator_stop_leaves_the_vehicle_in_hold(flight_sitl, plan_factory, tmp_path):
    plan = plan_factory(points=SHORT, spacing=10.0)
    stop = threading.Event()

    def progress(done, total, label):
        if label.startswith("mission") and done >= 3:
            stop.set()

    log = tmp_path / "stop.tlog"
    result = fly(plan, flight_sitl().gcs_url, log=log, progress=progress, stop_event=stop)
    assert result.aborted == "stopped by the operator" and result.reached < result.items
    assert is_mode(vehicle_heartbeats(log)[-1], "hold")


def test_ardupilot_mission_via_mavsdk(flight_sitl, plan_factory):
    plan = plan_factory(points=SHORT, spacing=10.0, autopilot="ardupilot")
    result = fly(plan, flight_sitl("--autopilot", "ardupilot").gcs_url, via="mavsdk")
    assert result.upload["verified"] and result.reached == result.items
    assert result.offset_mean < 10.0


def test_signing(flight_sitl, plan_factory):
    plan = plan_factory(points=SHORT[:2], spacing=10.0)
    proc = flight_sitl("--signing-key", KEY)
    with pytest.raises(NoHeartbeat):
        fly(plan, proc.gcs_url, signing_key="a5" * 32, timeout=1.0)
    result = fly(plan, proc.gcs_url, signing_key=KEY)
    assert result.upload["verified"] and result.reached == result.items


def test_bad_requests_are_refused(flight_sitl, plan_factory):
    plan = plan_factory(points=SHORT[:2], spacing=10.0)
    with pytest.raises(ValueError, match="mode"):
        fly(plan, "udpout:127.0.0.1:9", mode="loiter")
    with pytest.raises(MavsdkUnsupported, match="signing"):
        fly(plan, "udpout:127.0.0.1:9", via="mavsdk", signing_key=KEY)
    proc = flight_sitl("--autopilot", "ardupilot")
    with pytest.raises(LinkError, match="for px4 but the vehicle is ArduPilot"):
        fly(plan, proc.gcs_url)


def _px4_heartbeat(main_mode: int, sub_mode: int = 0):
    from dcs_gcs.link.connection import mavlink
    from sitl.modes import px4_custom_mode

    msg = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SURFACE_BOAT,
        mavlink.MAV_AUTOPILOT_PX4,
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
        px4_custom_mode(main_mode, sub_mode),
        mavlink.MAV_STATE_ACTIVE,
        3,
    )
    msg._header = mavlink.MAVLink_header(0, srcSystem=1, srcComponent=1)
    return msg


@pytest.mark.parametrize("seen_in_mission", [True, False])
def test_a_failsafe_between_two_heartbeats_is_seen(seen_in_mission):
    """PX4 modes: AUTO.LOITER (4, 3) before the start, AUTO.MISSION (4, 4), AUTO.RTL (4, 5).
    A low battery can send the vehicle home before any heartbeat showed its mission mode."""
    from types import SimpleNamespace

    from dcs_gcs.link.fly import _MissionWatch

    watch = _MissionWatch(SimpleNamespace(target=(1, 1)), start_seq=0)
    loiter, rtl = _px4_heartbeat(4, 3), _px4_heartbeat(4, 5)
    watch.mode_before = mavutil.mode_string_v10(loiter)
    watch.started = True
    watch(loiter)  # sent before the start, read after it: not a departure
    assert watch.left is None
    if seen_in_mission:
        watch(_px4_heartbeat(4, 4))
        assert watch.in_mission and watch.left is None
    watch(rtl)
    assert watch.left == mavutil.mode_string_v10(rtl) == "RTL"
