"""Link-guarding timeouts of a free-running vehicle: wall clock by default, sim time on request."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl.launcher import start_vehicle
from sitl.vehicle import SitlConfig
from tests.sitl.helpers import Gcs

SPEEDUP = 20.0
ANSWER_DELAY = 0.1  # wall seconds a slow ground station takes per item: 2 s of sim time


def _slow_upload(link_clock: str) -> int:
    """Upload 3 items answering each request after ANSWER_DELAY; the final ACK's type."""
    gcs = Gcs()
    config = SitlConfig(
        connect=f"udpout:127.0.0.1:{gcs.port}", speedup=SPEEDUP, link_clock=link_clock
    )
    vehicle = start_vehicle(config)
    try:
        gcs.target = ("127.0.0.1", vehicle.local_address[1])
        gcs.send(mavlink.MAVLink_mission_count_message(1, 1, 3, 0))
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            for ack in gcs.take("MISSION_ACK"):
                return ack.type
            for request in gcs.take("MISSION_REQUEST_INT"):
                time.sleep(ANSWER_DELAY)
                gcs.send(
                    mavlink.MAVLink_mission_item_int_message(
                        1,
                        1,
                        request.seq,
                        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                        mavlink.MAV_CMD_NAV_WAYPOINT,
                        0,
                        1,
                        0,
                        2,
                        0,
                        0,
                        212850000 + request.seq,
                        -1578400000,
                        10,
                        0,
                    )
                )
            time.sleep(0.005)
        pytest.fail("no final MISSION_ACK within 5 s")
    finally:
        vehicle.stop()
        gcs.close()


def test_wall_clock_link_timeouts_serve_a_real_time_client_at_any_speedup():
    assert _slow_upload("wall") == mavlink.MAV_MISSION_ACCEPTED


def test_sim_clock_link_timeouts_scale_with_the_speedup():
    # 250 ms of item timeout is 12.5 ms of wall time at 20x: the vehicle cancels.
    assert _slow_upload("sim") == mavlink.MAV_MISSION_OPERATION_CANCELLED
