"""The geofence on the wire against ``dcs-sitl``: uploaded by pymavlink and read back by
MAVSDK and the other way round, MAVSDK's own QGC importer on our ``.plan``, the CLI's
upload, and a mission across a keep-out: refused before upload, and, forced through, met by
the vehicle's fence action."""

from __future__ import annotations

import json
import time

import pytest

from dcs_gcs.cli import main
from dcs_gcs.link.commands import PymavlinkControl
from dcs_gcs.link.connection import connect, mavlink
from dcs_gcs.link.mavsdk_backend import MavsdkLink, from_mavsdk
from dcs_gcs.link.mission_client import MissionClient, compare_missions
from dcs_gcs.mission import FenceViolation, plan_to_mission, write_plan
from dcs_gcs.mission.fence import plan_fence, prepare_mission
from sitl.launcher import SitlProcess

FENCE = mavlink.MAV_MISSION_TYPE_FENCE
#: A box the synthetic plan (through (0.5, 0.8) and (1.0, 0.3)) does not touch.
CLEAR_BOX = [1.7, 1.9, 0.1, 0.3]
#: A band the synthetic plan crosses.
CROSSED_BAND = [0.7, 0.8, 0.0, 1.0]


@pytest.fixture
def sitl():
    """``start(*args) -> (url, process)``: dcs-sitl children at x10, stopped by pid."""
    started: list[SitlProcess] = []

    def start(*args: str):
        proc = SitlProcess(["--connect", "udpin:127.0.0.1:0", "--speedup", "10", *args])
        started.append(proc.start())
        return proc.gcs_url, proc

    try:
        yield start
    finally:
        for proc in started:
            proc.stop()


def fenced_plan(plan_factory, box):
    plan = plan_factory()
    plan.spec.planner.keep_out = [box]
    return plan


def test_pymavlink_upload_read_back_by_mavsdk(sitl, plan_factory):
    fence = plan_fence(fenced_plan(plan_factory, CLEAR_BOX)).items()
    url, _ = sitl()
    with connect(url, timeout=10.0) as conn:
        assert MissionClient(conn).upload(fence, mission_type=FENCE).verified
    with MavsdkLink(url, timeout=10.0) as link:
        got = [from_mavsdk(raw) for raw in link.mission.download_geofence()]
    compare_missions(fence, got)
    assert {g.mission_type for g in got} == {FENCE}


def test_mavsdk_upload_read_back_by_pymavlink_and_mavsdk_reads_our_plan_file(
    sitl, plan_factory, tmp_path
):
    mission, _ = prepare_mission(fenced_plan(plan_factory, CLEAR_BOX))
    fence = mission.fence.items()
    url, _ = sitl()
    path = write_plan(tmp_path / "m.plan", mission)
    with MavsdkLink(url, timeout=10.0) as link:
        result = link.upload_fence(fence)
        imported = link.mission.import_qgroundcontrol_mission(str(path))
    assert result.verified and result.items == 8
    with connect(url, timeout=10.0) as conn:
        compare_missions(fence, MissionClient(conn).download(mission_type=FENCE).items)
    # MAVSDK's QGC importer (an independent reader of .plan) finds the same fence
    got = [(it.command, it.x, it.y, int(it.param1)) for it in imported.geofence_items]
    assert got == [(it.command, it.x, it.y, int(it.param1)) for it in fence]
    assert len(imported.mission_items) == len(mission)


def test_cli_upload_sends_the_fence_first(sitl, plan_factory, tmp_path, capsys):
    fenced_plan(plan_factory, CLEAR_BOX).save(tmp_path / "plan.json")
    url, _ = sitl()
    assert main(["upload", str(tmp_path), "--connect", url, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["verified"] and report["fence"]["verified"] and report["fence"]["items"] == 8


def test_a_mission_across_a_keep_out_is_refused_and_forced_through_meets_the_fence(
    sitl, plan_factory, tmp_path, capsys
):
    plan = fenced_plan(plan_factory, CROSSED_BAND)
    plan.save(tmp_path / "plan.json")
    url, _ = sitl("--param", "SIM_MAX_SPD=10")
    for command in (["upload"], ["fly", "--yes"]):
        code = main([*command, str(tmp_path), "--connect", url])
        err = capsys.readouterr().err
        assert code == 4 and "enters keep-out 1 by" in err and err.count("\n") == 1
    with connect(url, timeout=10.0) as conn:
        client = MissionClient(conn)
        assert client.download().items == []  # nothing was uploaded
        with pytest.raises(FenceViolation):
            prepare_mission(plan)
        # forced: the fence and the mission straight to the vehicle, no checks
        assert client.upload(plan_fence(plan).items(), mission_type=FENCE).verified
        assert client.upload(plan_to_mission(plan).items).verified
        texts = []
        with conn.subscribe(["STATUSTEXT", "HEARTBEAT"]) as sub:
            control = PymavlinkControl(conn)
            control.arm()
            control.start_mission()
            deadline = time.monotonic() + 30  # the band is 50 m along the path: ~2 s at x10
            mode = None
            while time.monotonic() < deadline:
                msg = sub.get(0.5)
                if msg is None or msg.get_srcSystem() != 1:
                    continue
                if msg.get_type() == "STATUSTEXT":
                    texts.append(msg.text)
                elif texts and any("Geofence breach" in t for t in texts):
                    mode = msg.custom_mode
                    if mode == 0x03040000:  # PX4 HOLD
                        break
        assert "Geofence breach: exclusion items 4-7: Hold" in texts, texts
        assert mode == 0x03040000


def test_fly_stops_with_the_reason_when_a_low_battery_sends_the_vehicle_home(sitl, plan_factory):
    from dcs_gcs.link.fly import MissionInterrupted, fly

    # 1 Wh at 16 %: LOW (15 %) after about 0.01 Wh, a few seconds into the mission
    url, _ = sitl("--param", "SIM_MAX_SPD=10", "--param", "SIM_BAT_CAP=1", "--param",
                  "SIM_BAT_START=0.16")  # fmt: skip
    with pytest.raises(MissionInterrupted) as err:
        fly(plan_factory(), url, timeout=10.0)
    text = str(err.value)
    assert "the vehicle left the mission at item" in text and "is in RTL" in text
    assert "Low battery: 15% left: RTL" in text
    assert err.value.exit_code == 3
