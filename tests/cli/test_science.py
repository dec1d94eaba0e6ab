"""``dcs-gcs modes`` and ``dcs-gcs waypoints``: JSON keys, text, figures, one-line errors."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dcs_gcs.cli import main
from dcs_gcs.flow import DoubleGyre, MultiGyre, save_npz


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A coarse double gyre as a .npz file (fast to load, sample and decompose)."""
    path = tmp_path_factory.mktemp("flows") / "gyre.npz"
    save_npz(path, DoubleGyre(nx=20, ny=10, dt=0.1))
    return path


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_modes_json(capsys, small):
    code, out, err = run(capsys, "modes", small, "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    assert {"n_locations", "n_snapshots", "energy", "modes_for_99", "seconds"} <= set(data)
    assert (data["n_locations"], data["n_snapshots"]) == (200, 201)
    energy = np.array(data["energy"])
    assert np.all(np.diff(energy) >= -1e-15) and energy[-1] == pytest.approx(1.0)
    assert data["modes_for_99"] == 2 and energy[1] >= 0.99 > energy[0]


def test_modes_text_and_exact(capsys, tmp_path):
    path = tmp_path / "multi.npz"
    save_npz(path, MultiGyre(nx=16, ny=8, dt=0.4))
    code, out, _ = run(capsys, "modes", path, "--exact")
    assert code == 0
    assert "16 x" not in out and "128 locations, 101 snapshots" in out
    assert "mode(s) hold 99 %" in out and "exact" in out


def test_waypoints_json_keys_and_domain_units(capsys, small):
    code, out, err = run(capsys, "waypoints", small, "-m", "3", "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    assert {"waypoints", "indices", "modes", "error", "pod_floor", "seconds"} <= set(data)
    assert data["method"] == "optimal" and data["modes"] == 6
    pts = np.array(data["waypoints"])
    assert pts.shape == (3, 2)
    assert (pts[:, 0] >= 0).all() and (pts[:, 0] <= 2).all() and (pts[:, 1] <= 1).all()
    assert data["pod_floor"] <= data["error"] <= 1.3 * data["pod_floor"]


@pytest.mark.parametrize("method", ["qr", "cs", "random"])
def test_waypoints_every_method(capsys, small, method):
    argv = ["waypoints", small, "-m", "2", "--method", method, "--trials", "3", "--json"]
    code, out, _ = run(capsys, *argv, "--seed", "4", "--noise", "0.001", "--modes", "3")
    data = json.loads(out)
    assert code == 0 and data["method"] == method and data["modes"] == 3
    assert data["noise"] == 0.001 and data["seed"] == 4
    if method in ("cs", "random"):
        assert data["trials"] == 3
    else:  # optimal: its local optima; qr: the pivoted set and its guard
        assert data["trials"] == len(data["trial_errors"]) >= (2 if method == "qr" else 1)
    assert data["error"] >= data["pod_floor"]
    cert = data["certificate"]  # 2 locations, 4 rows, 3 modes: a bound exists
    assert cert["bound"] >= cert["logdet"] - 1e-6 and cert["gap"] >= -1e-6


def test_waypoints_text_keep_out_and_figure(capsys, small, tmp_path):
    fig = tmp_path / "w.png"
    argv = ["waypoints", small, "-m", "4", "--keep-out", "0,1,0,1", "--figure", fig]
    code, out, err = run(capsys, *argv)
    assert code == 0 and err == ""
    assert "method optimal, m = 4" in out and "POD floor" in out and f"figure: {fig}" in out
    assert "certificate: log det" in out and "gap" in out and "truncated" in out
    assert "(100 allowed)" in out
    xs = [float(line.split()[2]) for line in out.splitlines() if line.strip()[:1].isdigit()]
    assert len(xs) == 4 and all(x > 1.0 for x in xs)
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["-m", "0"], "argument -m: expected an integer >= 1, got '0'"),
        (["-m", "201"], "only 200 candidate locations"),
        (["--method", "magic"], "unknown selection method 'magic'"),
        (["--trials", "0", "--method", "cs"], "--trials: must be an integer from 1 to 1000"),
        (["--noise", "-0.1"], "argument --noise: must be 0 (1 % of the flow's RMS speed) or a"),
        (["--noise", "1e-320"], "argument --noise: must be 0 (1 % of the flow's RMS speed) or a"),
        (["--noise", "nan"], "argument --noise: expected a finite number"),
        (["--modes", "0"], "argument --modes: expected an integer >= 1 and <= 100, got '0'"),
        (["--modes", "999"], "argument --modes: expected an integer >= 1 and <= 100"),
        (["--keep-out", "0,1,0"], "argument --keep-out: expected 4 arguments"),
        (["--keep-out", "0", "1", "0"], "argument --keep-out: expected 4 arguments"),
        (["--keep-out", "0,1,0,nan"], "argument --keep-out: expected a finite number"),
        (["--keep-out", "1,0,0,1"], "keep-out rectangle 0 must be"),
        (["--keep-out=-1,3,-1,2"], "outside the keep-out areas"),
        (["--figure", "/nonexistent/dir/w.png"], "--figure /nonexistent/dir/w.png: cannot write"),
    ],
)
def test_waypoints_bad_input_is_one_line_exit_2(capsys, small, argv, message):
    code, out, err = run(capsys, "waypoints", small, *argv)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("dcs-gcs waypoints: error: ")
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("flow", "message"),
    [
        ("nothere.nc", "nothere.nc: no such file"),
        ("bad.txt", "unknown flow file type '.txt'"),
        ("bad.npz", "bad.npz: not a .npz file (a zip of arrays x, y, t, u, v written by "),
        ("bad.npz", "numpy.savez): it is text"),
        ("one.npz", "it is a single .npy array (save the arrays with numpy.savez)"),
    ],
)
def test_bad_flow_is_one_line_exit_2(capsys, tmp_path, flow, message):
    (tmp_path / "bad.txt").write_text("x")
    (tmp_path / "bad.npz").write_text("x,y,u,v\n0.5,0.5,0.1,0.0\n")  # text named .npz
    np.save(tmp_path / "one.npy", np.zeros(3))
    (tmp_path / "one.npy").rename(tmp_path / "one.npz")
    for command in ("modes", "waypoints"):
        code, _, err = run(capsys, command, tmp_path / flow)
        assert code == 2 and err.count("\n") == 1 and message in err
        assert "pickle" not in err


