"""The geofence through MAVProxy against ``dcs-sitl``: ``dcs fence`` (the plan's fence handed
to MAVProxy's fence module) and ``fence load`` of the exported fence file, each read back
independently (our pymavlink client through a MAVProxy output, and MAVProxy's ``fence
list``); the vehicle's fence health as MAVProxy reports it (no "fence breach" at connect)."""

from __future__ import annotations

import time

from dcs_gcs.link.connection import MavConnection
from dcs_gcs.link.mission_client import MissionClient, compare_missions
from dcs_gcs.mission import write_fence_wpl
from dcs_gcs.mission.fence import prepare_mission
from dcs_gcs.plan import Plan
from tests.ports import free_udp_port

FENCE = 1  # MAV_MISSION_TYPE_FENCE
LOAD = "module load dcs_gcs.mavproxy"


def download_fence(out_port: int) -> list:
    """The vehicle's fence items, downloaded by our client through MAVProxy's output."""
    with MavConnection(
        f"udpin:127.0.0.1:{out_port}", source_system=254, source_component=191
    ) as conn:
        conn.wait_heartbeat(10)
        return MissionClient(conn).download(mission_type=FENCE).items


def wait_vehicle(mp, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not mp.run("dcs status", r"dcs status: link: (.*)").group(1).endswith("(up)"):
        assert time.monotonic() < deadline, "no vehicle"
        time.sleep(0.3)


def test_fence_through_mavproxy_is_read_back_and_reported_healthy(
    mavproxy_factory, sitl_factory, tmp_path, plan_json
):
    plan = Plan.load(plan_json)
    plan.spec.planner.keep_out = [[1.7, 1.9, 0.1, 0.3]]  # off the synthetic plan's path
    plan.save(plan_json)
    mission, _ = prepare_mission(plan)
    fence = mission.fence.items()
    assert len(fence) == 8
    port, out_port = free_udp_port(), free_udp_port()
    mp = mavproxy_factory(
        [f"--master=udpin:127.0.0.1:{port}", f"--out=udpout:127.0.0.1:{out_port}"]
    )
    mp.wait_for(r"Waiting for heartbeat", 15)
    mp.run(LOAD, r"Loaded module dcs_gcs\.mavproxy", 15)
    sitl_factory(["--connect", f"udpout:127.0.0.1:{port}", "--speedup", "5"])
    wait_vehicle(mp)
    mp.run(f"dcs load {plan_json}", r"dcs load: ")

    # 1. dcs fence: through MAVProxy's fence module, bit for bit
    mark = mp.send("dcs fence")
    mp.wait_for(r"dcs fence: sending 8 fence items \(fence: 1 inclusion and 1 exclusion", 5, mark)
    mp.wait_for(r"Loaded 8 fence items", 15, mark)
    compare_missions(fence, download_fence(out_port))
    mp.wait_for(r"fence present", 10, mark)  # SYS_STATUS: present, enabled, healthy
    mp.wait_for(r"fence enabled", 10, mark)
    mark = mp.send("fence list")
    mp.wait_for(r"Requesting 8 fence items", 10, mark)
    listed = mp.wait_for(r"^5002 0 (-?[\d.]+) (-?[\d.]+) ", 10, mark)  # an exclusion vertex
    assert abs(float(listed.group(1)) * 1e7 - fence[4].x) < 1

    # 2. fence load of the exported file (MAVProxy parses the degrees itself)
    path = write_fence_wpl(tmp_path / "mission.fence.waypoints", mission.fence)
    mark = mp.send(f"fence load {path}")
    mp.wait_for(r"Loaded 8 fence items", 15, mark)
    got = download_fence(out_port)
    assert [(g.command, g.param1) for g in got] == [(f.command, f.param1) for f in fence]
    assert max(abs(g.x - f.x) + abs(g.y - f.y) for g, f in zip(got, fence, strict=True)) <= 2

    assert not any("fence breach" in line for line in mp.output())
