"""``dcs-gcs export`` and ``dcs-gcs upload``: files, a real upload, one-line errors."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import socket
from pathlib import Path

import pytest

from dcs_gcs.cli import main
from dcs_gcs.mission import first_difference, plan_to_mission, read_plan, read_wpl
from dcs_gcs.mission.items import MIN_SPACING
from sitl.launcher import SitlProcess

TESTS = Path(__file__).parents[1]


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


link_fixtures = _load(TESTS / "link" / "conftest.py", "link_fixtures")


@pytest.fixture
def plan_dir(tmp_path):
    plan = link_fixtures.make_plan(autopilot="ardupilot", hold_time=1.0)
    plan.save(tmp_path / "plan.json")
    return tmp_path, plan


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_export_both_formats(capsys, plan_dir):
    folder, plan = plan_dir
    code, out, err = run(capsys, "export", folder / "plan.json", "--json")
    assert code == 0 and err == ""
    report = json.loads(out)
    mission = plan_to_mission(plan)
    assert report["items"] == len(mission) and report["sensing"] == mission.sensing_seq
    assert report["files"] == [
        str(folder / "mission.plan"),
        str(folder / "mission.waypoints"),
        str(folder / "mission.fence.waypoints"),
    ]
    for back in (
        read_plan(folder / "mission.plan"),
        read_wpl(folder / "mission.waypoints", "ardupilot"),
    ):
        assert len(back.items) == len(mission)
        assert all(
            first_difference(a, b) is None for a, b in zip(mission.items, back.items, strict=True)
        )
    fence = read_plan(folder / "mission.plan").fence
    assert [p.name for p in fence.polygons] == ["inclusion 1"]  # the domain, no keep-outs
    assert report["fence"] == 4


def test_export_one_format_to_a_named_file(capsys, plan_dir, tmp_path):
    folder, _ = plan_dir
    out_file = tmp_path / "out" / "survey.waypoints"
    code, out, _ = run(capsys, "export", folder, "--format", "wpl", "-o", out_file)
    assert code == 0 and out_file.exists() and not out_file.with_suffix(".plan").exists()
    assert f"wrote {out_file}" in out


def test_export_bad_plans_are_one_line_exit_2(capsys, tmp_path):
    code, out, err = run(capsys, "export", tmp_path / "nope.json")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("dcs-gcs export: error: ") and "no such file" in err
    broken = tmp_path / "plan.json"
    broken.write_text('{"schema_version": 1,')
    code, _, err = run(capsys, "export", broken)
    assert code == 2 and err.count("\n") == 1 and "not valid JSON" in err


def test_upload_to_mavsdk_vehicle(capsys, plan_dir):
    folder, plan = plan_dir
    vehicle = link_fixtures.MavsdkVehicle()
    try:
        code, out, err = run(
            capsys,
            "upload",
            folder / "plan.json",
            "--connect",
            vehicle.url,
            "--json",
            "--timeout",
            "10",
        )
    finally:
        vehicle.stop()
    assert code == 0, err
    report = json.loads(out)
    assert report["items"] == len(plan_to_mission(plan)) and report["verified"] is True
    assert 0 < report["seconds"] < 5 and report["via"] == "pymavlink"


@pytest.mark.parametrize(
    "extra, code, message",
    [
        ([], 3, "no heartbeat from system 1 component 1"),
        (["--target", "1:x"], 2, "argument --target: target '1:x': expected SYS[:COMP]"),
        (["--signing-key", "123"], 2, "argument --signing-key: signing key must be 64 hex"),
    ],
)
def test_upload_link_problems_are_one_line(capsys, plan_dir, extra, code, message):
    """No vehicle is a link failure (3); a bad target or key is bad input (2)."""
    folder, _ = plan_dir
    port = link_fixtures.free_udp_port()
    argv = ["upload", folder, "--connect", f"udpout:127.0.0.1:{port}", "--timeout", "0.3", *extra]
    got, out, err = run(capsys, *argv)
    assert got == code and out == "" and err.count("\n") == 1
    assert err.startswith("dcs-gcs upload: error: ") and message in err


def test_upload_bad_url_and_unknown_backend(capsys, plan_dir):
    folder, _ = plan_dir
    code, _, err = run(capsys, "upload", folder, "--connect", "udp-somewhere")
    assert code == 2 and "argument --connect: 'udp-somewhere' is not a connection URL" in err
    code, _, err = run(
        capsys, "upload", folder, "--connect", "udpout:127.0.0.1:9", "--via", "carrier-pigeon"
    )
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("dcs-gcs upload: error: argument --via: invalid choice")


@pytest.fixture
def huge_plan(tmp_path):
    """A plan whose path at the smallest spacing needs more than 65 535 mission items."""
    plan = link_fixtures.make_plan(spacing=MIN_SPACING)
    plan.spec.geo = dataclasses.replace(plan.spec.geo, length_scale=2e4)  # about 70 km
    plan.save(tmp_path / "plan.json")
    return tmp_path


def test_mission_size_and_spacing_are_checked_before_anything_is_written(capsys, huge_plan):
    code, out, err = run(capsys, "export", huge_plan)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "mission.spacing = 0.5 m gives" in err and "more than MAVLink's 65535" in err
    assert str(huge_plan / "plan.json") in err  # names the file
    assert list(huge_plan.iterdir()) == [huge_plan / "plan.json"]  # nothing written
    link_fixtures.make_plan().save(huge_plan / "close.json")
    data = json.loads((huge_plan / "close.json").read_text())
    data["spec"]["mission"]["spacing"] = 0.1  # below what a plan may say (the spec's rule)
    (huge_plan / "close.json").write_text(json.dumps(data))
    code, _, err = run(capsys, "export", huge_plan / "close.json")
    assert code == 2 and err.count("\n") == 1
    assert "mission.spacing must be a number from 0.5 to 100000 m, got 0.1" in err


def test_a_too_big_mission_is_not_sent(capsys, huge_plan):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle:  # would see any packet
        vehicle.bind(("127.0.0.1", 0))
        vehicle.setblocking(False)
        url = f"udpout:127.0.0.1:{vehicle.getsockname()[1]}"
        code, out, err = run(capsys, "upload", huge_plan, "--connect", url, "--timeout", "5")
        assert code == 2 and out == "" and "more than MAVLink's 65535" in err
        with pytest.raises(BlockingIOError):
            vehicle.recvfrom(65535)  # not even a heartbeat went out


def test_an_accepted_upload_whose_check_fails_is_a_warning(capsys, plan_dir):
    """After read faults the vehicle holds the new mission: exit 0, a warning naming why
    it could not be checked, ``verified`` false with the reason in the JSON."""
    folder, plan = plan_dir
    fault = ["--mission-fault", "read-request0-no-response"]
    sitl = SitlProcess(
        ["--connect", "udpin:127.0.0.1:0", "--speedup", "10", "--autopilot", "ardupilot", *fault]
    )
    with sitl:
        argv = ["upload", folder, "--connect", sitl.gcs_url, "--json", "--timeout", "10"]
        code, out, err = run(capsys, *argv)
    assert code == 0, err
    report = json.loads(out)
    assert report["verified"] is False and "MISSION_ITEM_INT" in report["verify_error"]
    assert report["items"] == len(plan_to_mission(plan))
    assert err.startswith("dcs-gcs upload: warning: the vehicle accepted the mission")
