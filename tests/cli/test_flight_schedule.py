"""The flow clock from the command line: ``dcs-sitl`` + ``upload`` + ``fly`` start on the
plan's flow time; late, early and re-timed starts; a flow with absolute times; and what
``reconstruct`` says of a late flight. Real ``dcs-sitl`` processes on loopback."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from dcs_gcs.cli import main
from dcs_gcs.cli.flight_cmds import _reviewed_plan
from dcs_gcs.flow import DoubleGyre, save_npz
from dcs_gcs.link.fly import flown_plan_path, sidecar_path
from dcs_gcs.link.tlog import read_tlog
from dcs_gcs.plan import Plan
from sitl.launcher import SitlProcess

TESTS = Path(__file__).parents[1]
SHORT = np.array([[0.1, 0.1], [0.35, 0.3], [0.6, 0.2]])
VEHICLE = ("--param", "SIM_MAX_SPD=10")


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


make_plan = _load(TESTS / "mission" / "conftest.py", "mission_fixtures_schedule").make_plan


@pytest.fixture(scope="module")
def small_flow(tmp_path_factory) -> Path:
    """A coarse gridded double gyre (fast references) over flow time 0-20."""
    path = tmp_path_factory.mktemp("flow") / "F.npz"
    save_npz(path, DoubleGyre(nx=21, ny=11, t_end=20.0, dt=0.1))
    return path


def small_plan(flow: Path) -> Plan:
    plan = make_plan(points=SHORT)
    plan.spec.flow.source = str(flow)
    return plan


@pytest.fixture
def sitl(small_flow):
    """``sitl(*args, flow=...)``: a ``dcs-sitl`` at x10 able to fly the plans (in the small
    gridded gyre unless ``flow`` says), listening on a port it picks; its GCS URL. Stopped
    at the end."""
    started: list[SitlProcess] = []

    def start(*args: str, speedup: str = "10", flow: str | Path = small_flow) -> str:
        argv = ["--connect", "udpin:127.0.0.1:0", "--speedup", speedup, *VEHICLE]
        argv += ["--flow", str(flow), *args]
        started.append(SitlProcess(argv).start())
        return started[-1].gcs_url

    yield start
    for proc in started:
        proc.stop()


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _within_tolerance(report: dict, tolerance: float = 5.0) -> dict:
    """The first sensing waypoint's arrival, checked against the plan's schedule."""
    first = report["arrivals"][0]
    assert first["waypoint"] == 1 and abs(first["behind"]) <= tolerance, first
    return first


def test_cli_start_on_the_plans_flow_time(sitl, small_flow, capsys, tmp_path):
    """Scenario 1: ``dcs-sitl --flow F.npz --speedup 10``, then ``upload``, then ``fly``:
    the vehicle waits with its flow clock at t0 while uploads come and go."""
    plan = small_plan(small_flow)
    plan.save(tmp_path / "plan.json")
    url = sitl()
    code, _, _ = run(capsys, "upload", tmp_path, "--connect", url)
    assert code == 0
    code, out, err = run(capsys, "fly", tmp_path, "--connect", url, "--yes", "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["schedule"]["action"] == "on time"
    assert report["schedule"]["check"]["source"] == "vehicle"
    assert report["schedule"]["check"]["held"] is True
    first = _within_tolerance(report)
    f0, f1 = report["flow_window"]
    assert abs(f0 - plan.window[0]) * 10.0 <= 5.0 and f1 > first["actual"]
    side = json.loads(sidecar_path(tmp_path / "flight.tlog").read_text())
    assert side["flow_clock"]["mapping"] == "vehicle" and side["arrivals"][0] == first
    assert side["epoch"] and side["flow_clock"]["epoch_source"] == "operator"
    # the log carries the vehicle's flow clock
    names = {
        m.name.rstrip("\x00")
        for _, m in read_tlog(tmp_path / "flight.tlog")
        if m.get_type() == "NAMED_VALUE_FLOAT"
    }
    assert {"FLOW_T", "FLOW_RATE"} <= names


def test_a_late_start_is_refused_flown_when_asked_and_flagged(sitl, small_flow, capsys, tmp_path):
    plan = small_plan(small_flow)
    plan.save(tmp_path / "plan.json")
    url = sitl("--flow-clock", "free", "--flow-t0", "1.5")  # 15 s late at its boot already
    code, out, err = run(capsys, "fly", tmp_path, "--connect", url, "--yes")
    assert code == 4 and out == ""
    assert "off schedule: flow time at the start" in err and "s late (tolerance 5 s)" in err
    assert "refused (nothing started): re-time the plan" in err
    sent = {m.get_type() for _, m in read_tlog(tmp_path / "flight.tlog") if m.get_srcSystem() != 1}
    assert "MISSION_COUNT" not in sent and "COMMAND_LONG" in sent  # only the clock request

    log = tmp_path / "late.tlog"
    code, out, err = run(
        capsys, "fly", tmp_path, "--connect", url, "--yes", "--off-schedule", "go", "--log", log
    )
    assert code == 0, err
    assert "flying off schedule as asked" in err
    assert "start: OFF SCHEDULE:" in out and "s late, flown anyway" in out
    code, out, err = run(capsys, "reconstruct", log, "--plan", tmp_path)
    assert code == 0, err
    # most of the flight flew after the plan's window: said, with both windows
    line = next(x for x in out.splitlines() if x.startswith("warning: ") and "outside" in x)
    share = int(line.split("samples (")[1].split(" %")[0])
    assert share > 50 and "the trajectory was optimised for another flow time" in line
    flown = next(x for x in out.splitlines() if x.startswith("flow time: flight "))
    first = float(flown.split("flight ")[1].split("-")[0])
    assert first > plan.window[0] + 0.5
    assert f"plan {plan.window[0]:.6g}-{plan.window[1]:.6g}" in flown
    assert "(the vehicle's flow clock)" in flown
    code, _, err = run(capsys, "reconstruct", tmp_path / "flight.tlog")  # no flown plan named
    assert code == 2 and "the log names no flown plan: give --plan" in err


def test_an_early_start_waits_for_the_scheduled_time(sitl, small_flow, capsys, tmp_path):
    make_plan(points=SHORT).save(tmp_path / "plan.json")  # the analytic gyre: no record start
    url = sitl("--flow-clock", "free", "--flow-t0", "-2.0", flow="double-gyre")  # 20 s early
    code, out, err = run(
        capsys, "fly", tmp_path, "--connect", url, "--yes", "--off-schedule", "wait", "--json"
    )
    assert code == 0, err
    report = json.loads(out)
    assert report["schedule"]["action"] == "wait"
    at_start = report["schedule"]["at_start"]  # checked again at the start, after the wait
    assert at_start["on_time"] and abs(at_start["offset"]) <= 5.0
    assert "s early: waited for the scheduled start" not in out  # --json: no text
    # a free clock lets the disarmed boat drift while it waits: it gets back to its start
    # item late, and the arrival says by how much
    assert report["arrivals"] and report["arrivals"][0]["behind"] > -5.0


def test_re_timing_to_the_vehicles_held_time(sitl, capsys, tmp_path):
    """Re-timing solves the plan's NLP again (the analytic gyre: its SX problem)."""
    plan = make_plan(points=SHORT)
    plan.save(tmp_path / "plan.json")
    url = sitl("--flow-t0", "2.0", flow="double-gyre")  # held 20 s after the plan's t0
    code, out, err = run(
        capsys, "fly", tmp_path, "--connect", url, "--yes", "--off-schedule", "retime", "--json"
    )
    assert code == 0, err
    assert "re-timing the plan from t0 = 0 to 2" in err and "re-timed in" in err
    report = json.loads(out)
    retimed = report["schedule"]["retimed"]
    assert report["schedule"]["action"] == "retime" and retimed["to_t0"] == 2.0
    costs = retimed["costs"]
    assert all(np.isfinite(costs[k]) and costs[k] > 0 for k in "DFJ")
    first = _within_tolerance(report)
    flown = Plan.load(flown_plan_path(tmp_path / "flight.tlog"))
    assert flown.window[0] == 2.0 and first["planned"] == pytest.approx(flown.schedule[1])
    assert flown.solver["retimed_from"] == 0.0 and flown.orderings[0].source == "retime"
    assert np.allclose(flown.ordered_waypoints, plan.ordered_waypoints)
    # reconstruct reviews it against the plan it flew (named by the sidecar), or says so
    chosen, note = _reviewed_plan(str(tmp_path / "flight.tlog"), None)
    assert chosen.window[0] == 2.0 and "the re-timed plan the flight flew (t0 = 2)" in note
    chosen, note = _reviewed_plan(str(tmp_path / "flight.tlog"), str(tmp_path))
    assert chosen.window[0] == 0.0 and "the flight flew a plan re-timed to t0 = 2" in note


def test_a_second_flight_on_a_used_vehicle_is_late(sitl, small_flow, capsys, tmp_path):
    """The flow clock runs once a flight has started it: the next flight is off schedule."""
    small_plan(small_flow).save(tmp_path / "plan.json")
    url = sitl()
    assert run(capsys, "fly", tmp_path, "--connect", url, "--yes")[0] == 0
    code, _, err = run(capsys, "fly", tmp_path, "--connect", url, "--yes")
    assert code == 4 and "s late" in err and "not started" not in err
