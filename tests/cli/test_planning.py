"""``dcs-gcs plan`` and ``dcs-gcs sweep``: the done-when checks on the saved plan, JSON keys,
figures, one-line errors.

One full ``plan`` run (the issue's command) is shared by several tests.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest

from dcs_gcs.analysis import Reference
from dcs_gcs.cli import main
from dcs_gcs.flow import DoubleGyre
from dcs_gcs.plan import Plan
from dcs_gcs.spec import MissionSpec

RUN = "import sys; from dcs_gcs.cli import main; sys.exit(main())"


def dcs_gcs(*argv, timeout=300):
    return subprocess.run(
        [sys.executable, "-c", RUN, *map(str, argv)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


#: The module's plan (m = 5, 10 orderings, with figures) takes about 45 s of CPU.
pytestmark = pytest.mark.timeout(420)


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan")
    proc = dcs_gcs("plan", "--flow", "double-gyre", "-m", 5, "-o", out, "--json")
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout), Plan.load(out / "plan.json")


def test_json_keys_and_files(planned):
    out, data, plan = planned
    keys = {"waypoints", "order", "duration", "energy", "error", "orderings_tried", "seconds"}
    assert keys <= set(data)
    assert len(data["waypoints"]) == 5 and sorted(data["order"]) == list(range(5))
    assert data["duration"] == plan.costs["D"] and data["energy"] == plan.costs["F"]
    assert data["error"] == plan.costs["E"]
    assert data["max_acceleration"] == plan.solver["max_acceleration"]
    assert data["min_clearance"] is None and data["keep_out_margin"] == 4.0  # no boxes here
    assert len(data["orderings_tried"]) == len(plan.orderings) >= 8
    for name in ("plan.json", "waypoints.png", "trajectory.png", "reconstruction.png"):
        path = out / name
        assert path.stat().st_size > 1000
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_issue_setting(planned):
    _, _, plan = planned
    t = plan.spec.trajectory
    assert (t.start, t.goal, t.v_max, plan.spec.planner.m) == ([0.1, 0.1], [1.9, 0.9], 0.7, 5)


def test_passes_within_1e6_of_every_waypoint(planned):
    _, _, plan = planned
    traj = plan.trajectory
    pos, _ = traj.at(traj.t[traj.waypoint_nodes])
    expected = np.vstack([[0.1, 0.1], plan.ordered_waypoints, [1.9, 0.9]])
    assert np.abs(pos - expected).max() <= 1e-6


def test_speed_never_exceeds_vmax_checked_densely(planned):
    _, _, plan = planned
    traj = plan.trajectory
    flow = DoubleGyre()
    s = np.linspace(0.0, 1.0, 400)
    t = (traj.t[:-1, None] + np.diff(traj.t)[:, None] * s).ravel()
    pos, vel = traj.at(t)
    u, v = flow.velocity(pos[:, 0], pos[:, 1], t)
    assert np.hypot(vel[:, 0] - u, vel[:, 1] - v).max() <= 0.7 + 1e-6
    assert flow.bounds.contains(pos[:, 0], pos[:, 1]).all()


def test_rest_at_ends_and_acceleration_checked_densely(planned):
    _, _, plan = planned
    traj = plan.trajectory
    t = plan.spec.trajectory
    assert (t.rest_at_ends, t.a_max) == (True, 2.0)
    np.testing.assert_array_equal(traj.velocity[[0, -1]], 0.0)
    # central differences of the saved spline's velocity inside every node interval
    h = np.diff(traj.t)
    s = np.linspace(0.001, 0.999, 400)
    times = (traj.t[:-1, None] + h[:, None] * s).ravel()
    d = np.repeat(h, s.size)[:, None] * 1e-4
    acc = (traj.at(times + d[:, 0])[1] - traj.at(times - d[:, 0])[1]) / (2 * d)
    assert np.linalg.norm(acc, axis=1).max() <= 2.0 + 1e-6
    assert plan.solver["max_acceleration"] == pytest.approx(
        np.linalg.norm(acc, axis=1).max(), abs=1e-4
    )


def test_costs_recomputed_from_the_saved_trajectory(planned):
    _, _, plan = planned
    traj = plan.trajectory
    flow = DoubleGyre()
    assert traj.t[-1] - traj.t[0] == pytest.approx(plan.costs["D"], rel=1e-12)
    # F: a fine independent quadrature (Gauss-Legendre, 24 points per node interval)
    x, w = np.polynomial.legendre.leggauss(24)
    h = np.diff(traj.t)
    t = (traj.t[:-1, None] + h[:, None] * (x + 1) / 2).ravel()
    pos, vel = traj.at(t)
    u, v = flow.velocity(pos[:, 0], pos[:, 1], t)
    f = ((vel[:, 0] - u) ** 2 + (vel[:, 1] - v) ** 2).reshape(h.size, -1) @ (w / 2)
    assert float(np.sum(h * f)) == pytest.approx(plan.costs["F"], rel=1e-6)
    # E: the harmonic model's numpy path, on the nodes with trapezoid weights
    ctx = Reference.build(plan.spec)
    assert ctx.sigma == pytest.approx(plan.selection["sigma"])
    e = ctx.model.expected_error(traj.t, traj.xy[:, 0], traj.xy[:, 1], ctx.sigma)
    assert e == pytest.approx(plan.costs["E"], rel=1e-8)
    a1, a2, a3 = plan.spec.trajectory.weights
    assert a1 * traj.duration + a2 * e + a3 * float(np.sum(h * f)) == pytest.approx(
        plan.costs["J"], rel=1e-6
    )


def test_search_beats_or_ties_the_shuffles(planned):
    _, data, _ = planned
    summary = data["ordering"]
    assert summary["best_search_J"] <= summary["best_shuffle_J"] + 1e-9
    assert data["J"] == pytest.approx(min(summary["best_search_J"], summary["best_shuffle_J"]))


def test_reconstruction_from_the_path_is_what_it_predicts(planned):
    """The planned path's samples reconstruct the field about as well as the estimate
    predicts of itself (floor, bias and noise; the floor alone is the model's limit)."""
    _, data, _ = planned
    rec = data["reconstruction"]
    assert rec["floor"] <= rec["error"] <= 1.5 * rec["predicted"]


def test_spec_file_and_overrides(tmp_path, capsys):
    spec = tmp_path / "m.toml"
    spec.write_text("[planner]\nm = 0\n[trajectory]\nv_max = 0.5\n", encoding="utf-8")
    code = main(["plan", str(spec), "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip() == (
        f"dcs-gcs plan: error: {spec}: planner.m must be an integer from 1 to 20, got 0"
    )
    code = main(["plan", "--weights", "1", "-2", "1", "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "trajectory.weights" in err and err.count("\n") == 1


def test_keep_out_margin_from_the_command_line(tmp_path, capsys):
    box = ["--keep-out", "0.05", "0.15", "0.2", "0.4"]  # 10 m from the start (0.1, 0.1)
    code = main(["plan", *box, "--keep-out-margin", "12", "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 4 and err.count("\n") == 1
    assert "trajectory.start (0.1, 0.1) is 10 m from a keep-out area" in err
    assert "closer than planner.keep_out_margin = 12 m" in err
    code = main(["plan", "--keep-out-margin", "-1", "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "--keep-out-margin: must be a number from 0 to 100000 m" in err


def test_vehicle_limits_from_the_command_line(tmp_path):
    from dcs_gcs.cli import build_parser
    from dcs_gcs.cli.planning import build_spec

    spec_path = tmp_path / "m.toml"
    MissionSpec().save(spec_path)
    argv = ["plan", str(spec_path), "--a-max", "3.5", "--no-rest-at-ends", "-o", str(tmp_path)]
    spec = build_spec(build_parser().parse_args(argv))
    assert (spec.trajectory.a_max, spec.trajectory.rest_at_ends) == (3.5, False)
    spec = build_spec(build_parser().parse_args(["plan", "-o", str(tmp_path)]))
    # a_max unset: fitted to the flow when planning (2.0 on the double gyre)
    assert (spec.trajectory.a_max, spec.trajectory.rest_at_ends) == (None, True)


def test_goal_outside_the_domain_is_bad_input_exit_2(tmp_path, capsys):
    code = main(["plan", "--goal", "2.5", "0.5", "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and not (tmp_path / "out").exists()  # no empty folder left
    assert err == (
        "dcs-gcs plan: error: trajectory.goal (2.5, 0.5) is outside the domain [0, 2] x [0, 1]\n"
    )


def test_sweep_interrupted_then_resumed(tmp_path):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) ends the sweep with exit
    130, keeps the finished sets and stops the local cluster; the same command resumes."""
    out = tmp_path / "sweep"
    argv = [
        sys.executable, "-c", RUN, "sweep", "--m-min", "1", "--m-max", "1", "--sets", "3",
        "--shuffles", "2", "--nodes", "4", "--jobs", "2", "-o", str(out),
    ]  # fmt: skip
    proc = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True, start_new_session=True)
    partial = out / "sweep.partial.csv"
    try:
        deadline = time.monotonic() + 240
        while proc.poll() is None and time.monotonic() < deadline:
            if partial.exists() and len(partial.read_text().splitlines()) > 1:
                break
            time.sleep(0.05)
        children = psutil.Process(proc.pid).children(recursive=True)
        assert len(children) >= 2  # the two dask workers
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "dcs-gcs sweep: interrupted" in err
    assert f"finished sets kept in {partial}; run the same command to resume" in err
    psutil.wait_procs(children, timeout=10)
    assert not [c for c in children if c.is_running() and c.status() != psutil.STATUS_ZOMBIE]
    kept = len(partial.read_text().splitlines()) - 1
    assert kept >= 1 and not (out / "sweep.csv").exists()

    done = subprocess.run([*argv, "--json"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert data["config"]["workers"] == 2
    (summary,) = data["summary"]
    assert (summary["m"], summary["n"], summary["failed"]) == (1, 3, 0)  # one order per set
    with (out / "sweep.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["set"] for r in rows] == ["0", "1", "2"] and data["resumed_tasks"] == kept
    assert summary["D_mean"] == pytest.approx(np.mean([float(r["D"]) for r in rows]))
    assert (out / "sweep.png").stat().st_size > 1000 and not partial.exists()
    saved = json.loads((out / "sweep.json").read_text())
    assert saved["config"]["jobs"] == 2 and len(saved["rows"]) == len(rows)


def test_plan_on_a_flow_file_takes_its_geography_and_says_its_defaults(tmp_path, capsys):
    """A CMEMS-style file with a region: the plan's geo frame comes from the file, start and
    goal are fitted (and said), and the exported mission lands at the file's lat/lon."""
    from tests.flow import ocean_files as of

    path = tmp_path / "eddy.nc"
    of.write_cmems(path)
    bbox = [-70.1, -69.9, 39.93, 40.07]
    out = tmp_path / "plan"
    argv = [
        "plan",
        "--flow",
        path,
        "--bbox",
        *bbox,
        "-m",
        2,
        "--c2",
        1,
        "--ordering",
        "shuffle",
        "--nodes",
        4,
        "--no-figures",
        "-o",
        out,
        "--json",
    ]
    assert main([str(a) for a in argv]) == 0
    data = json.loads(capsys.readouterr().out)
    assert any(n.startswith("trajectory.start = ") and "west end" in n for n in data["defaults"])
    assert data["flow_info"]["bbox"] == bbox
    plan = Plan.load(out / "plan.json")
    geo = plan.spec.geo
    assert geo.crs.startswith("+proj=aeqd") and (geo.length_scale, geo.time_scale) == (1, 1)
    assert plan.spec.trajectory.v_max == 2.0
    lat, lon = geo.domain_to_geodetic(plan.waypoints[:, 0], plan.waypoints[:, 1])
    assert ((lon > bbox[0]) & (lon < bbox[1]) & (lat > bbox[2]) & (lat < bbox[3])).all()
    mission = tmp_path / "m.plan"
    assert main(["export", str(out / "plan.json"), "--format", "plan", "-o", str(mission)]) == 0
    items = json.loads(mission.read_text())["mission"]["items"]
    first = next(it for it in items if it["command"] == 16)  # MAV_CMD_NAV_WAYPOINT
    start_lat, start_lon = geo.domain_to_geodetic(*plan.trajectory.xy[0])
    assert first["params"][4] == pytest.approx(start_lat, abs=1e-6)
    assert first["params"][5] == pytest.approx(start_lon, abs=1e-6)


def test_period_option_and_spec_key(tmp_path, capsys):
    from dcs_gcs.cli import build_parser
    from dcs_gcs.cli.planning import build_spec

    spec = build_spec(build_parser().parse_args(["plan", "--period", "12.5", "-o", str(tmp_path)]))
    assert spec.flow.period == 12.5
    path = tmp_path / "p.toml"
    path.write_text("[flow]\nperiod = 8\n", encoding="utf-8")
    assert MissionSpec.load(path).flow.period == 8.0
    path.write_text("[flow]\nperiod = -3\n", encoding="utf-8")
    code = main(["plan", str(path), "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "flow.period must be a number > 0, got -3.0" in err
