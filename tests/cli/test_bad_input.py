"""The issue's hand-found bad inputs: every one used to pass validation and fail deep inside (a
traceback, a hang, or a figure nobody could trust); now each is one line on stderr naming the
file and the key with exit 2, or a result with its warning. The spec values run in-process
(``main``) and one in a real process; the plans, the built-in flow's waypoints and the log cut
short in real ``dcs-gcs`` processes, side by side."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from dcs_gcs.cli import main
from dcs_gcs.flow import DoubleGyre, save_npz

SEEDS = Path(__file__).parents[1] / "fuzz" / "seeds"
#: (spec text, what the one error line must say) for ``dcs-gcs plan SPEC``.
SPECS = {
    "weights": ("[trajectory]\nweights = [[1.0], 1000.0, 1.0]\n", "trajectory.weights: expected"),
    "flat_keep_out": ("[planner]\nkeep_out = [0.5, 0.7, 0.2, 0.4]\n", "planner.keep_out: expected"),
    "seed": ("[planner]\nseed = -1\n", "planner.seed must be an integer from 0"),
    "t0": ("[trajectory]\nt0 = nan\n", "trajectory.t0: expected a finite number"),
    "omega": ("[flow]\nomega = 0.0\n", "flow.omega must be a number > 0 and <= 100"),
    "nodes": ("[trajectory]\nnodes = 100000\n", "trajectory.nodes must be an integer from 2 to 40"),
    "c2": ("[planner]\nc2 = 1000000000\n", "planner.c2 must be an integer from 1 to 100"),
    "v_max": ("[trajectory]\nv_max = inf\n", "trajectory.v_max: expected a finite number"),
    "acceptance_radius": ("[mission]\nacceptance_radius = inf\n", "mission.acceptance_radius: "),
}


def _console() -> str:
    found = shutil.which("dcs-gcs", path=str(Path(sys.executable).parent))
    assert found, "the dcs-gcs console script is not installed next to this Python"
    return found


def _start(*argv, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [_console(), *map(str, argv)],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _finish(proc: subprocess.Popen, timeout: float = 120) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def _one_error_line(err: str, command: str) -> str:
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"dcs-gcs {command}: error: "), err
    return err


@pytest.mark.parametrize("name", sorted(SPECS))
def test_spec_values_that_failed_deep_inside(tmp_path, monkeypatch, capsys, name):
    text, fragment = SPECS[name]
    (tmp_path / "spec.toml").write_text(text)
    monkeypatch.chdir(tmp_path)
    assert main(["plan", "spec.toml", "-o", "out"]) == 2
    out, err = capsys.readouterr()
    line = _one_error_line(err, "plan")
    assert out == "" and "spec.toml: " in line and fragment in line, line
    assert not (tmp_path / "out").exists()  # refused before anything is written


def test_a_spec_value_in_a_real_process(tmp_path):
    (tmp_path / "spec.toml").write_text(SPECS["nodes"][0])
    code, out, err = _finish(_start("plan", "spec.toml", "-o", "out", cwd=tmp_path))
    assert code == 2 and out == "" and SPECS["nodes"][1] in _one_error_line(err, "plan")


@pytest.fixture
def flight(tmp_path):
    """The fuzz seeds' flight (a real dcs-sitl flight of the default plan), its plan's flow a
    coarse double gyre (the same field, fast to fit)."""
    save_npz(tmp_path / "gyre.npz", DoubleGyre(nx=20, ny=10, dt=0.1))
    plan = json.loads((SEEDS / "plan.json").read_text())
    plan["spec"]["flow"]["source"] = str(tmp_path / "gyre.npz")
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    shutil.copy(SEEDS / "flight.tlog.json", tmp_path / "cut.tlog.json")
    data = (SEEDS / "flight.tlog").read_bytes()
    (tmp_path / "cut.tlog").write_bytes(data[: len(data) // 8])  # a log cut short
    return tmp_path, plan


def test_plans_and_logs_that_failed_or_misled(flight):
    tmp_path, plan = flight
    bad = {"altitude": math.nan, "acceptance_radius": math.inf}
    procs = {}
    for key, value in bad.items():
        broken = json.loads(json.dumps(plan))
        broken["spec"]["mission"][key] = value
        (tmp_path / f"{key}.json").write_text(json.dumps(broken))  # NaN, Infinity as Python writes
        procs[key] = _start("export", f"{key}.json", "-o", f"mission_{key}", cwd=tmp_path)
    procs["waypoints"] = _start("waypoints", "-m", "1", "--noise", "1", "--json", cwd=tmp_path)
    procs["cut"] = _start(
        "reconstruct", "cut.tlog", "--plan", "plan.json", "--no-figures", cwd=tmp_path
    )
    procs["cut_json"] = _start(
        "reconstruct", "cut.tlog", "--plan", "plan.json", "--no-figures", "--json", cwd=tmp_path
    )
    results = {name: _finish(proc) for name, proc in procs.items()}
    for key in bad:
        code, _, err = results[key]
        assert code == 2 and f"{key}.json: spec: mission.{key}: expected a finite" in err
        _one_error_line(err, "export")
    code, out, err = results["waypoints"]  # the built-in flow: an IndexError before
    assert code == 0 and err == "" and json.loads(out)["m"] == 1
    code, out, err = results["cut"]
    assert code == 0 and err == ""
    warning = next(line for line in out.splitlines() if line.startswith("warning: "))
    assert "a flight cut short" in warning and "% of the planned time span" in warning
    code, out, err = results["cut_json"]
    review = json.loads(out)
    assert code == 0 and review["coverage"] < 0.3
    assert [w["code"] for w in review["warnings"]].count("cut-short") == 1
    assert err == "".join(
        f"dcs-gcs reconstruct: warning: {w['message']}\n" for w in review["warnings"]
    )
