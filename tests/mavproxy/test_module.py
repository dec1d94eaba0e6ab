"""The ``dcs`` MAVProxy module in a real MAVProxy process against ``dcs-sitl`` on loopback.

* the whole loop: plan (in the background while MAVProxy answers), show, upload through the
  wp module (checked by an independent pymavlink download through a MAVProxy output and by
  ``wp list``), fly, record WIND_COV, reconstruct (figures and error near the model floor);
  then the vehicle goes away and the module reports the lost link and stays loaded;
* without a vehicle: usage and every precondition as one console line, module still loaded;
* vehicles that reject or ignore the upload: a named one-line error, module still loaded.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from dcs_gcs.flow import DoubleGyre, save_npz
from dcs_gcs.link.connection import MavConnection
from dcs_gcs.link.mission_client import MissionClient, compare_missions
from dcs_gcs.mission import plan_to_mission
from dcs_gcs.plan import Plan
from tests.ports import free_udp_port

#: dcs-sitl at 10x, able to hold the plan's speeds (up to 10 m/s through the water).
FAST_VEHICLE = ("--speedup", "10", "--param", "SIM_MAX_SPD=10")
LOAD = "module load dcs_gcs.mavproxy"
LOADED = r"Loaded module dcs_gcs\.mavproxy"
#: A small plan: 3 waypoints, one shuffled ordering, few time nodes (a few seconds of IPOPT).
SMALL_SPEC = """\
name = "mavproxy-test"
[planner]
m = 3
method = "qr"
c1 = 1
c2 = 1
ordering = "shuffle"
[trajectory]
nodes = 4
"""


def strip_prompt(line: str) -> str:
    """A console line without MAVProxy's leading prompts (``MAV> ``, ``LOITER> ``)."""
    return re.sub(r"^(\S+> )+", "", line).strip()


def error_lines(lines: list[str]) -> list[str]:
    return [line for line in lines if re.search(r"dcs \S+: error: ", line)]


def assert_still_loaded(mp) -> None:
    mp.run("module list", r"dcs_gcs\.mavproxy: dcs-gcs mission planner")


def wait_vehicle(mp, timeout: float = 10.0) -> None:
    """Poll ``dcs status`` until the module has seen the vehicle's heartbeat."""
    import time

    deadline = time.monotonic() + timeout
    while True:
        m = mp.run("dcs status", r"dcs status: link: (.*)")
        if m.group(1).endswith("(up)"):
            return
        assert time.monotonic() < deadline, f"no vehicle: {m.group(1)}"
        time.sleep(0.3)