def _console_script() -> str:
    found = shutil.which("dcs-gcs", path=str(Path(sys.executable).parent))
    assert found, "the dcs-gcs console script is not installed next to this Python"
    return found


def test_console_script_waypoints_qr_json():
    proc = subprocess.run(
        [_console_script(), "waypoints", "-m", "5", "--method", "qr", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["method"] == "qr" and len(data["waypoints"]) == 5 and data["modes"] == 8
    assert data["error"] <= 1e-9  # the double gyre at m = 5 is at rounding level


def test_console_script_bad_input():
    proc = subprocess.run(
        [_console_script(), "waypoints", "-m", "-3"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr == (
        "dcs-gcs waypoints: error: argument -m: expected an integer >= 1, got '-3' "
        "(see dcs-gcs waypoints --help)\n"
    )


@pytest.fixture(scope="module")
def ocean_file(tmp_path_factory):
    from tests.flow import ocean_files as of

    path = tmp_path_factory.mktemp("ocean") / "cmems.nc"
    of.write_cmems(path)
    return path


def test_modes_and_waypoints_take_the_flow_file_options(capsys, ocean_file):
    code, out, err = run(
        capsys,
        "modes",
        ocean_file,
        "--depth",
        "10",
        "--bbox",
        "-70.2",
        "-69.8",
        "39.8",
        "40.2",
        "--time",
        "2016-02-01T03:00",
        "2016-02-01T18:00",
        "--json",
    )
    assert code == 0 and err == ""
    data = json.loads(out)
    info = data["flow_info"]
    assert info["depth"]["used"].startswith("nearest level 1 at 10 m")
    assert info["bbox"] == [-70.2, -69.8, 39.8, 40.2] and data["n_snapshots"] == 6
    assert info["time"]["epoch"] == "2016-02-01T03:00:00Z"
    code, out, _ = run(capsys, "waypoints", ocean_file, "-m", "3", "--depth", "10")
    assert code == 0 and "depth: nearest level 1 at 10 m" in out and "time: 9 snapshots" in out


def test_flow_file_errors_are_one_line(capsys, ocean_file, tmp_path):
    code, _, err = run(
        capsys, "modes", ocean_file, "--depth", "80", "--depth-method", "interpolate"
    )
    assert code == 2 and err.count("\n") == 1 and "outside the levels' range" in err
    code, _, err = run(capsys, "modes", ocean_file, "--bbox", "10", "11", "50", "51")
    assert code == 2 and "holds no grid point" in err and err.count("\n") == 1
    code, _, err = run(capsys, "modes", "double-gyre", "--depth", "3")
    assert code == 2 and "apply to flow files only" in err