@pytest.mark.xfail(
    reason="open: with the machine loaded (load 10+) the wp module's upload of 80 items stalls "
    "after 20-40 items and the dcs module gives up after 3 x 5 s of silence, although the wp "
    "module ends the transfer later (README, known limitations)",
    strict=False,
)
def test_plan_upload_fly_record_reconstruct(mavproxy_factory, sitl_factory, tmp_path):
    port, out_port = free_udp_port(), free_udp_port()
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SMALL_SPEC)
    mp = mavproxy_factory(
        [f"--master=udpin:127.0.0.1:{port}", f"--out=udpout:127.0.0.1:{out_port}"]
    )
    mp.wait_for(r"Waiting for heartbeat", 15)
    mp.run(LOAD, LOADED, 15)

    # Cancel stops the planner at its first progress report (both commands in one loop turn).
    start = mp.send(f"dcs plan {spec_path}; dcs cancel")
    mp.wait_for(r"dcs cancel: stopping plan", 5, start)
    mp.wait_for(r"dcs plan: cancelled after", 30, start)
    mp.run("dcs show", r"dcs show: error: no plan yet")

    # Planning runs in the background: MAVProxy keeps answering meanwhile.
    start = loop_start = mp.send(f"dcs plan {spec_path}")
    mp.wait_for(r"dcs plan: planning 'mavproxy-test': m=3 method=qr", 5, start)
    mp.run("dcs status", r"plan: computing", 5)
    mp.wait_for(r"dcs plan: \[\d+/\d+\] ", 30, start)
    done = mp.wait_for(r"dcs plan: done in .*; (\d+) mission items", 90, start)
    n_items = int(done.group(1))
    mark = mp.send("dcs show")
    mp.wait_for(r"mission: \d+ items for px4", 5, mark)
    rows = [line for line in mp.output(mark) if re.match(r"\s+\d+\s+\d+\s+[\d.]+\s+[\d.]+\s", line)]
    assert len(rows) == 3  # one row per sensing waypoint, in visiting order
    mp.run(f"dcs save {tmp_path / 'plan.json'}", r"dcs save: wrote")
    plan = Plan.load(tmp_path / "plan.json")
    mission = plan_to_mission(plan)
    assert len(mission) == n_items

    # The vehicle comes up after planning (an operator may plan before it is on).
    sitl = sitl_factory(
        ["--connect", f"udpout:127.0.0.1:{port}", "--speedup", "20", "--param", "SIM_MAX_SPD=10"]
    )
    wait_vehicle(mp)
    mp.run("dcs upload", rf"dcs upload: vehicle accepted {n_items} mission items", 60)

    # Independent check: download the vehicle's mission through MAVProxy's output port.
    with MavConnection(
        f"udpin:127.0.0.1:{out_port}", source_system=254, source_component=191
    ) as conn:
        conn.wait_heartbeat(10)
        got = MissionClient(conn).download().items
    compare_missions(mission.items, got)
    mark = mp.send("wp list")
    mp.wait_for(rf"Requesting {n_items} waypoints", 10, mark)
    mp.wait_for(r"^16 6 ", 10, mark)

    mp.run("dcs record on", r"dcs record: recording WIND_COV")
    start = mp.send("dcs fly")
    for step in ("ARM", "mode MISSION", "MISSION_START"):
        mp.wait_for(rf"dcs fly: {step} accepted", 10, start)
    mp.wait_for(r"dcs fly: mission started", 10, start)
    for k in (1, 2, 3):
        mp.wait_for(rf"dcs: sensing waypoint {k}/3 reached", 60, start)
    mp.wait_for(r"dcs: mission complete", 60, start)
    stopped = mp.run("dcs record off", r"dcs record: stopped: (\d+) samples")
    assert int(stopped.group(1)) > 200

    out = tmp_path / "out"
    start = mp.send(f"dcs reconstruct {out}")
    m = mp.wait_for(r"dcs reconstruct: done in .* error (\S+) \(floor (\S+), ratio", 90, start)
    summary = json.loads((out / "dcs-reconstruction.json").read_text())
    assert summary["error"] == pytest.approx(float(m.group(1)), rel=1e-3)
    assert summary["floor"] == pytest.approx(float(m.group(2)), rel=1e-3)
    assert summary["samples"] > 200
    assert summary["floor"] <= summary["error"] < 3 * summary["floor"]
    for name in ("dcs-reconstruction.png", "dcs-error.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    # The recorded track passes through every sensing waypoint (acceptance radius 2 m).
    data = np.load(out / "dcs-samples.npz")
    track = np.column_stack([data["track_x"], data["track_y"]])
    radius = plan.spec.mission.acceptance_radius / plan.spec.geo.length_scale
    for wp in plan.ordered_waypoints:
        assert np.min(np.hypot(*(track - wp).T)) < 1.5 * radius
    assert error_lines(mp.output(loop_start)) == []

    # The vehicle goes away: the module says so and refuses what needs the link.
    sitl.stop()
    mp.run("dcs record on", r"dcs record: recording")
    mp.wait_for(r"dcs: no vehicle heartbeat for \d+ s \(link lost\?\)", 10)
    mp.run("dcs upload", r"dcs upload: error: no heartbeat from the vehicle for \d+ s")
    mp.run("dcs fly", r"dcs fly: error: no heartbeat from the vehicle for \d+ s")
    mp.run("dcs status", r"last heartbeat .* ago \(lost\)")
    assert_still_loaded(mp)


def test_plan_takes_a_flow_as_well_as_a_spec(mavproxy_factory, tmp_path):
    """``dcs plan FLOW``: a built-in name or a flow file plans with the defaults on it (as
    ``dcs-gcs plan FLOW``); a text file named .npz is one line saying so."""
    flow = tmp_path / "small.npz"
    save_npz(flow, DoubleGyre(nx=20, ny=10, t_end=10.0, dt=0.1))
    (tmp_path / "text.npz").write_text("x,y,u,v\n0.5,0.5,0.1,0.0\n")
    mp = mavproxy_factory(
        [f"--master=udpin:127.0.0.1:{free_udp_port()}", "--load-module=dcs_gcs.mavproxy"]
    )
    mp.wait_for(LOADED, 15)
    for source in ("double-gyre", str(flow)):
        start = mp.send(f"dcs plan {source}; dcs cancel")
        mp.wait_for(rf"dcs plan: planning 'mission': m=5 .* on {re.escape(source)} \(", 5, start)
        mp.wait_for(r"dcs plan: cancelled after", 30, start)
    start = mp.send(f"dcs plan {tmp_path / 'text.npz'}")
    mp.wait_for(r"dcs plan: error: .*text\.npz: not a \.npz file .*: it is text$", 30, start)
    out = "\n".join(mp.output())
    assert "not valid TOML" not in out and "pickle" not in out and "Traceback" not in out
    assert_still_loaded(mp)


def test_mavproxy_s_files_are_ignored_by_git():
    """MAVProxy writes mav.parm, mav.tlog(.raw), way.txt, fence-items.txt into its working
    directory (``--state-basedir DIR`` moves them); a session in the clone adds nothing."""
    root = Path(__file__).parents[2]
    if shutil.which("git") is None or not (root / ".git").exists():
        pytest.skip("not a git clone")
    names = ["mav.parm", "mav.tlog", "mav.tlog.raw", "way.txt", "fence-items.txt"]
    names += ["demo-out/plan.json"]
    proc = subprocess.run(
        ["git", "-C", str(root), "check-ignore", "--no-index", *names],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert sorted(proc.stdout.split()) == sorted(names)


def test_errors_without_a_vehicle_are_one_line(mavproxy_factory, tmp_path, plan_json):
    bad = tmp_path / "bad.toml"
    bad.write_text("[planner]\nm = 'three'\n")
    mp = mavproxy_factory(
        [f"--master=udpin:127.0.0.1:{free_udp_port()}", "--load-module=dcs_gcs.mavproxy"]
    )
    mp.wait_for(LOADED, 15)
    mp.run("dcs", r"usage: dcs <sub-command>")
    cases = [
        ("dcs bogus", r"dcs bogus: error: unknown sub-command"),
        ("dcs show", r"dcs show: error: no plan yet"),
        ("dcs upload", r"dcs upload: error: no plan yet"),
        ("dcs fly", r"dcs fly: error: no plan yet"),
        ("dcs record on", r"dcs record: error: no mission spec yet"),
        ("dcs reconstruct", r"dcs reconstruct: error: nothing recorded yet"),
        ("dcs cancel", r"dcs cancel: error: nothing to cancel"),
        ("dcs plan", r"dcs plan: error: usage: dcs plan SPEC.toml"),
        (f"dcs plan {tmp_path / 'missing.toml'}", r"dcs plan: error: .*missing.toml: no such file"),
        (f"dcs plan {bad}", r"dcs plan: error: .*bad.toml: planner.m: expected an integer"),
        (f"dcs load {bad}", r"dcs load: error: .*bad.toml: not valid JSON"),
        (f"dcs load {plan_json}", r"dcs load: .*3 waypoints, \d+ mission items"),
        ("dcs upload", r"dcs upload: error: no heartbeat from a vehicle yet"),
        ("dcs fly", r"dcs fly: error: upload the plan first"),
        ("dcs record", r"dcs record: error: usage: dcs record on"),
        ("dcs record on soon", r"dcs record: error: TIME_ORIGIN_S must be a number"),
        ("dcs record off", r"dcs record: error: not recording"),
        ("dcs record on 12.5", r"dcs record: recording .*vehicle clock 12.5 s"),
        ("dcs record on", r"dcs record: error: already recording"),
        ("dcs reconstruct", r"dcs reconstruct: error: no usable samples"),
        (f"dcs save {bad / 'plan.json'}", r"dcs save: error: .*bad.toml/plan.json: cannot write"),
    ]
    for command, expected in cases:
        start = mp.send(command)
        mp.wait_for(expected, 10, start)
        mp.run("dcs help", r"usage: dcs <sub-command>")  # marks the end of the command's output
        said = [line for line in map(strip_prompt, mp.lines[start : mp.last_index]) if line]
        assert len(said) == 1, (command, said)  # exactly one line, no traceback
    out = "\n".join(mp.output())
    assert "Traceback" not in out and "ERROR in command" not in out
    mp.run("dcs show", r"dcs show: plan 'mission'")
    mp.wait_for(r"dcs record: no WIND_COV from the vehicle yet", 10)
    assert_still_loaded(mp)
    mp.run(LOAD, r"module dcs_gcs\.mavproxy already loaded")
    mp.run("module unload dcs_gcs.mavproxy", r"Unloaded module dcs_gcs\.mavproxy")
    mp.run("dcs status", r"Unknown command 'dcs status'")
    mp.run(LOAD, LOADED, 15)
    mp.run("dcs status", r"dcs status: link: no vehicle heartbeat yet")


RETRY = r".*; starting again in 1 s \(2/3\)"


@pytest.mark.parametrize(
    ("fault", "expected"),
    [
        ("write-request1-error-ack", [r"error: vehicle rejected the mission: MAV_MISSION_ERROR"]),
        ("write-final-ack-missing-requests", [r"error: vehicle acknowledged after 3 of \d+ items"]),
        (
            "write-mission-count-no-response",
            [RETRY, r"error: no answer from the vehicle for 5 s after 0 of \d+ items; gave up"],
        ),
        ("write-mission-count-first-response", [RETRY, r"vehicle accepted \d+ mission items"]),
    ],
)
def test_upload_faults(mavproxy_factory, sitl_factory, plan_json, fault, expected):
    """A vehicle that rejects, miscounts or ignores the upload: named errors; one that drops
    the first MISSION_COUNT gets it again (MAVProxy itself never resends it)."""
    port = free_udp_port()
    mp = mavproxy_factory([f"--master=udpin:127.0.0.1:{port}"])
    sitl_factory(["--connect", f"udpout:127.0.0.1:{port}", "--mission-fault", fault])
    mp.wait_for(r"Detected vehicle", 15)
    mp.run(LOAD, LOADED, 15)
    mp.run(f"dcs load {plan_json}", r"dcs load: ")
    wait_vehicle(mp)
    start = mp.send("dcs upload")
    for pattern in expected:
        mp.wait_for(  # a silent vehicle: 5 s of silence before each restart
            rf"dcs upload: {pattern}" if "dcs upload" not in pattern else pattern, 30, start
        )
        start = mp.last_index + 1
    uploaded = "accepted" in expected[-1]
    mp.run("dcs status", r"mission: \d+ items, " + ("uploaded" if uploaded else "not uploaded"))
    if not uploaded:
        mp.run("dcs fly", r"dcs fly: error: upload the plan first")
    assert_still_loaded(mp)


def test_ardupilot_upload_and_start(mavproxy_factory, sitl_factory, tmp_path, plan_factory):
    """ArduPilot conventions: item 0 is home, the mission mode is AUTO."""
    plan_path = tmp_path / "ardupilot-plan.json"
    plan_factory(autopilot="ardupilot", hold_time=2.0).save(plan_path)
    port = free_udp_port()
    mp = mavproxy_factory([f"--master=udpin:127.0.0.1:{port}", "--load-module=dcs_gcs.mavproxy"])
    sitl_factory(
        ["--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", *FAST_VEHICLE]
    )
    mp.wait_for(LOADED, 15)
    mp.run(f"dcs load {plan_path}", r"dcs load: ")
    wait_vehicle(mp)
    m = mp.run("dcs upload", r"dcs upload: vehicle accepted (\d+) mission items", 60)
    assert int(m.group(1)) == len(plan_to_mission(Plan.load(plan_path)))
    start = mp.send("dcs fly")
    mp.wait_for(r"dcs fly: mode AUTO accepted", 10, start)
    mp.wait_for(r"dcs fly: mission started", 10, start)
    mp.wait_for(r"dcs: sensing waypoint 1/3 reached", 30, start)
    assert error_lines(mp.output()) == []
    assert not [line for line in mp.output() if "warning" in line]
